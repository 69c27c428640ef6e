"""Which objects lie on which, from depth along shared region borders (no ground truth).

Where two regions meet, pixel pairs straddling the border (1 and 2 px apart, along rows,
columns and diagonals) compare depths: the side nearer the camera by more than
``gap`` [m] lies on the other there. For each ordered pair the votes give an edge
``occluder -> occluded`` with

- ``pairs``: border pixel pairs voting for it (a border length [px]),
- ``gap``: their median depth gap [m],
- ``border_fraction``: ``pairs`` over the occluded region's outline length,
- ``strength``: ``pairs * gap`` [px m], and ``fraction`` = ``border_fraction`` (the
  attribute ``scenes.ground_truth.break_cycles`` compares).

Edges with too few pairs or too small a border fraction are pruned; a pair voted both
ways keeps the stronger direction when it clearly dominates (else both go to the cycle
rule); remaining cycles lose their weakest edge. Contact borders (no depth step) are kept
in ``graph.graph["contact"]`` for "next to".
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import networkx as nx
import numpy as np

from pipeline.reasoning.regions import label_image
from scenes.ground_truth import break_cycles

_DIRS = ((0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))
_DISTANCES = (1, 2)
_PER_PIXEL = 9.0  # pair votes per pixel of a straight border (3 directions, d = 1 and 2)
_SLOPE_STEPS = 3  # how far [px] into the occluded region its slope is measured


@dataclass(frozen=True)
class OcclusionConfig:
    """``gap`` depth step [m] that counts as lying on; an edge needs ``min_pairs`` border
    pixels and ``min_border_fraction`` of the occluded outline, and when the occluded
    surface falls away towards the border by more than ``max_slope`` [m] over
    ``_SLOPE_STEPS`` px (its own silhouette: the two lie side by side, the upper one only
    overhangs a sliver) it needs ``strong_border_fraction``. ``dominance``: ratio by which
    one direction of a mutual pair must win to drop the other."""

    gap: float = 0.005
    min_pairs: float = 3.0
    min_border_fraction: float = 0.015
    max_slope: float = 0.001
    strong_border_fraction: float = 0.06
    dominance: float = 3.0


def _at(X: np.ndarray, dy: int, dx: int, pad: int) -> np.ndarray:
    """``out[y, x] = X[y + dy, x + dx]`` for X padded by ``pad`` (the padding fills outside)."""
    H, W = X.shape[0] - 2 * pad, X.shape[1] - 2 * pad
    return X[pad + dy:pad + dy + H, pad + dx:pad + dx + W]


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
    index = np.zeros(max(ids) + 1, dtype=np.int64)
    index[ids] = np.arange(1, len(ids) + 1)
    n = len(ids) + 1
    P = max(_DISTANCES) + _SLOPE_STEPS + 1
    Li = np.pad(index[L] * (L > 0), P, constant_values=0)
    D = np.pad(np.where(np.isfinite(depth), depth, np.nan).astype(np.float64), P,
               constant_values=np.nan)
    Lp, Dp = _at(Li, 0, 0, P), _at(D, 0, 0, P)
    over = np.zeros((n, n))
    contact = np.zeros((n, n))
    gap_l: list[np.ndarray] = []
    key_l: list[np.ndarray] = []
    slope_l: list[np.ndarray] = []
    slope_key_l: list[np.ndarray] = []
    base = (Lp > 0) & np.isfinite(Dp)
    for dy, dx in _DIRS:
        for dist in _DISTANCES:
            Lq = _at(Li, dy * dist, dx * dist, P)
            Dq = _at(D, dy * dist, dx * dist, P)
            sel = base & (Lq > 0) & (Lq != Lp) & np.isfinite(Dq)
            if dist > 1:  # the pixel between belongs to one of the two, or to none (a
                Lm = _at(Li, dy, dx, P)  # watershed line between the regions)
                sel &= (Lm == Lp) | (Lm == Lq) | (Lm == 0)
            if not sel.any():
                continue
            gap = (Dq - Dp)[sel]  # > 0: p (in a) nearer than q (in b)
            la, lb = Lp[sel], Lq[sel]
            up = gap > cfg.gap
            flat = np.abs(gap) <= cfg.gap
            np.add.at(over, (la[up], lb[up]), 1)
            np.add.at(contact, (la[flat], lb[flat]), 1)
            key_l.append(la[up] * n + lb[up])
            gap_l.append(gap[up])
            # slope of the occluded surface just inside it, away from the border
            k = dist + _SLOPE_STEPS
            Lr, Dr = _at(Li, dy * k, dx * k, P), _at(D, dy * k, dx * k, P)
            s_sel = sel.copy()
            s_sel[sel] = up
            s_sel &= (Lr == Lq) & np.isfinite(Dr)
            slope_l.append((Dq - Dr)[s_sel])
            slope_key_l.append(Lp[s_sel] * n + Lq[s_sel])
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
            if slope > cfg.max_slope and frac < cfg.strong_border_fraction:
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
            c = (contact[ia, ib] + contact[ib, ia] + over[ia, ib] + over[ib, ia]) / (2 * _PER_PIXEL)
            if c >= cfg.min_pairs:
                g.graph["contact"][(ids[ia - 1], ids[ib - 1])] = float(c)
    if prune and not nx.is_directed_acyclic_graph(g):
        g = break_cycles(g)
    return g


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
