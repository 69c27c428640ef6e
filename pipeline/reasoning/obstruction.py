"""Which objects lie on which, from depth along shared region borders (no ground truth).

Depth steps are pixel pairs 1 or 2 px apart (rows, columns, diagonals) whose depths differ
by more than ``gap`` [m]; the nearer side lies on the farther one there. A step votes for
``a -> b`` when its near pixel is in region a and its far pixel in region b; a sharp step
(a discontinuity, not a steep slope) whose region border is a pixel or two off still votes
for the regions most common a few pixels either side, so watershed regions whose borders
miss the depth edge, or that leave a one-pixel line between them, still work. Per ordered
pair, the edge attributes are

- ``pairs``: the border length [px] voting for it,
- ``gap``: the median depth step [m],
- ``border_fraction``: ``pairs`` over the occluded region's outline length (also stored
  as ``fraction``, which ``scenes.ground_truth.break_cycles`` compares),
- ``slope``: how much the occluded surface falls towards the border just inside it [m]
  (large when the border is its own rounded rim: the two lie side by side),
- ``strength``: ``pairs * gap`` [px m].

Weak edges are pruned (``OcclusionConfig``), a mutual pair keeps the direction that
clearly dominates, and remaining cycles lose their weakest edge. Borders without a step
are kept in ``graph.graph["contact"]`` (for "next to").
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import networkx as nx
import numpy as np

from pipeline.reasoning.regions import label_image
from scenes.ground_truth import break_cycles
from scenes.views import Observation

if TYPE_CHECKING:
    from pipeline.occlusion.estimator import LearnedOcclusion

_DIRS = ((0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))
_DISTANCES = (1, 2)
_PER_PIXEL = 9.0  # pair votes per pixel of a straight border (3 directions, d = 1 and 2)
_SLOPE_STEPS = 3  # how far [px] into the occluded region its slope is measured
_LABEL_REACH = 3  # how far [px] from a depth step its two regions are looked for


@dataclass(frozen=True)
class OcclusionConfig:
    """``gap`` depth step [m] that counts as lying on; an edge needs ``min_pairs`` border
    pixels and ``min_border_fraction`` of the occluded outline, and when the occluded
    surface falls away towards the border by more than ``max_slope`` [m] over
    ``_SLOPE_STEPS`` px (its own silhouette: the two lie side by side, the upper one only
    overhangs a sliver) it needs ``strong_border_fraction``, and it is dropped whatever its
    length when the fall exceeds ``steep_slope`` (a rounded rim beside a taller object).
    ``dominance``: ratio by which one direction of a mutual pair must win to drop the
    other. Tuned on 48 generated scenes with exact masks: precision 0.9, recall 0.8.

    ``estimator``: which estimate the geometric reasoner plans on, ``"learned"`` (the
    default: :mod:`pipeline.occlusion`; the thresholds here then do not apply) or
    ``"rules"`` (these thresholds); ``weights``: the learned estimator's weights file (""
    for the shipped one, ``pipeline/occlusion/weights/occlusion.safetensors``). The
    default was chosen on a held-out build:
    ``docs/experiments/2026-12-25-learned-occlusion.md``."""

    estimator: str = "learned"
    weights: str = ""
    gap: float = 0.005
    min_pairs: float = 3.0
    min_border_fraction: float = 0.015
    max_slope: float = 0.001
    strong_border_fraction: float = 0.06
    steep_slope: float = 0.008
    dominance: float = 3.0


def _at(X: np.ndarray, dy: int, dx: int, pad: int) -> np.ndarray:
    """``out[y, x] = X[y + dy, x + dx]`` for X padded by ``pad`` (the padding fills outside)."""
    H, W = X.shape[0] - 2 * pad, X.shape[1] - 2 * pad
    return X[pad + dy:pad + dy + H, pad + dx:pad + dx + W]


OCCLUSION_ESTIMATORS = ("rules", "learned")


def check_estimator(config: OcclusionConfig) -> None:
    """Refuse an unknown ``config.estimator`` with the valid ones named."""
    if config.estimator not in OCCLUSION_ESTIMATORS:
        from pipeline.backend_errors import BackendError

        raise BackendError(f"[reasoner.occlusion] estimator = {config.estimator!r}: choose "
                           f"one of {', '.join(OCCLUSION_ESTIMATORS)}")


def perceived_occlusion(obs: Observation, regions: Mapping[int, np.ndarray],
                        config: OcclusionConfig | None = None) -> nx.DiGraph:
    """The occlusion graph over the ids of ``regions`` (edge a -> b: a lies on b) that
    ``config.estimator`` gives: the learned estimator from the RGB-D around each pair of
    neighbouring regions (with ``probability`` on every edge), or the rules from depth
    along shared borders. Reads ``obs.rgb``, ``obs.depth`` and the camera, never truth."""
    cfg = config or OcclusionConfig()
    check_estimator(cfg)
    if cfg.estimator == "learned":
        return learned_estimator(cfg).estimate(obs.rgb, obs.depth, regions,
                                               obs.camera.intrinsics.fx)
    return estimate_occlusion(obs.depth, regions, cfg)


def learned_estimator(config: OcclusionConfig) -> LearnedOcclusion:
    """The learned estimator of ``config.weights`` ("" for the shipped file), one per file
    and process."""
    from pathlib import Path

    from pipeline.occlusion.estimator import shared_estimator

    return shared_estimator(Path(config.weights) if config.weights else None)


def estimate_occlusion(depth: np.ndarray, regions: Mapping[int, np.ndarray],
                       config: OcclusionConfig | None = None, prune: bool = True) -> nx.DiGraph:
    """The estimated occlusion graph over the ids of ``regions`` (id -> (H, W) bool mask):
    an edge a -> b means a lies on b. Acyclic; see the module docstring for attributes.
    ``prune=False`` keeps every voted edge (and cycles), for inspection."""
    cfg = config or OcclusionConfig()
    ids = sorted(int(i) for i in regions)
    g = nx.DiGraph()
    g.add_nodes_from(ids)
    g.graph["contact"] = {}
    if len(ids) < 2:
        return g
    L = label_image(regions, depth.shape)
    rows, cols = np.flatnonzero(L.any(axis=1)), np.flatnonzero(L.any(axis=0))
    if len(rows) == 0:
        return g
    L = L[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]  # only where the regions are
    depth = depth[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
    index = np.zeros(max(ids) + 1, dtype=np.int64)
    index[ids] = np.arange(1, len(ids) + 1)
    n = len(ids) + 1
    P = max(_DISTANCES) + max(_SLOPE_STEPS, _LABEL_REACH) + 1
    Li = np.pad(index[L] * (L > 0), P, constant_values=0)
    D = np.pad(np.where(np.isfinite(depth), depth, np.nan).astype(np.float64), P,
               constant_values=np.nan)
    Hp, Wp = Li.shape
    Lf, Df = Li.ravel(), D.ravel()
    Lp, Dp = _at(Li, 0, 0, P), _at(D, 0, 0, P)
    over = np.zeros((n, n))
    contact = np.zeros((n, n))
    gap_l: list[np.ndarray] = []
    key_l: list[np.ndarray] = []
    slope_l: list[np.ndarray] = []
    slope_key_l: list[np.ndarray] = []
    inner = np.zeros((Hp, Wp), dtype=bool)
    inner[P:Hp - P, P:Wp - P] = True
    flat_index = np.arange(Hp * Wp).reshape(Hp, Wp)[P:Hp - P, P:Wp - P]
    finite_p = np.isfinite(Dp)
    for dy, dx in _DIRS:
        off = dy * Wp + dx
        # contacts: neighbouring labels without a depth step
        Lq1, Dq1 = _at(Li, dy, dx, P), _at(D, dy, dx, P)
        c_sel = (Lp > 0) & (Lq1 > 0) & (Lp != Lq1) & (np.abs(Dq1 - Dp) <= cfg.gap)
        np.add.at(contact, (Lp[c_sel], Lq1[c_sel]), 1)
        for dist in _DISTANCES:
            Dq = _at(D, dy * dist, dx * dist, P)
            with np.errstate(invalid="ignore"):
                step = finite_p & (Dq - Dp > cfg.gap)
            if not step.any():
                continue
            ip = flat_index[step]
            iq = ip + dist * off
            la, lb = Lf[ip], Lf[iq]
            exact = (la > 0) & (lb > 0) & (la != lb)
            if dist > 1:  # the pixel between belongs to one of the two, or to none
                lm = Lf[ip + off]
                exact &= (lm == la) | (lm == lb) | (lm == 0)
            else:
                # a sharp discontinuity whose region border is a pixel or two off: the
                # labels most common a few pixels back from p and on from q
                d0 = Df[iq] - Df[ip]
                with np.errstate(invalid="ignore"):
                    sharp = ((d0 > 2 * np.abs(Df[ip] - Df[ip - off]))
                             & (d0 > 2 * np.abs(Df[iq + off] - Df[iq])))
                loose = sharp & ~exact
                if loose.any():
                    ma = _mode(np.stack([Lf[ip[loose] - k * off] for k in range(_LABEL_REACH + 1)]))
                    mb = _mode(np.stack([Lf[iq[loose] + k * off] for k in range(_LABEL_REACH + 1)]))
                    la, lb = la.copy(), lb.copy()
                    la[loose], lb[loose] = ma, mb
                    exact = exact | (loose & (la > 0) & (lb > 0) & (la != lb))
            ok = exact
            if not ok.any():
                continue
            ip, iq, la, lb = ip[ok], iq[ok], la[ok], lb[ok]
            gap = Df[iq] - Df[ip]
            np.add.at(over, (la, lb), 1)
            key_l.append(la * n + lb)
            gap_l.append(gap)
            # slope of the occluded surface just inside it, away from the border
            ir = iq + _SLOPE_STEPS * off
            s_ok = (Lf[ir] == lb) & np.isfinite(Df[ir])
            slope_l.append(Df[iq][s_ok] - Df[ir][s_ok])
            slope_key_l.append((la * n + lb)[s_ok])
    gaps = _group(np.concatenate(key_l) if key_l else np.zeros(0, int),
                  np.concatenate(gap_l) if gap_l else np.zeros(0))
    slopes = _group(np.concatenate(slope_key_l) if slope_key_l else np.zeros(0, int),
                    np.concatenate(slope_l) if slope_l else np.zeros(0))
    outline = _outlines(index[L] * (L > 0), n)
    for key, vals in gaps.items():
        ia, ib = divmod(key, n)
        pairs = over[ia, ib] / _PER_PIXEL
        frac = pairs / max(outline[ib], 1.0)
        sv = slopes.get(key)
        slope = float(np.median(sv)) if sv is not None and len(sv) else 0.0
        if prune:
            if pairs < cfg.min_pairs or frac < cfg.min_border_fraction:
                continue
            if slope > cfg.max_slope and (frac < cfg.strong_border_fraction
                                           or slope > cfg.steep_slope):
                continue
            back = over[ib, ia] / _PER_PIXEL
            if pairs < back and back >= cfg.dominance * max(pairs, 1e-9):
                continue
        gap = float(np.median(vals))
        g.add_edge(ids[ia - 1], ids[ib - 1], pairs=float(pairs), gap=gap,
                   border_fraction=float(frac), slope=slope, strength=float(pairs * gap),
                   fraction=float(frac))
    if prune:
        for a, b in list(g.edges):
            if g.has_edge(a, b) and g.has_edge(b, a):
                pa, pb = g.edges[a, b]["pairs"], g.edges[b, a]["pairs"]
                if pa >= cfg.dominance * pb:
                    g.remove_edge(b, a)
    for ia in range(1, n):
        for ib in range(ia + 1, n):
            c = (contact[ia, ib] + contact[ib, ia]) / 6.0 + (over[ia, ib] + over[ib, ia]) / _PER_PIXEL
            if c >= cfg.min_pairs:
                g.graph["contact"][(ids[ia - 1], ids[ib - 1])] = float(c)
    if prune and not nx.is_directed_acyclic_graph(g):
        g = break_cycles(g)
    return g


def _mode(S: np.ndarray) -> np.ndarray:
    """Per column of ``S`` (k, M): its most common non-zero value (0 if none)."""
    counts = np.zeros(S.shape, dtype=np.int32)
    for j in range(S.shape[0]):
        counts += (S[j][None, :] == S) & (S[j][None, :] > 0)
    counts[S == 0] = -1
    return S[np.argmax(counts, axis=0), np.arange(S.shape[1])]


def _group(keys: np.ndarray, vals: np.ndarray) -> dict[int, np.ndarray]:
    if len(keys) == 0:
        return {}
    order = np.argsort(keys, kind="stable")
    keys, vals = keys[order], vals[order]
    cuts = np.flatnonzero(np.diff(keys)) + 1
    return {int(k): seg for k, seg in zip(keys[np.r_[0, cuts]], np.split(vals, cuts), strict=True)}


def _outlines(Li: np.ndarray, n: int) -> np.ndarray:
    """(n,) outline length [px] of each label: its pixels with a 4-neighbour of another
    label (or the image edge)."""
    P = np.pad(Li, 1, constant_values=-1)
    c = P[1:-1, 1:-1]
    edge = ((c != P[:-2, 1:-1]) | (c != P[2:, 1:-1]) | (c != P[1:-1, :-2])
            | (c != P[1:-1, 2:]))
    return np.bincount(c[edge & (c > 0)], minlength=n).astype(float)


def touching(g: nx.DiGraph, a: int, b: int) -> bool:
    """Whether regions a and b share a border (with or without a depth step)."""
    c = g.graph.get("contact", {})
    return (min(a, b), max(a, b)) in c or g.has_edge(a, b) or g.has_edge(b, a)


@dataclass(frozen=True)
class PickPlan:
    """What to grasp for a target: ``pick`` (the target itself when ``free``), the
    ``chain`` from the pick down to the target (``[pick, ..., target]``), and the free
    ancestors that were the alternatives."""

    target: int
    pick: int
    free: bool
    chain: tuple[int, ...]
    alternatives: tuple[int, ...]


def plan_pick(g: nx.DiGraph, target: int) -> PickPlan:
    """The target when nothing lies on it; else the free object above it whose weakest
    link to the target is strongest (the most certain obstacle), ties to the longer chain
    and then to the object covering most of the target."""
    if target not in g or g.in_degree(target) == 0:
        return PickPlan(target, target, True, (target,), ())
    anc = nx.ancestors(g, target)
    free = sorted(a for a in anc if g.in_degree(a) == 0)
    sub = g.subgraph(anc | {target})
    # widest path to the target: best[x] = (bottleneck, hops, next)
    best: dict[int, tuple[float, int, int | None]] = {target: (float("inf"), 0, None)}
    for x in reversed(list(nx.topological_sort(sub))):
        if x == target:
            continue
        opts = []
        for y in sub.successors(x):
            if y in best:
                bott, hops, _ = best[y]
                opts.append((min(bott, sub.edges[x, y]["strength"]), hops + 1, y))
        if opts:
            best[x] = max(opts, key=lambda o: (o[0], o[1]))
    if not free:  # cannot happen in a DAG, kept for safety
        free = sorted(anc)

    def key(f: int) -> tuple[float, int, float]:
        bott, hops, _ = best.get(f, (0.0, 0, None))
        cover = g.edges[f, target]["strength"] if g.has_edge(f, target) else 0.0
        return (bott, hops, cover)

    pick = max(free, key=key)
    chain = [pick]
    while chain[-1] != target:
        nxt = best[chain[-1]][2]
        if nxt is None:
            break
        chain.append(nxt)
    return PickPlan(target, pick, False, tuple(chain), tuple(f for f in free if f != pick))


def edge_metrics(estimated: nx.DiGraph, truth_edges: set[tuple[int, int]]) -> dict[str, float]:
    """Precision, recall and F1 of estimated edges against true (occluder, occluded) pairs."""
    est = {(int(a), int(b)) for a, b in estimated.edges}
    tp = len(est & truth_edges)
    p = tp / len(est) if est else 1.0
    r = tp / len(truth_edges) if truth_edges else 1.0
    f = 2 * p * r / (p + r) if p + r else 0.0
    return {"precision": p, "recall": r, "f1": f, "tp": tp, "estimated": len(est),
            "true": len(truth_edges)}
