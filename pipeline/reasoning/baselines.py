"""Baselines and ablations of the geometric reasoner, for the evaluation's side-by-side
tables. All three ground the instruction exactly as ``geometric`` does (same parser,
embedding, colours, positions); they differ only in what they grasp for the grounded
target:

- ``thinkgrasp-style``: always the target, never an obstacle. ThinkGrasp has no
  obstruction reasoning; this is its choice rule on our perception, not ThinkGrasp itself
  (GPT-4o with a 3x3 grid, LangSAM, GraspNet).
- ``random-free``: a random object with nothing on it in the estimated occlusion graph
  (target or not), seeded per step, so a run repeats: what chance achieves with the same
  grounding and graph.
- ``oracle-graph``: the paper's rule on the simulator's true occlusion graph instead of
  the estimated one (an ablation: an upper bound for occlusion estimation). Its name
  starts with ``oracle``, so the truth firewall hands it ``obs.truth``.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from typing import Any

import networkx as nx
import numpy as np

from pipeline.reason_oracle import mark_instances
from pipeline.reasoning.geometric import GeometricConfig, GeometricReasoner
from pipeline.reasoning.obstruction import PickPlan
from pipeline.records import Mark
from pipeline.stages import ReasonContext
from scenes.errors import FreeGraspError
from scenes.views import Observation


class ThinkGraspStyleReasoner(GeometricReasoner):
    """Grasps the grounded target whatever lies on it (see the module docstring)."""

    name = "thinkgrasp-style"

    def plan(self, graph: nx.DiGraph, target: int, obs: Observation,
             context: ReasonContext) -> tuple[PickPlan, str]:
        on_top = sorted(graph.predecessors(target)) if target in graph else []
        why = (f"target {target} grasped directly (thinkgrasp-style: no obstruction "
               f"reasoning{'; under ' + str(on_top) if on_top else ''})")
        return PickPlan(target, target, True, (target,), ()), why


class RandomFreeReasoner(GeometricReasoner):
    """Grasps a random free object (see the module docstring)."""

    name = "random-free"

    def __init__(self, config: GeometricConfig | None = None, seed: int = 0,
                 **kw: Any) -> None:
        """``seed`` of the draws (mixed with the step and the image, so each step of each
        scene has its own draw and a rerun the same one)."""
        super().__init__(config, **kw)
        if not isinstance(seed, int) or seed < 0:
            raise FreeGraspError(f"random-free seed must be an integer >= 0, got {seed!r}")
        self.seed = seed

    def plan(self, graph: nx.DiGraph, target: int, obs: Observation,
             context: ReasonContext) -> tuple[PickPlan, str]:
        free = sorted(int(n) for n in graph.nodes if graph.in_degree(n) == 0)
        if not free:  # an acyclic graph always has one; kept for safety
            free = sorted(int(n) for n in graph.nodes)
        image = zlib.crc32(np.ascontiguousarray(obs.rgb).tobytes())
        rng = np.random.default_rng([self.seed, int(context.step), image])
        pick = int(free[int(rng.integers(len(free)))])
        why = (f"random-free: mark {pick} drawn from the {len(free)} free objects {free} "
               f"(the grounded target is {target})")
        return PickPlan(target, pick, pick == target, (pick,) if pick == target
                        else (pick, target), tuple(f for f in free if f != pick)), why


class OracleGraphReasoner(GeometricReasoner):
    """The paper's rule on the true occlusion graph (see the module docstring)."""

    name = "oracle-graph"

    def occlusion_graph(self, obs: Observation, marks: Sequence[Mark],
                        regions: Mapping[int, np.ndarray]) -> nx.DiGraph:
        if obs.truth is None:
            raise FreeGraspError("the oracle-graph reasoner needs simulator truth; use "
                                 "--reasoner geometric on real images")
        estimated = super().occlusion_graph(obs, marks, regions)
        inst = mark_instances(obs, marks)
        by_instance: dict[int, list[int]] = {}
        for mid, i in inst.items():
            if i:
                by_instance.setdefault(i, []).append(mid)
        g = nx.DiGraph()
        g.add_nodes_from(m.id for m in marks)
        g.graph["contact"] = estimated.graph.get("contact", {})
        for a, b, fraction in obs.truth.graph.edges():
            for ma in by_instance.get(a, []):
                for mb in by_instance.get(b, []):
                    g.add_edge(ma, mb, pairs=1.0, gap=0.0, strength=float(fraction),
                               fraction=float(fraction))
        return g
