"""``freegrasp bench clutter`` on a small bin: its counters add up."""

from __future__ import annotations

import pytest

from pipeline.bench_clutter import bench_clutter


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
