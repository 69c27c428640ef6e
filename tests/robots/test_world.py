"""SimWorld end to end: pick-and-place, failure kinds, e-stop, refusals, observation."""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator

import numpy as np
import pytest
from robot_scenes import placed_scene, top_grasp

from robots.executor import JointState
from robots.grasp_oracle import top_down_grasps
from robots.gripper_geometry import pad_reach
from robots.pick import PARK_Q, PickConfig
from robots.world import SimWorld
from scenes.camera import Intrinsics
from scenes.catalog import get_class
from scenes.generate import ObjectSpec, Pose, Scene
from scenes.scene_store import write_scene_folder
from scenes.transforms import matrix_to_quat_wxyz, rot_x
from scenes.views import default_camera
from scenes.workcell import Bin, Workcell

pytestmark = pytest.mark.slow  # long physics or a dataset build (make test-fast skips it)

CAN, CUBE, MARKER = 1, 2, 3


@pytest.fixture(scope="module")
def world() -> Iterator[SimWorld]:
    scene = placed_scene([("soda can", 0.125, (0.43, -0.10), 0.0),
                          ("rubik's cube", 0.055, (0.57, 0.10), 0.3),
                          ("marker", 0.135, (0.50, 0.03), 0.4)])
    with SimWorld(scene) as w:
        yield w


@pytest.fixture
def fresh(world: SimWorld) -> SimWorld:
    world.reset()
    return world


def _grasp(w: SimWorld, i: int):
    return top_down_grasps(w.model(i), w.object_pose(i), w.workcell.red_bin.floor_z)[0]


def _arm(w: SimWorld) -> np.ndarray:
    return w.joint_state().q.copy()


@pytest.mark.parametrize("instance", [CAN, CUBE, MARKER], ids=["soda can", "cube", "marker"])
def test_pick_and_place_ends_in_the_blue_bin(fresh: SimWorld, instance: int) -> None:
    w = fresh
    states: list[JointState] = []
    g = _grasp(w, instance)
    out = w.pick_and_place(g.T_world_tcp, g.width, expected=instance,
                           on_joint_state=states.append)
    assert out.failure is None, out.reason
    assert out.success and out.held == instance and out.kept and out.placed
    assert w.in_blue_bin(instance)
    assert all(w.in_red_bin(i) for i in w.object_ids() if i != instance)
    assert w.at_park()
    assert [p for p, _ in out.phases][:5] == ["approach", "descend", "close", "lift", "transfer"]
    # streamed joint states: >= 30 Hz of simulated time, no gap, monotonic
    t = np.array([s.t for s in states])
    assert len(states) >= 30 * out.sim_seconds * 0.95
    assert np.all(np.diff(t) > 0) and np.diff(t).max() <= 1 / 30 + 1e-9
    assert states[0].names[0] == "shoulder_pan_joint" and states[0].q.shape == (6,)


def test_closing_on_nothing_is_a_P_failure(fresh: SimWorld) -> None:
    out = fresh.pick_and_place(top_grasp(0.57, -0.08, 0.04, math.pi / 2), 0.03)
    assert out.failure == "P" and out.held is None and not out.refused
    assert "closed on nothing" in out.reason
    assert fresh.at_park() and fresh.gripper.opening() > 0.08


def test_grasping_another_object_than_expected_is_a_P_failure(fresh: SimWorld) -> None:
    g = _grasp(fresh, CUBE)
    out = fresh.pick_and_place(g.T_world_tcp, g.width, expected=CAN)
    assert out.failure == "P" and out.held == CUBE  # identified by contacts
    assert "not the expected object 1" in out.reason


def test_an_object_that_slips_is_an_M_failure(fresh: SimWorld) -> None:
    w = fresh
    w.client.changeDynamics(w.body(MARKER), -1, lateralFriction=0.01)
    g = _grasp(w, MARKER)
    out = w.pick_and_place(g.T_world_tcp, g.width, expected=MARKER)
    assert out.failure == "M" and out.held == MARKER and not out.kept and not out.placed
    assert "was lost during the" in out.reason
    assert w.in_red_bin(MARKER)


def test_emergency_stop_mid_transfer_then_recover_and_reset(fresh: SimWorld) -> None:
    w = fresh
    stop = threading.Event()

    def cb(s: JointState) -> None:
        if s.phase == "transfer":
            stop.set()

    g = _grasp(w, CAN)
    out = w.pick_and_place(g.T_world_tcp, g.width, expected=CAN, on_joint_state=cb, stop=stop)
    assert out.stopped and out.failure is None and out.held == CAN and not out.placed
    assert "emergency stop during transfer" in out.reason
    # the robot holds still where it stopped; nothing keeps moving it
    q_stop = _arm(w)
    assert np.abs(w.executor.qd()).max() < 0.05
    w.executor.wait(0.5, "idle")
    assert np.abs(_arm(w) - q_stop).max() < 2e-3
    assert not w.at_park()
    # a later pick recovers (opens, goes home) and works
    g = _grasp(w, CUBE)
    out2 = w.pick_and_place(g.T_world_tcp, g.width, expected=CUBE)
    assert out2.success, out2.reason
    # and reset() restores the loaded scene
    w.reset()
    assert w.at_park() and w.sim_time == 0.0
    assert all(w.in_red_bin(i) for i in (CAN, CUBE, MARKER))


def _nan_pose() -> np.ndarray:
    T = top_grasp(0.5, 0.0, 0.05)
    T[0, 3] = math.nan
    return T


def _tilted_up() -> np.ndarray:
    T = top_grasp(0.5, 0.0, 0.05)
    T[:3, :3] = T[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # approach pointing up
    return T


BAD = {
    "nan pose": (_nan_pose(), None, "NaN"),
    "not 4x4": (np.eye(3), None, "4x4"),
    "not rigid": (np.diag([2.0, 1.0, 1.0, 1.0]), None, "not a rigid transform"),
    "nan width": (top_grasp(0.5, 0.0, 0.05), math.nan, "width"),
    "too wide": (top_grasp(0.5, 0.0, 0.05), 0.2, "exceeds"),
    "outside the bin": (top_grasp(0.15, -0.45, 0.05), None, "outside the red bin"),
    "from below": (_tilted_up(), None, "from straight down"),
    "finger on the wall": (top_grasp(0.50, 0.195, 0.04, math.pi / 2), None, "red_bin wall"),
    "finger on the can": (top_grasp(0.43 + 0.072, -0.10, 0.04), None, "object 1 (soda can)"),
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_grasps_are_refused_before_any_motion(world: SimWorld, name: str) -> None:
    T, width, words = BAD[name]
    q0, t0 = _arm(world), world.sim_time
    calls: list[JointState] = []
    out = world.pick_and_place(T, width, on_joint_state=calls.append)
    assert out.refused and out.failure == "P" and out.held is None
    assert words in out.reason and out.reason.startswith("refused")
    assert np.array_equal(_arm(world), q0) and world.sim_time == t0 and not calls


def test_unreachable_grasp_is_refused() -> None:
    wc = Workcell.default()
    far = Workcell(Bin("red_bin", (1.25, 0.0), 0.30, 0.40, 0.10, 0.01, 0.01, (170, 30, 30)),
                   wc.blue_bin, wc.table_centre, wc.table_size, wc.table_thickness)
    with SimWorld(Scene(0, (), {}, workcell=far)) as w:
        q0 = _arm(w)
        out = w.pick_and_place(top_grasp(1.25, 0.0, 0.05))
        assert out.refused and out.failure == "P" and "unreachable" in out.reason
        assert np.array_equal(_arm(w), q0)


def test_stop_set_before_the_call_moves_nothing(world: SimWorld) -> None:
    stop = threading.Event()
    stop.set()
    q0 = _arm(world)
    out = world.pick_and_place(_grasp(world, CUBE).T_world_tcp, stop=stop)
    assert out.stopped and np.array_equal(_arm(world), q0)


def test_observe_sees_the_current_objects_and_never_the_arm(fresh: SimWorld) -> None:
    w = fresh
    assert np.allclose(_arm(w), PARK_Q, atol=1e-3)
    for cam in (w.camera, default_camera(intrinsics=Intrinsics.preset("d415"))):
        assert not w.arm_in_view(cam, pad_px=10)
    obs = w.observe()
    assert obs.truth is not None
    assert sorted(obs.truth.object_ids.tolist()) == list(w.object_ids())
    assert obs.rgb.shape[:2] == obs.depth.shape
    # the check is sensitive: with the arm over the bin it would be in view
    w.executor.teleport(np.array([0.0, -1.2, 1.2, -1.57, -1.57, 0.0]))
    assert w.arm_in_view()
    w.executor.teleport(PARK_Q)
    # current poses: a removed object is gone, a moved one is rendered where it is now
    w.remove_object(MARKER)
    p, q = w.sim.object_pose(CUBE)
    w.sim.set_object_pose(CUBE, p + np.array([-0.05, -0.15, 0.0]), q)
    obs2 = w.observe()
    assert obs2.truth is not None and sorted(obs2.truth.object_ids.tolist()) == [CAN, CUBE]
    assert obs2.truth.scene.poses[CUBE].position[1] == pytest.approx(p[1] - 0.15, abs=1e-6)
    w.reset()
    assert w.object_ids() == (CAN, CUBE, MARKER)


def test_load_from_a_scene_folder(tmp_path, world: SimWorld) -> None:
    world.reset()
    folder = write_scene_folder(tmp_path, 7, world.current_scene(), [])
    with SimWorld.from_folder(folder, settle=0.0) as w:
        assert w.object_ids() == world.object_ids()
        for i in w.object_ids():
            assert np.allclose(w.object_pose(i), world.object_pose(i), atol=1e-5)


def test_load_a_generated_scene() -> None:
    with SimWorld.generated(5, n_objects=4) as w:
        ids = w.object_ids()
        assert len(ids) >= 4 and all(w.in_red_bin(i) for i in ids)
        obs = w.observe()
        assert obs.truth is not None and set(obs.truth.object_ids.tolist()) <= set(ids)


def test_a_pick_is_dropped_beside_what_already_stands_in_the_blue_bin(fresh: SimWorld) -> None:
    """A 125 mm soda can stands at the blue bin's centre, where picks are dropped: the
    cube is carried to a free quarter of the bin instead (dropped onto the can, it came
    to rest on top of it, 16 cm up, outside the bin) and placed; the can stays in."""
    w = fresh
    b = w.workcell.blue_bin
    can = w.body(CAN)
    pos, orn = w.client.getBasePositionAndOrientation(can)
    lo = w.client.getAABB(can, -1)[0]
    w.client.resetBasePositionAndOrientation(
        can, (b.centre[0], b.centre[1], pos[2] + b.floor_z + 0.001 - lo[2]), orn)
    assert w.in_blue_bin(CAN)
    g = _grasp(w, CUBE)
    pv = w.plan_pick(g.T_world_tcp, g.width, CUBE)
    assert pv.ok, pv.reason
    drop = w.kin.fk(pv.plan.q_place)[:3, 3]
    can_xy = w.object_pose(CAN)[:2, 3]
    can_radius = 0.5 * float(np.ptp(w.model(CAN).mesh.vertices[:, 0]))
    assert b.contains_xy(drop) and np.linalg.norm(drop[:2] - can_xy) > can_radius + 0.03
    out = w.pick_and_place(g.T_world_tcp, g.width, expected=CUBE, plan=pv)
    assert out.success and out.placed, out.reason
    assert w.in_blue_bin(CAN) and w.object_pose(CUBE)[2, 3] < b.floor_z + 0.05


def test_a_wide_object_is_squeezed_firmly_and_a_narrow_one_gently() -> None:
    """The grip torque follows the grasp's width (``PickConfig.firm_grip_width``)."""
    cfg = PickConfig()
    assert cfg.grip_torque(cfg.firm_grip_width - 0.001) is None  # the gripper's own
    assert cfg.grip_torque(cfg.firm_grip_width) == cfg.firm_grip_torque
    with pytest.raises(ValueError, match="firm_grip_torque"):
        PickConfig(firm_grip_torque=0.0)


def test_a_lying_can_pinched_above_its_axis_stays_in_the_firm_grip() -> None:
    """A soda can lying on its side, pinched across its axis with the fingertips 20 mm above
    it, where its surface slopes 36 degrees: the pads' lower edges press on that slope and
    squeeze the can downwards. Under the gripper's own 0.6 N m it was lost in the lift
    (moved 220 mm); the firm grip of a 66 mm wide object holds it and it is placed."""
    wc = Workcell.default()
    can = ObjectSpec(1, "soda can", get_class("soda can").colours[0].name, 0.125)
    R = rot_x(math.pi / 2)[:3, :3]  # its axis along world y
    low = float((can.model().mesh.vertices @ R.T)[:, 2].min())
    pose = Pose((0.5, 0.0, wc.red_bin.floor_z - low + 0.001),
                tuple(float(v) for v in matrix_to_quat_wxyz(R)))
    with SimWorld(Scene(0, (can,), {1: pose}, workcell=wc)) as w:
        T = w.object_pose(1)
        pts = w.model(1).mesh.vertices @ T[:3, :3].T + T[:3, 3]
        radius = 0.5 * float(np.ptp(pts[:, 2]))
        axis_z = float(pts[:, 2].min()) + radius
        width = min(float(np.ptp(pts[:, 0])) + 0.01, w.gripper.max_width - 0.001)
        assert w.config.grip_torque(width) == w.config.firm_grip_torque
        tips = axis_z + 0.020
        assert math.degrees(math.asin(0.020 / radius)) > 30  # the slope the pads close on
        out = w.pick_and_place(top_grasp(T[0, 3], T[1, 3], tips + pad_reach(width)), width,
                               expected=1)
        assert out.success and out.placed, out.reason
