"""``bench grasp``: objects alone in the bin, picked through the default perception and
grasper (no truth), at the centre, against a wall and in a corner."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.tools.bench_grasp import placed_scene, run_one
from scenes.transforms import quat_wxyz_to_matrix


def _wall_gaps(scene) -> np.ndarray:
    """[m] from the object's footprint to the two walls it is nearest along x and y."""
    b = scene.workcell.red_bin
    pose = scene.poses[1]
    v = scene.objects[0].model().mesh.vertices @ quat_wxyz_to_matrix(
        np.array(pose.quaternion)).T + np.array(pose.position)
    reach = np.abs(v[:, :2] - np.array(b.centre)).max(axis=0)
    return np.array([b.inner_x, b.inner_y]) / 2 - reach


def test_placements_put_the_object_against_one_wall_or_into_a_corner() -> None:
    centre = np.sort(_wall_gaps(placed_scene("rubik's cube", 3, "centre")))
    wall = np.sort(_wall_gaps(placed_scene("rubik's cube", 3, "wall")))
    corner = np.sort(_wall_gaps(placed_scene("rubik's cube", 3, "corner")))
    assert centre[0] > 0.05
    assert wall[0] < 0.006 and wall[1] > 0.05
    assert corner[1] < 0.006
    with pytest.raises(ValueError, match="centre, wall, corner"):
        placed_scene("rubik's cube", 3, "shelf")


@pytest.mark.slow
@pytest.mark.parametrize(("cls", "placement"), [("lemon", "centre"), ("pear", "wall"),
                                                ("mug", "centre"), ("spoon", "centre")])
def test_ordinary_objects_are_picked_through_perception(cls: str, placement: str) -> None:
    r = run_one(cls, 0, placement)
    assert r["candidates"] > 0 and r["funnel"]["kept"] == r["candidates"]
    assert r["success"], r["reason"]
    assert 0 < r["estimate_s"] < 1.0


@pytest.mark.slow
def test_a_die_against_the_wall_is_picked_leaning_away_from_it() -> None:
    r = run_one("dice", 0, "wall")
    assert r["success"], r["reason"]
    assert 10.0 <= r["tilt_deg"] <= 30.0 + 1e-6


@pytest.mark.slow
def test_an_eraser_in_a_corner_is_pushed_out_then_picked() -> None:
    """No grasp reaches a flat eraser in a corner; without a push the pick fails, with
    one it is dragged into the open and picked on the second look."""
    r = run_one("eraser", 1, "corner", pushes=0)
    assert not r["success"] and r["candidates"] == 0 and r["pushed"] == 0
    r = run_one("eraser", 1, "corner")
    assert r["candidates"] == 0 and r["pushed"] == 1
    assert r["success"], r["reason"]
