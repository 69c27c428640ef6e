"""The top-down grasp oracle never sends a finger onto the object: checked against the pad
boxes from the URDF kinematics (:func:`robots.gripper_geometry.pad_corners`), independently
of the oracle's own slice reasoning."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from robots.grasp_oracle import FRICTION_SAFETY, grasp_cost, surface_points, top_down_grasps
from robots.gripper import PAD_FRICTION
from robots.gripper_geometry import pad_corners
from robots.tools.bench_pick import single_object_scene
from scenes.catalog import ObjectModel, get_class
from scenes.generate import ObjectSpec
from scenes.physics import random_quaternion
from scenes.transforms import quat_wxyz_to_matrix

pytestmark = pytest.mark.slow  # long physics or a dataset build (make test-fast skips it)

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


def hand_built(name: str, points: np.ndarray, friction: float = 0.4) -> ObjectModel:
    """The convex hull of ``points`` [m] as a one-piece 100 g model, centred on its centre
    of mass."""
    mesh = trimesh.convex.convex_hull(points)
    mesh.apply_translation(-mesh.center_mass)
    return ObjectModel(name, get_class("bowl").colours[0], float(max(mesh.extents)), mesh,
                       np.zeros((len(mesh.faces), 3), np.uint8), (np.asarray(mesh.vertices),),
                       0.1, friction)


def frustum(name: str, r_bottom: float, r_top: float, height: float) -> ObjectModel:
    """A truncated cone [m] whose flank faces up at atan((r_bottom - r_top) / height)
    above the horizontal."""
    t = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
    ring = np.c_[np.cos(t), np.sin(t)]
    return hand_built(name, np.vstack([np.c_[r_bottom * ring, np.zeros(48)],
                                       np.c_[r_top * ring, np.full(48, height)]]))


def prism(name: str, flank_deg: float) -> ObjectModel:
    """A 100 mm long bar [m] (along y), 40 mm wide at its foot and 20 mm tall, with a
    vertical side at -x and, at +x, a flank facing ``flank_deg`` above the horizontal
    (0: a box)."""
    top = 0.02 - 0.02 * np.tan(np.radians(flank_deg))
    xz = np.array([(-0.02, 0.0), (0.02, 0.0), (top, 0.02), (-0.02, 0.02)])
    return hand_built(name, np.vstack([np.c_[xz[:, 0], np.full(4, y), xz[:, 1]]
                                       for y in (-0.05, 0.05)]))


def standing(model: ObjectModel) -> np.ndarray:
    T = np.eye(4)
    T[:2, 3] = (0.5, 0.0)
    T[2, 3] = FLOOR - float(model.mesh.vertices[:, 2].min())
    return T


@pytest.mark.parametrize(("r_bottom", "r_top", "height"), [
    (0.030, 0.010, 0.020),  # 45 degrees: tan 1.0
    (0.030, 0.018, 0.020),  # 31 degrees: tan 0.6
])
def test_no_grasp_on_a_flank_steeper_than_friction_holds(r_bottom: float, r_top: float,
                                                         height: float) -> None:
    """Widest at the floor, which the pads must clear, a frustum can only be pinched on its
    up-facing flank: squeezed, it is pushed down out of the pads. With mu = 2.0 x 0.4 and
    half of it usable (tan 0.4), no candidate may pinch a flank of tan 0.6 or more."""
    model = frustum(f"frustum {r_bottom} {r_top} {height}", r_bottom, r_top, height)
    assert FRICTION_SAFETY * PAD_FRICTION * model.friction < (r_bottom - r_top) / height
    assert top_down_grasps(model, standing(model), FLOOR) == []


def test_contact_slope_of_a_gentle_flank_and_of_an_undercut() -> None:
    """A 10-degree flank (tan 0.176) is graspable and its measured slope is the flank's;
    the same frustum upside down (widest at the top: an undercut) has slope 0."""
    gentle = frustum("frustum gentle", 0.025, 0.025 - 0.03 * np.tan(np.radians(10)), 0.03)
    grasps = top_down_grasps(gentle, standing(gentle), FLOOR)
    assert grasps
    assert abs(grasps[0].slope - np.tan(np.radians(10))) < 0.03
    upside = frustum("frustum undercut", 0.012, 0.030, 0.030)
    grasps = top_down_grasps(upside, standing(upside), FLOOR)
    assert grasps and all(g.slope == 0.0 for g in grasps)


def test_a_vertical_wall_opposite_does_not_save_a_steep_flank() -> None:
    """A bar with one vertical side and a 31-degree flank (tan 0.6; the mean of the two
    contacts' angles, 15.5 degrees, would pass): no grasp across its middle; the same bar
    with two vertical sides is grasped there, its slope 0. (Grasps across a corner at the
    bar's ends pinch its vertical end face and are allowed.)"""

    def across_the_middle(model: ObjectModel) -> list:  # type: ignore[type-arg]
        return [g for g in top_down_grasps(model, standing(model), FLOOR)
                if abs(g.T_world_tcp[1, 3]) < 0.02 and abs(g.T_world_tcp[0, 0]) > 0.85]

    assert across_the_middle(prism("bar 31", 31.0)) == []
    grasps = across_the_middle(prism("bar 0", 0.0))
    assert grasps and all(g.slope < 1e-6 for g in grasps)
    assert abs(grasps[0].width - 0.04) < 0.002


@pytest.mark.parametrize("seed", [0, 2, 4])
def test_spray_bottle_lying_flat_is_taken_by_its_body(seed: int) -> None:
    """The benchmark's spray bottles lying flat: the best grasp pinches the body across,
    through the centre of mass, not the nozzle head 11 cm along (a 0.4 x 0.27 wide body
    was wider than the stroke, and the head slipped out of the pads when lifted)."""
    scene = single_object_scene("spray bottle", seed)
    model = scene.objects[0].model()
    best = top_down_grasps(model, scene.poses[1].matrix(), scene.workcell.red_bin.floor_z)[0]
    assert best.along < 0.1 * model.size and best.offset < 0.01
    assert 0.04 < best.width <= 0.080
