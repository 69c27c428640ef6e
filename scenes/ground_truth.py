"""Occlusion ground truth: pairwise fractions, the pruned graph, first picks, difficulty.

Definitions (paper, FreeGraspData):

- ``F[a, b]``: the fraction of object b's amodal area (its silhouette with nothing in
  front) covered by object a lying in front of it, i.e. pixels where both cover the ray
  and a's surface is nearer to the camera than b's.
- The occlusion graph has an edge ``a -> b`` ("a occludes b") when ``F[a, b] >= 1%``.
- Cycle rule (mutual occlusion happens, e.g. two interleaved sticks): while the graph has
  a directed cycle, delete the cycle's weakest edge (smallest fraction; ties broken by the
  larger (a, b) id pair). A 2-cycle thus keeps the direction with the larger fraction.
  The result is a DAG, so first picks and difficulty are well defined.
- An object is *free* when nothing occludes it. The *acceptable first picks* for a target
  are the free objects among its occluders, their occluders and so on (its ancestors), or
  the target itself when it is free. All ancestors must go before the target can be
  picked; the *grasp sequence* removes them in topological order, then the target.
- Difficulty from the longest occluder chain above the target (hops to a free object):
  0 -> Easy, 1 -> Medium, > 1 -> Hard. Ambiguous: another instance of the target's class
  is in the scene.

Object ids are the 1-based instance ids of ``instances_objects``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum

import networkx as nx
import numpy as np

PRUNE_FRACTION = 0.01


class Difficulty(str, Enum):
    EASY = "Easy"
    MEDIUM = "Medium"
    HARD = "Hard"


def occlusion_fractions(object_depth: np.ndarray) -> np.ndarray:
    """``F`` (N, N) from per-object depth layers (N, H, W) [m], +inf where uncovered.

    ``F[a, b]`` = |{px: b covers px and depth_a(px) < depth_b(px)}| / |{px: b covers px}|;
    the diagonal is 0.
    """
    n = object_depth.shape[0]
    if n == 0:
        return np.zeros((0, 0))
    flat = object_depth.reshape(n, -1)
    F = np.zeros((n, n))
    for b in range(n):
        cover = np.isfinite(flat[b])
        area = int(cover.sum())
        if area == 0:
            continue
        db = flat[b, cover]
        F[:, b] = (flat[:, cover] < db[None, :]).sum(axis=1) / area
        F[b, b] = 0.0
    return F


def occlusion_pixels(object_depth: np.ndarray, a: int, b: int) -> tuple[int, float]:
    """Pixels where row ``a`` hides row ``b`` and the mean depth gap there [m]."""
    da, db = object_depth[a], object_depth[b]
    m = np.isfinite(db) & (da < db)
    n = int(m.sum())
    return n, float((db[m] - da[m]).mean()) if n else 0.0


@dataclass(frozen=True)
class OcclusionGraph:
    """A pruned, acyclic occlusion graph over instance ids. Edge a -> b: a occludes b,
    attribute ``fraction`` = F[a, b]."""

    graph: nx.DiGraph

    @classmethod
    def from_fractions(cls, ids: Sequence[int], F: np.ndarray,
                       threshold: float = PRUNE_FRACTION) -> OcclusionGraph:
        """Prune ``F`` (rows/cols in the order of ``ids``) at ``threshold`` and break cycles."""
        g = nx.DiGraph()
        g.add_nodes_from(int(i) for i in ids)
        for ia, a in enumerate(ids):
            for ib, b in enumerate(ids):
                if ia != ib and F[ia, ib] >= threshold:
                    g.add_edge(int(a), int(b), fraction=float(F[ia, ib]))
        return cls(break_cycles(g))

    @classmethod
    def from_edges(cls, ids: Iterable[int], edges: Iterable[tuple[int, int]],
                   fractions: Mapping[tuple[int, int], float] | None = None) -> OcclusionGraph:
        """From explicit ``(occluder, occluded)`` edges (e.g. a dataset's order file)."""
        g = nx.DiGraph()
        g.add_nodes_from(int(i) for i in ids)
        for a, b in edges:
            frac = 1.0 if fractions is None else float(fractions.get((a, b), 1.0))
            g.add_edge(int(a), int(b), fraction=frac)
        return cls(break_cycles(g))

    @property
    def ids(self) -> list[int]:
        return sorted(self.graph.nodes)

    def edges(self) -> list[tuple[int, int, float]]:
        return sorted((a, b, d["fraction"]) for a, b, d in self.graph.edges(data=True))

    def occluders(self, obj: int) -> list[int]:
        """Objects directly on top of ``obj``."""
        return sorted(self.graph.predecessors(obj))

    def occluded_by(self, obj: int) -> list[int]:
        """Objects ``obj`` lies on directly."""
        return sorted(self.graph.successors(obj))

    def is_free(self, obj: int) -> bool:
        return self.graph.in_degree(obj) == 0

    def free_objects(self) -> list[int]:
        return [n for n in self.ids if self.is_free(n)]

    def blockers(self, target: int) -> list[int]:
        """Every object that must be removed before ``target`` (its ancestors)."""
        return sorted(nx.ancestors(self.graph, target))

    def first_picks(self, target: int) -> list[int]:
        """Acceptable first picks: free ancestors, or ``[target]`` if it is free."""
        if self.is_free(target):
            return [target]
        return [n for n in self.blockers(target) if self.is_free(n)]

    def grasp_sequence(self, target: int) -> list[int]:
        """A shortest pick order ending with ``target``: its ancestors in topological order
        (smallest id first among the free ones), then the target."""
        sub = self.graph.subgraph([*self.blockers(target), target])
        return list(nx.lexicographical_topological_sort(sub))

    def depth(self, obj: int) -> int:
        """Longest hop count from ``obj`` up its occluder chains to a free object."""
        best: dict[int, int] = {}
        for n in nx.topological_sort(self.graph):
            preds = list(self.graph.predecessors(n))
            best[n] = 0 if not preds else 1 + max(best[p] for p in preds)
        return best[obj]

    def difficulty(self, obj: int) -> Difficulty:
        d = self.depth(obj)
        return Difficulty.EASY if d == 0 else Difficulty.MEDIUM if d == 1 else Difficulty.HARD


def break_cycles(g: nx.DiGraph) -> nx.DiGraph:
    """Remove the weakest edge of each directed cycle until none is left (module rule)."""
    g = g.copy()
    while True:
        try:
            cycle = nx.find_cycle(g)
        except nx.NetworkXNoCycle:
            return g
        weakest = min(cycle, key=lambda e: (g.edges[e[0], e[1]]["fraction"], -e[0], -e[1]))
        g.remove_edge(weakest[0], weakest[1])


def is_ambiguous(class_names: Mapping[int, str], target: int) -> bool:
    """Whether another instance shares the target's class."""
    name = class_names[target]
    return sum(1 for n in class_names.values() if n == name) > 1


def support_graph(contacts: Iterable[tuple[int, int, float]], min_normal_z: float = 0.5) -> nx.DiGraph:
    """Edges ``upper -> lower`` for contacts whose normal is mostly vertical (``upper``
    rests on ``lower``); id 0 is the workcell (bin floor, walls, table)."""
    g = nx.DiGraph()
    for upper, lower, nz in contacts:
        if upper != 0 and nz >= min_normal_z:
            g.add_edge(int(upper), int(lower))
    return g
