"""``freegrasp bench clutter`` on a small bin: its counters add up."""

from __future__ import annotations

import pytest

from pipeline.tools.bench_clutter import bench_clutter


@pytest.mark.slow
def test_clutter_counters_on_a_small_bin() -> None:
    r = bench_clutter(sizes=(4,), scenes=1, picks=1, seed=3)
    v = r["sizes"]["4"]
    assert r["freeze"] == "idle" and v["picks"] == 1
    assert 0.0 <= v["success_rate"] <= 1.0
    assert v["sim_s_per_pick"] > 3.0 and v["wall_s_per_pick"] > 0.0
    assert v["wall_per_sim"] == pytest.approx(v["wall_s_per_pick"] / v["sim_s_per_pick"])
    split = v["split_s"]
    # the physics clock only runs while stepping, the planner's includes its checks
    assert 0.0 < split["physics"] + split["waking"] <= v["wall_s_per_pick"] + 1e-6
    assert 0.0 < split["checks"] <= split["planning"] + 0.5
    assert len(v["episode_wall_s"]) == 1 and v["episode_wall_s"][0] >= v["wall_s_per_pick"]


def test_clutter_plans_on_the_region_the_pipeline_perceived() -> None:
    """The grasp mask of a benchmark pick is the perceived region of the chosen mark (what
    a pipeline step plans on), not a second segmentation."""
    from collections import Counter
    from types import SimpleNamespace

    import numpy as np

    from pipeline.backends import BackendChoice
    from pipeline.tools.bench_clutter import pick_free_object
    from scenes.generate import generate_scene
    from scenes.views import Observation, observe

    obs = Observation.from_view(observe(generate_scene(5, n_objects=6)))
    pipeline = BackendChoice(localizer="oracle", recognizer="none").build()
    seen = pipeline.perceive(obs)
    planned: list[np.ndarray] = []
    estimate = pipeline.grasper.estimate

    found: list[int] = []

    def spy(o, mask):
        assert o.truth is None  # the grasper never sees the simulator's truth
        planned.append(mask.mask.copy())
        found.append(len(estimate(o, mask)))
        return estimate(o, mask)

    pipeline.grasper.estimate = spy
    world = SimpleNamespace(pick_and_place=lambda T, w, inst: SimpleNamespace(
        refused=False, success=True, held=inst, failure="", reason="", sim_seconds=4.0,
        wall_seconds=1.0))
    tally: Counter[str] = Counter()
    r = pick_free_object(world, obs, np.random.default_rng(0), pipeline, tally)
    assert r is not None and planned
    assert tally == Counter(estimated=len(found), no_candidate=found.count(0))
    mark = {inst: m for m, inst in pipeline.localizer.last_instances.items()}[r["instance"]]
    assert np.array_equal(planned[-1], seen.regions[mark])
    assert r["instance"] in obs.truth.graph.free_objects()


@pytest.mark.slow
def test_an_object_no_grasp_reaches_is_pushed_then_picked() -> None:
    """An eraser alone in a corner has no grasp: without a push nothing can be picked;
    with one it is dragged into the open (the simulator's pose moves) and the next look
    picks it."""
    from collections import Counter

    import numpy as np

    from pipeline.backends import BackendChoice
    from pipeline.tools.bench_clutter import pick_free_object
    from pipeline.tools.bench_grasp import placed_scene
    from robots.world import SimWorld

    pipeline = BackendChoice(localizer="oracle", recognizer="none").build()
    with SimWorld(placed_scene("eraser", 1, "corner"), settle=0.3) as world:
        tally: Counter[str] = Counter()
        assert pick_free_object(world, world.observe(), np.random.default_rng(0), pipeline,
                                tally) is None
        assert tally == Counter(estimated=1, no_candidate=1)
        before = world.object_pose(1)[:2, 3].copy()
        r = pick_free_object(world, world.observe(), np.random.default_rng(0), pipeline,
                             tally, push=True)
        assert r is not None and r["pushed"] == 1, r
        moved = float(np.linalg.norm(world.object_pose(1)[:2, 3] - before))
        assert r["moved"] == pytest.approx(moved, abs=1e-3) and moved > 0.01
        assert r["sim_s"] > 0 and r["wall_s"] > 0
        r = pick_free_object(world, world.observe(), np.random.default_rng(0), pipeline,
                             tally, push=True)
        assert r is not None and "pushed" not in r and r["instance"] == 1
        assert r["success"], r["reason"]


def test_a_negative_push_count_is_refused() -> None:
    with pytest.raises(ValueError, match="pushes must be >= 0"):
        bench_clutter(sizes=(4,), scenes=1, picks=1, pushes=-1)
