"""Join the parts of one object that the depth segmentation cut apart.

Depth steps inside one object (a stapler's top over its base, a spray bottle's head over
its body, a hammer's head beside its handle) split it into several segments, and an
object lying across another cuts the lower one in two, so one object gets several marks.
Two segments are joined when they touch or something joins them across the space between
them (:func:`bridged`), the learned recognizer names them one class, and their union fits
one object of that class: no longer than the catalog's ``size_range`` upper bound and no
wider than the class's second-longest side (both with ``size_slack``). "Names them one
class" is either: sure of the same class for both, or sure of one part and unsure of the
other (a hammer's head alone looks like little), which then joins when the recognizer is
sure their union is the first part's class (``absorb_below``). The width test keeps apart
two bottles lying side by side, which are as long as one; the length test keeps apart two
dice side by side. Truth-free: the recognizer sees what the localizer sees, and the
catalog's shapes are what anyone knows of the classes.

Segments are joined greedily, most confident pairs first; the unions of all candidate
pairs are recognised in one batch, so a joined segment has its recognition before it can
join a third. Whether two parts are linked is computed once per pair.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np
import trimesh

from pipeline.records import Mark, Recognition
from scenes.views import Observation

_BAND_PX = 2.0  # [px] how far from a shortest line between two pieces counts as between


@dataclass(frozen=True)
class MergeConfig:
    """``touch_px`` [px at 640x480]: segments closer than this touch (the thickened
    depth-jump band between two parts of one object is 2-5 px); ``min_confidence`` of
    the recognizer for both parts; ``size_slack``: the union may be this much longer
    than the class's largest size, ``width_slack`` this much wider than its second side
    (inf: no width test); ``bridge_gap`` [m] and ``bridge_cover``: see :func:`bridged`
    (a cover above 1 joins no pieces that do not touch); ``absorb_below``: a part the
    recognizer is less sure of than this, and than its sure neighbour, joins that
    neighbour when their union is recognised as the neighbour's class (0: never)."""

    touch_px: int = 6
    min_confidence: float = 0.6
    size_slack: float = 1.15
    width_slack: float = 1.15
    bridge_gap: float = 0.005
    bridge_cover: float = 0.5
    absorb_below: float = 0.75
    absorb_prior: float = 0.05


CROPS_MERGE = MergeConfig(touch_px=4, width_slack=float("inf"), bridge_cover=2.0,
                          absorb_below=0.0)
"""The join rule before pieces across an object, the width test and absorbed fragments:
the recognizer's
training crops (``pipeline.recognize.training_data``) are cut with it, so that
``build_crops`` reproduces the shipped weights' cached crops."""


def floor_extents(obs: Observation, mask: np.ndarray) -> tuple[float, float]:
    """The sides [m] of the smallest rectangle around the mask's points in the table
    plane (world x, y), longest first; (inf, inf) without depth."""
    ys, xs = np.nonzero(mask)
    z = obs.depth[ys, xs]
    ok = np.isfinite(z) & (z > 0)
    if ok.sum() < 3:
        return float("inf"), float("inf")
    pts = obs.camera.deproject(np.stack([xs[ok], ys[ok]], axis=1).astype(float), z[ok])
    (_, _), (w, h), _ = cv2.minAreaRect(pts[:, :2].astype(np.float32))
    return float(max(w, h)), float(min(w, h))


@cache
def class_extents(name: str) -> tuple[float, float, float]:
    """The sides [m] of the smallest box around one object of class ``name`` at its
    largest size, longest first (the catalog's shapes)."""
    from scenes.catalog import get_class

    cls = get_class(name)
    _, ext = trimesh.bounds.oriented_bounds(cls.build(cls.size_range[1], cls.colours[0]).mesh)
    e = sorted((float(x) for x in ext), reverse=True)
    return e[0], e[1], e[2]


def fits_one(obs: Observation, mask: np.ndarray, name: str,
             config: MergeConfig | None = None) -> bool:
    """Whether ``mask`` fits one object of class ``name`` on the floor: no longer than the
    catalog's largest size and no wider than the class's second side, each with the
    config's slack."""
    from scenes.catalog import get_class

    cfg = config or MergeConfig()
    long_side, short_side = floor_extents(obs, mask)
    return (long_side <= get_class(name).size_range[1] * cfg.size_slack
            and short_side <= class_extents(name)[1] * cfg.width_slack)


def touch_kernel(obs: Observation, config: MergeConfig | None = None) -> np.ndarray:
    """The disc a segment is grown by to test whether it touches another (``touch_px`` at
    640x480, scaled with the image height)."""
    cfg = config or MergeConfig()
    r = max(1, round(cfg.touch_px * obs.depth.shape[0] / 480))
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def linked(obs: Observation, a: np.ndarray, b: np.ndarray, config: MergeConfig | None = None,
           grown_a: np.ndarray | None = None) -> bool:
    """Whether masks ``a`` and ``b`` touch (within the touch radius) or something joins
    them across the space between them (:func:`bridged`). ``grown_a``: ``a`` already grown
    by :func:`touch_kernel`, for callers that test it against several masks."""
    cfg = config or MergeConfig()
    grown = _grow(a, touch_kernel(obs, cfg)) if grown_a is None else grown_a
    return bool((grown & b).any()) or bridged(obs.depth, a, b, cfg.bridge_gap,
                                              cfg.bridge_cover)


def parts_of_one(obs: Observation, masks: Sequence[np.ndarray], name: str,
                 config: MergeConfig | None = None) -> bool:
    """Whether ``masks`` (two or more) look like parts of one object of class ``name``:
    each linked (:func:`linked`) to the rest through the others, and their union fitting
    one object of the class (:func:`fits_one`). The same tests that join parts in
    :func:`merge_parts`, without asking the recognizer (the caller knows the class)."""
    if len(masks) < 2 or not all(m.any() for m in masks):
        return False
    cfg = config or MergeConfig()
    if not fits_one(obs, np.logical_or.reduce(masks), name, cfg):
        return False
    kernel = touch_kernel(obs, cfg)
    grown = [_grow(m, kernel) for m in masks]
    reached, frontier = {0}, [0]
    while frontier:
        a = frontier.pop()
        for b in range(len(masks)):
            if b not in reached and linked(obs, masks[a], masks[b], cfg, grown[a]):
                reached.add(b)
                frontier.append(b)
    return len(reached) == len(masks)


def bridged(depth: np.ndarray, a: np.ndarray, b: np.ndarray, gap: float = 0.005,
            cover: float = 0.5) -> bool:
    """Whether something joins segments ``a`` and ``b`` across the space between them:
    along the shortest ways between them (the pixels within ``_BAND_PX`` of a shortest
    connecting line), at least ``cover`` are no more than ``gap`` [m] farther from the
    camera than the farther of the two pieces beside them. That is how one object looks
    with another lying across it (nearer than both, or than its lower part: a pair of
    scissors over a hammer's handle, below its head), or with a thin stretch of itself
    that the depth-jump bands ate (a screwdriver's shaft, the strip between a stapler's
    top and base); between two objects apart lies floor, or things lower than both.

    Computed in a window around the pair (see :func:`_pair_window`), and on the whole
    image where the band between them reaches the window's edge: the same answer, at a
    fraction of the cost for pieces small against the image."""
    if cover > 1.0 or not a.any() or not b.any():
        return False
    win = _pair_window(a, b)
    out = _bridged_in(depth[win], a[win], b[win], gap, cover, open_edges=True)
    return _bridged_in(depth, a, b, gap, cover, open_edges=False) if out is None else out


def _bridged_in(depth: np.ndarray, a: np.ndarray, b: np.ndarray, gap: float, cover: float,
                open_edges: bool) -> bool | None:
    """:func:`bridged` on these arrays; None where ``open_edges`` and the band between the
    pieces comes within 3 px of the arrays' edge (it may go on beyond it)."""
    da = cv2.distanceTransform((~a).astype(np.uint8), cv2.DIST_L2, 5)
    db = cv2.distanceTransform((~b).astype(np.uint8), cv2.DIST_L2, 5)
    d_ab = float(da[b].min())
    between = (da + db <= d_ab + _BAND_PX) & ~a & ~b
    if not between.any():
        return False
    if open_edges and (between[:3].any() or between[-3:].any()
                       or between[:, :3].any() or between[:, -3:].any()):
        return None
    near_between = cv2.dilate(between.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    beside = []
    for piece in (a, b):
        z = depth[near_between & piece]
        z = z[np.isfinite(z)]
        if len(z) == 0:
            return False
        beside.append(float(np.median(z)))
    z = depth[between]
    with np.errstate(invalid="ignore"):
        raised = np.isfinite(z) & (z < max(beside) + gap)
    return float(raised.mean()) >= cover


def _pair_window(a: np.ndarray, b: np.ndarray) -> tuple[slice, slice]:
    """The image window :func:`bridged` needs: the bounding box of ``a | b``, grown by
    how far a pixel between them can lie outside it. A pixel p with d_a(p) + d_b(p) <=
    d_ab + band lies in an ellipse whose foci are two points of the pieces at least d_ab
    apart, so within sqrt(band (2 d_ab + band)) / 2 of the line joining them, which lies
    in the box; d_ab is at most the box's diagonal. Beyond that: the 5x5 dilation beside
    the band (2 px), and slack for the chamfer distance's error (under 2 %)."""
    x, y, w, h = cv2.boundingRect((a | b).astype(np.uint8))
    diag = float(np.hypot(w, h))
    pad = int(np.ceil(1.1 * np.sqrt(_BAND_PX * (2 * diag + _BAND_PX)) / 2)) + 4
    H, W = a.shape
    return slice(max(y - pad, 0), min(y + h + pad, H)), slice(max(x - pad, 0), min(x + w + pad, W))


def _recognize(recognizer, obs: Observation, segs: Sequence[np.ndarray]
               ) -> list[Recognition | None]:
    """The recognitions of ``segs``, in one batch (the recognizer reads only the regions;
    each mark's point is its segment's box centre)."""
    marks = []
    for k, s in enumerate(segs):
        x, y, w, h = cv2.boundingRect(s.view(np.uint8))
        marks.append(Mark(k + 1, (x + w / 2, y + h / 2), ""))
    out = recognizer.recognize(obs, marks, {m.id: s for m, s in zip(marks, segs, strict=True)})
    return [out.get(k + 1) for k in range(len(segs))]


def _grow(mask: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    return cv2.dilate(mask.view(np.uint8), kernel) > 0


def _confidence(r: Recognition | None) -> float:
    return r.confidence if r is not None and r.known else 0.0


def _sure(r: Recognition | None, cfg: MergeConfig) -> bool:
    return r is not None and r.sure and r.confidence >= cfg.min_confidence


def _pair_kind(ra: Recognition | None, rb: Recognition | None, cfg: MergeConfig) -> str | None:
    """``same`` when both parts are surely one class; ``absorb`` when the surer part is
    sure and the other less sure than ``cfg.absorb_below`` (and than it); else None."""
    if _sure(ra, cfg) and _sure(rb, cfg) and ra.class_name == rb.class_name:
        return "same"
    sure, other = (ra, rb) if _confidence(ra) >= _confidence(rb) else (rb, ra)
    if (_sure(sure, cfg) and _confidence(other) < min(cfg.absorb_below, _confidence(sure))
            and _probability(other, sure.class_name) >= cfg.absorb_prior):
        return "absorb"
    return None


def _probability(r: Recognition | None, name: str) -> float:
    """The probability ``r`` gives class ``name`` (0 when it lists it not, or is None;
    1 when it recognised nothing: no crop, or an object unlike any it knows)."""
    if r is None or not r.known:
        return 1.0
    return next((p for c, p in r.classes if c == name), 0.0)


@dataclass
class _Part:
    """A segment while parts are joined: a serial number (pairs are remembered by it),
    the mask, its dilation by the touch radius and its recognition."""

    serial: int
    mask: np.ndarray
    grown: np.ndarray
    rec: Recognition | None


def merge_parts(obs: Observation, segs: list[np.ndarray], recognizer,
                config: MergeConfig | None = None) -> list[np.ndarray]:
    """``segs`` with the parts of one object joined (see the module docstring), largest
    first."""
    cfg = config or MergeConfig()
    if len(segs) < 2:
        return segs
    kernel = touch_kernel(obs, cfg)
    parts = [_Part(k, s, _grow(s, kernel), rec)
             for k, (s, rec) in enumerate(zip(segs, _recognize(recognizer, obs, segs), strict=True))]
    serial = len(parts)
    links: dict[tuple[int, int], bool] = {}  # touching or bridged, by serial pair
    union_rec: dict[tuple[int, int], Recognition | None] = {}
    refused: set[tuple[int, int]] = set()  # pairs that do not fit one object

    def is_linked(a: _Part, b: _Part) -> bool:
        key = (a.serial, b.serial)
        if key not in links:
            links[key] = linked(obs, a.mask, b.mask, cfg, a.grown)
        return links[key]

    while True:
        pairs = [(a, b, kind) for i, a in enumerate(parts) for b in parts[i + 1:]
                 if (a.serial, b.serial) not in refused
                 and (kind := _pair_kind(a.rec, b.rec, cfg)) is not None and is_linked(a, b)]
        new = [(a, b) for a, b, _ in pairs if (a.serial, b.serial) not in union_rec]
        if new:
            unions = _recognize(recognizer, obs, [a.mask | b.mask for a, b in new])
            union_rec.update(((a.serial, b.serial), rec) for (a, b), rec in zip(new, unions, strict=True))
        ranked = []
        for a, b, kind in pairs:
            joined = union_rec[(a.serial, b.serial)]
            if kind == "same":
                name, score = a.rec.class_name, min(a.rec.confidence, b.rec.confidence)
            else:
                name = (a if _confidence(a.rec) >= _confidence(b.rec) else b).rec.class_name
                if not (_sure(joined, cfg) and joined.class_name == name):
                    refused.add((a.serial, b.serial))
                    continue
                score = min(max(_confidence(a.rec), _confidence(b.rec)), joined.confidence)
            ranked.append((score, a.serial, b.serial, a, b, name))
        for _, _, _, a, b, name in sorted(ranked, key=lambda t: t[:3], reverse=True):
            union = a.mask | b.mask
            if fits_one(obs, union, name, cfg):
                parts = [p for p in parts if p is not a and p is not b]
                parts.append(_Part(serial, union, _grow(union, kernel),
                                   union_rec[(a.serial, b.serial)]))
                serial += 1
                break
            refused.add((a.serial, b.serial))
        else:
            return sorted((p.mask for p in parts), key=lambda s: -int(s.sum()))
