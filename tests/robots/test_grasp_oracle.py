"""The top-down grasp oracle never sends a finger onto the object: checked against the pad
boxes from the URDF kinematics (:func:`robots.gripper_geometry.pad_corners`), independently
of the oracle's own slice reasoning."""

from __future__ import annotations

import numpy as np
import pytest

from robots.bench_pick import single_object_scene
from robots.grasp_oracle import grasp_cost, surface_points, top_down_grasps
from robots.gripper_geometry import pad_corners
from scenes.catalog import get_class
from scenes.generate import ObjectSpec
from scenes.physics import random_quaternion
from scenes.transforms import quat_wxyz_to_matrix

FLOOR = 0.01
PRESHAPE_MARGIN = 0.02  # robots.pick.PickConfig.preshape_margin


def resting(cls: str, seed: int) -> tuple[object, np.ndarray]:
    """The class's middle size in a random orientation, its lowest point on the floor."""
    rng = np.random.default_rng(seed)
    c = get_class(cls)
    model = ObjectSpec(1, cls, c.colours[0].name, float(np.mean(c.size_range))).model()
    T = np.eye(4)
    T[:3, :3] = quat_wxyz_to_matrix(random_quaternion(rng))
    T[:2, 3] = (0.5, 0.0)
    T[2, 3] = FLOOR - float((model.mesh.vertices @ T[:3, :3].T)[:, 2].min())
    return model, T


def assert_pads_clear(model, T: np.ndarray, floor: float) -> int:  # type: ignore[no-untyped-def]
    """Descending with the pads open to ``width + 2 cm``, neither pad box (swept down from
    above: its footprint and everything above its lowest point) holds an object point, for
    every candidate; returns how many were checked."""
    P = surface_points(model) @ T[:3, :3].T + T[:3, 3]
    grasps = top_down_grasps(model, T, floor)
    for g in grasps:
        L = (P - g.T_world_tcp[:3, 3]) @ g.T_world_tcp[:3, :3]  # tcp frame, z down
        corners = pad_corners(min(0.085, g.width + PRESHAPE_MARGIN))
        for side in (-1.0, 1.0):
            pad = corners[np.sign(corners[:, 0]) == side]
            lo, hi = pad.min(0), pad.max(0)
            inside = ((L[:, 0] > lo[0] - 1e-3) & (L[:, 0] < hi[0] + 1e-3)
                      & (np.abs(L[:, 1]) < hi[1] + 1e-3) & (L[:, 2] < hi[2]))
            assert not inside.any(), (side, g.width, L[inside][:3])
    return len(grasps)


@pytest.mark.parametrize("cls", ["teddy bear", "spray bottle", "scissors", "bowl", "mug",
                                 "banana"])
def test_no_object_point_in_a_pad_column_at_the_preshape(cls: str) -> None:
    assert sum(assert_pads_clear(*resting(cls, seed), FLOOR) for seed in range(2)) > 0


@pytest.mark.parametrize("seed", [1, 2])
def test_pads_clear_a_teddy_lying_on_its_back(seed: int) -> None:
    """The benchmark's teddies of seeds 1 and 2: a grasp whose slice was cut with the reach
    of a wider one once put a pad on a paw."""
    scene = single_object_scene("teddy bear", seed)
    assert assert_pads_clear(scene.objects[0].model(), scene.poses[1].matrix(),
                             scene.workcell.red_bin.floor_z) > 0


def test_candidates_come_cheapest_first_and_fit_the_stroke() -> None:
    model, T = resting("mug", 1)
    grasps = top_down_grasps(model, T, FLOOR)
    costs = [grasp_cost(g) for g in grasps]
    assert grasps and costs == sorted(costs)
    for g in grasps:
        assert 0.006 <= g.width <= 0.080
        assert g.overlap > 0.0  # the pads touch the slice
        assert np.allclose(g.T_world_tcp[:3, 2], [0, 0, -1])
