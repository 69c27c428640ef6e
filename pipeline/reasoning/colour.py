"""Colour names measured from the pixels of a region.

Each pixel is matched to colour prototypes (the catalog's colour variants plus a few
generic ones) up to a brightness factor ``k``, since shading scales an albedo: the cost is
the relative residual ``|p - k q|^2 / |p|^2`` plus a prior ``lambda * ln(k)^2`` that
prefers ``k`` near 1 (a top-down view sees mostly lit, upward faces). Grey and silver are
one family (people use both for the same object). A region's profile is the fraction of
its pixels per colour name; its dominant colour is the largest.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

COLOUR_NAMES: tuple[str, ...] = (
    "red", "orange", "yellow", "green", "blue", "purple", "pink", "brown", "black", "white",
    "grey", "silver",
)
EQUIVALENT: dict[str, frozenset[str]] = {
    "grey": frozenset({"grey", "silver"}), "silver": frozenset({"grey", "silver"}),
}
"""Colour names that an instruction's colour also accepts."""

_GENERIC: dict[str, tuple[tuple[int, int, int], ...]] = {
    "red": ((200, 25, 25),), "orange": ((240, 130, 20),), "yellow": ((240, 210, 40),),
    "green": ((40, 150, 60), (140, 190, 50)), "blue": ((30, 70, 200), (60, 140, 220)),
    "purple": ((115, 45, 140),), "pink": ((240, 120, 170),), "brown": ((130, 80, 40),),
    "black": ((30, 30, 30),), "white": ((238, 238, 235),), "grey": ((130, 130, 130),),
    "silver": ((195, 195, 200),),
}
K_RANGE = (0.3, 1.25)
PRIOR = 0.08
DARK = 40  # max channel below which a pixel is black whatever its hue


@lru_cache(maxsize=1)
def prototypes() -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) float prototype colours and (P,) indices into COLOUR_NAMES."""
    protos: list[tuple[int, int, int]] = []
    names: list[int] = []
    by_name: dict[str, set[tuple[int, int, int]]] = {n: set(v) for n, v in _GENERIC.items()}
    try:
        from scenes.catalog import class_names, get_class

        for cname in class_names():
            for c in get_class(cname).colours:
                if c.name in by_name:
                    by_name[c.name].add(tuple(c.rgb))
    except Exception:  # the catalog is optional here: the generic prototypes suffice
        pass
    for n in COLOUR_NAMES:
        for rgb in sorted(by_name[n]):
            protos.append(rgb)
            names.append(COLOUR_NAMES.index(n))
    return np.asarray(protos, dtype=np.float64), np.asarray(names)


def classify_pixels(rgb: np.ndarray) -> np.ndarray:
    """(M, 3) uint8/float sRGB pixels -> (M,) indices into COLOUR_NAMES."""
    p = np.asarray(rgb, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, dtype=int)
    Q, qn = prototypes()
    pq = p @ Q.T  # (M, P)
    qq = (Q * Q).sum(1)[None, :]
    pp = (p * p).sum(1)[:, None] + 1e-6
    k = np.clip(pq / qq, *K_RANGE)
    resid = (pp - 2 * k * pq + k * k * qq) / pp
    cost = resid + PRIOR * np.log(k) ** 2
    out = qn[np.argmin(cost, axis=1)]
    out[p.max(axis=1) < DARK] = COLOUR_NAMES.index("black")
    return out


def colour_profile(rgb: np.ndarray, mask: np.ndarray, max_pixels: int = 1500,
                   erode: bool = True) -> dict[str, float]:
    """Fraction of ``mask``'s pixels per colour name (largest first). ``erode`` drops the
    outline (mixed pixels, neighbours' colour) when enough pixels remain."""
    m = mask.astype(bool)
    if erode and m.sum() > 200:
        import cv2

        inner = cv2.erode(m.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        if inner.sum() > 0.4 * m.sum():
            m = inner
    v, u = np.nonzero(m)
    if len(v) == 0:
        return {}
    if len(v) > max_pixels:
        step = len(v) / max_pixels
        sel = (np.arange(max_pixels) * step).astype(int)
        v, u = v[sel], u[sel]
    labels = classify_pixels(rgb[v, u])
    counts = np.bincount(labels, minlength=len(COLOUR_NAMES)) / len(labels)
    prof = {COLOUR_NAMES[i]: float(counts[i]) for i in np.argsort(-counts) if counts[i] > 0}
    return prof


def colour_fraction(profile: dict[str, float], colour: str) -> float:
    """The fraction of a profile in ``colour`` or its equivalents (grey = silver)."""
    names = EQUIVALENT.get(colour, frozenset({colour}))
    return float(sum(profile.get(n, 0.0) for n in names))


def dominant(profile: dict[str, float]) -> str | None:
    """The largest colour family of a profile (grey and silver summed)."""
    if not profile:
        return None
    fam: dict[str, float] = {}
    for n, f in profile.items():
        key = "grey" if n in ("grey", "silver") else n
        fam[key] = fam.get(key, 0.0) + f
    best = max(fam.items(), key=lambda x: x[1])[0]
    if best == "grey":
        return "silver" if profile.get("silver", 0) >= profile.get("grey", 0) else "grey"
    return best


_NEAR: dict[frozenset[str], float] = {
    frozenset({"grey", "silver"}): 1.0, frozenset({"white", "silver"}): 0.6,
    frozenset({"white", "grey"}): 0.4, frozenset({"grey", "black"}): 0.4,
    frozenset({"silver", "black"}): 0.2, frozenset({"yellow", "orange"}): 0.4,
    frozenset({"orange", "red"}): 0.35, frozenset({"orange", "brown"}): 0.4,
    frozenset({"yellow", "brown"}): 0.3, frozenset({"red", "brown"}): 0.3,
    frozenset({"brown", "black"}): 0.3, frozenset({"red", "pink"}): 0.35,
    frozenset({"pink", "purple"}): 0.4, frozenset({"purple", "blue"}): 0.35,
    frozenset({"green", "yellow"}): 0.25, frozenset({"white", "yellow"}): 0.15,
    frozenset({"purple", "red"}): 0.25,
}


def colour_similarity(a: str, b: str) -> float:
    """How acceptable it is to call a pixel of colour ``b`` "a": 1 for the same family, a
    fraction for neighbours under shading (white / silver, yellow / orange, ...), else 0."""
    if a == b:
        return 1.0
    return _NEAR.get(frozenset({a, b}), 0.0)


def colour_score(profile: dict[str, float], colour: str) -> float:
    """0..1: how well a region's profile fits the colour word ``colour``."""
    return float(min(1.0, sum(f * colour_similarity(colour, n) for n, f in profile.items())))
