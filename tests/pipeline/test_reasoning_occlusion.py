"""The estimated occlusion graph against the truth on generated (physics-settled) scenes,
and the geometric reasoner end to end on the dataset generator's instructions.

The truth (``view.graph``, ``view.instances``) is used here only to score the estimate
and to build oracle marks; the estimate never sees it.
"""

from __future__ import annotations

import os
import time

import networkx as nx
import numpy as np
import pytest

from pipeline.localize.oracle import OracleLocalizer
from pipeline.reasoning import (
    GeometricReasoner,
    edge_metrics,
    estimate_bin,
    estimate_occlusion,
    estimate_regions,
    plan_pick,
)
from pipeline.stages import ReasonContext
from scenes.generate import generate_scene
from scenes.views import Observation, SceneView, observe

os.environ.setdefault("HF_HUB_OFFLINE", "1")
SEEDS = tuple(range(10))  # 5 scenes gave 23 edges: one scene could swing precision by 0.1
N_OBJECTS = 10  # settles in about 1 s a scene; full-size scenes (4-20) score alike


@pytest.fixture(scope="module")
def views() -> list[SceneView]:
    return [observe(generate_scene(s, n_objects=N_OBJECTS)) for s in SEEDS]


def _truth_edges(view: SceneView, ids) -> set[tuple[int, int]]:
    ids = set(ids)
    return {(a, b) for a, b, _ in view.graph.edges() if a in ids and b in ids}


def _pooled(results: list[dict]) -> tuple[float, float]:
    tp = sum(r["tp"] for r in results)
    return tp / max(1, sum(r["estimated"] for r in results)), tp / max(1, sum(r["true"] for r in results))


@pytest.mark.slow
def test_graph_from_true_masks_matches_the_truth(views: list[SceneView]) -> None:
    results = []
    for v in views:
        regions = {int(i): v.instances == i for i in v.object_ids if (v.instances == i).sum() >= 60}
        g = estimate_occlusion(v.depth, regions)
        assert nx.is_directed_acyclic_graph(g) and set(g.nodes) == set(regions)
        results.append(edge_metrics(g, _truth_edges(v, regions)))
    precision, recall = _pooled(results)
    print(f"occlusion edges, true masks: precision {precision:.2f} recall {recall:.2f}")
    assert precision >= 0.75 and recall >= 0.7  # measured 0.85 / 0.87 (0.90 / 0.87 on 48 scenes)


@pytest.mark.slow
def test_graph_from_estimated_regions_is_still_useful(views: list[SceneView]) -> None:
    results = []
    for v in views:
        obs = Observation.from_view(v)
        loc = OracleLocalizer(labelled=True)
        marks = loc.locate(obs)
        regions = estimate_regions(v.rgb, v.depth, marks, estimate_bin(v.rgb, v.depth, marks))
        by_instance = {loc.last_instances[k]: r for k, r in regions.items()}
        g = estimate_occlusion(v.depth, by_instance)
        results.append(edge_metrics(g, _truth_edges(v, by_instance)))
    precision, recall = _pooled(results)
    print(f"occlusion edges, estimated regions: precision {precision:.2f} recall {recall:.2f}")
    assert precision >= 0.6 and recall >= 0.3  # measured 0.78 / 0.68


@pytest.mark.slow
def test_bin_floor_is_found(views: list[SceneView]) -> None:
    v = views[0]
    frame = estimate_bin(v.rgb, v.depth)
    assert frame.source == "floor"
    b = v.scene.workcell.red_bin
    corners = np.array([[b.centre[0] + sx * b.inner_x / 2, b.centre[1] + sy * b.inner_y / 2,
                         b.floor_z] for sx in (-1, 1) for sy in (-1, 1)])
    uv, _ = v.camera.project(corners)
    expected = (*uv.min(axis=0), *uv.max(axis=0))
    assert np.allclose(frame.rect, expected, atol=6.0)
    assert abs(frame.floor_depth - (v.camera.position[2] - b.floor_z)) < 0.003


def test_plan_prefers_the_strongest_chain() -> None:
    g = nx.DiGraph()
    g.add_edge(2, 1, strength=5.0)  # 2 covers the target well
    g.add_edge(3, 1, strength=0.5)  # 3 barely
    g.add_edge(4, 2, strength=3.0)  # 4 lies on 2
    plan = plan_pick(g, 1)
    assert not plan.free and plan.pick == 4 and plan.chain == (4, 2, 1)
    assert plan.alternatives == (3,)
    assert plan_pick(g, 4).free and plan_pick(g, 99).free


@pytest.mark.slow
@pytest.mark.parametrize("truth_regions", [True, False])
def test_dataset_instructions_end_to_end(views: list[SceneView], truth_regions: bool) -> None:
    """Instructions written by the dataset generator for its scenarios: the grounded target
    and whether the chosen object is an acceptable first pick (RSR)."""
    from scenes.dataset_build import scenario_candidates

    reasoner = GeometricReasoner()
    grounded = rsr = n = 0
    times = []
    for v in views:
        obs = Observation.from_view(v)
        loc = OracleLocalizer(labelled=True)
        marks = loc.locate(obs)
        inst = loc.last_instances
        regions = {k: v.instances == i for k, i in inst.items()} if truth_regions else None
        for sc in scenario_candidates(v, np.random.default_rng(v.scene.seed)):
            for text in sc["instructions"]:
                t0 = time.perf_counter()
                d = reasoner.decide(obs, obs.rgb, marks, text, ReasonContext(regions=regions))
                times.append(time.perf_counter() - t0)
                n += 1
                grounded += inst.get(d.target_id) == sc["target"]
                rsr += inst.get(d.mark_id) in sc["first_picks"]
    print(f"{n} instructions: grounded {grounded / n:.2f}, RSR {rsr / n:.2f}, "
          f"median {1e3 * np.median(times):.0f} ms")
    assert n >= 30
    # measured here 0.98 / 0.95 grounded, RSR 0.89 / 0.65 (true masks / estimated regions);
    # on 48 full-size scenes (579 instructions) 0.98 / 0.95 and RSR 0.84 / 0.70
    assert grounded / n >= 0.85
    assert rsr / n >= (0.7 if truth_regions else 0.45)


@pytest.mark.slow
def test_decide_is_fast_once_the_model_is_loaded(views: list[SceneView]) -> None:
    v = max(views, key=lambda x: len(x.scene.objects))
    obs = Observation.from_view(v)
    marks = OracleLocalizer().locate(obs)
    reasoner = GeometricReasoner()
    reasoner.warm_up()
    reasoner.decide(obs, obs.rgb, marks, "the red thing next to the book", ReasonContext())
    times = []
    for text in ("the banana on the left", "the second cup from the right",
                 "the thing under the book"):
        t0 = time.perf_counter()
        reasoner.decide(obs, obs.rgb, marks, text, ReasonContext())
        times.append(time.perf_counter() - t0)
    print(f"{len(marks)} marks: {[round(1e3 * t) for t in times]} ms")
    # the target is 0.15 s on an idle machine (measured 35-90 ms with 15 marks); a loaded
    # CI machine gets slack, a per-call model load or re-embedding of the catalog would not
    assert np.median(times) < 0.6
