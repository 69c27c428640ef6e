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
