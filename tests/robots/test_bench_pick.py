"""The pick benchmark runs an episode, reports its figures and ends with one JSON line;
its scene and grasp oracle behave."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robots.grasp_oracle import top_down_grasps
from robots.gripper_geometry import pad_reach
from robots.tools.bench_pick import main_bench_pick, single_object_scene


@pytest.mark.slow
def test_main_bench_pick_ends_with_one_json_line(capsys: pytest.CaptureFixture[str]) -> None:
    r = main_bench_pick(seeds=1, classes=["rubik's cube"], workers=1)
    captured = capsys.readouterr()
    lines = captured.out.strip().splitlines()
    assert "rubik's cube" in lines[2]
    assert captured.err.startswith("[1/1] rubik's cube seed 0: ok (")  # progress, on stderr
    summary = json.loads(lines[-1])
    for key in ("success_rate", "min_class_success", "class_success", "wall_per_sim",
                "sim_s_per_cycle", "faster_than_real_time", "classes_below_target"):
        assert key in summary
    assert summary["class_success"] == {"rubik's cube": 1.0}, r["classes"]
    assert 5.0 < summary["sim_s_per_cycle"] < 30.0 and summary["wall_per_sim"] > 0


def test_single_object_scene_is_settled_near_the_bin_centre() -> None:
    a = single_object_scene("soda can", 3)
    b = single_object_scene("soda can", 3)
    assert a.poses == b.poses  # deterministic in the seed
    p = np.array(a.poses[1].position)
    assert np.linalg.norm(p[:2] - np.array(a.workcell.red_bin.centre)) < 0.06
    assert single_object_scene("soda can", 3, draw=1).poses != a.poses
    assert single_object_scene("soda can", 3, draw=1).objects == a.objects  # same instance


@pytest.mark.slow
def test_oracle_grasps_point_down_fit_the_gripper_and_clear_the_floor() -> None:
    scene = single_object_scene("marker", 0)
    model, T = scene.objects[0].model(), scene.poses[1].matrix()
    floor = scene.workcell.red_bin.floor_z
    grasps = top_down_grasps(model, T, floor)
    assert grasps
    g = grasps[0]
    R = g.T_world_tcp[:3, :3]
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(R[:, 2], [0, 0, -1])  # approach straight down
    assert 0.0 < g.width < 0.080 and g.offset < 0.01  # through the centre, fits the 2F-85
    assert g.T_world_tcp[2, 3] >= floor + pad_reach(g.width - 0.005)  # pads above the floor
    # the closing direction is across the marker (its narrow side), not along it
    long_axis = T[:3, int(np.argmax(model.extents))]
    assert abs(R[:, 0] @ long_axis) < 0.3


@pytest.mark.slow
def test_upright_bowl_is_grasped_by_its_rim_with_the_line_through_its_centre() -> None:
    """A 15 cm bowl is wider than the stroke: the only top-down grasps pinch its wall, the
    closing line radial (through the bowl's axis), the inner pad inside the bowl."""
    from scenes.generate import ObjectSpec

    model = ObjectSpec(1, "bowl", "white", 0.15).model()
    floor = 0.01
    T = np.eye(4)
    T[2, 3] = floor - float(model.mesh.vertices[:, 2].min())
    grasps = top_down_grasps(model, T, floor)
    assert grasps
    v = model.mesh.vertices
    rim_radius = float(np.max(np.hypot(v[:, 0], v[:, 1])))
    top = float(v[:, 2].max()) + T[2, 3]
    for g in grasps:
        p = g.T_world_tcp[:3, 3]
        radial = np.hypot(p[0], p[1])
        assert g.offset < 0.006  # the closing line passes (near) the bowl's axis
        assert abs(abs(g.T_world_tcp[:3, 0] @ np.array([p[0], p[1], 0]) / radial) - 1) < 0.02
        assert rim_radius - 0.05 < radial < rim_radius  # on the wall, not the middle
        assert g.width < 0.06  # the wall, not the bowl
    best = grasps[0]
    p = best.T_world_tcp[:3, 3]
    assert best.width < 0.03  # the upper wall alone
    assert top - 0.03 < p[2] < top + 0.01  # the tcp near the rim ...
    assert p[2] - pad_reach(best.width) < top - 0.015  # ... the pads 15+ mm down the wall
