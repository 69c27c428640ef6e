"""Plan, then execute: a preview moves nothing, and the executed motion is the previewed one."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
from robot_scenes import placed_scene, top_grasp

from robots.executor import JointState
from robots.grasp_oracle import top_down_grasps
from robots.pick import PARK_Q
from robots.pick_preview import PickPreview, PreviewSamples
from robots.world import SimWorld

pytestmark = pytest.mark.slow  # long physics or a dataset build (make test-fast skips it)

CAN, CUBE = 1, 2
WALL_GRASP = top_grasp(0.50, 0.195, 0.04, math.pi / 2)
"""A finger on the red bin's +y wall (y = 0.20 m inside)."""


@pytest.fixture(scope="module")
def world() -> Iterator[SimWorld]:
    scene = placed_scene([("soda can", 0.125, (0.43, -0.10), 0.0),
                          ("rubik's cube", 0.055, (0.57, 0.10), 0.3)])
    with SimWorld(scene) as w:
        yield w


@pytest.fixture
def fresh(world: SimWorld) -> SimWorld:
    world.reset()
    return world


def _grasp(w: SimWorld, i: int):
    return top_down_grasps(w.model(i), w.object_pose(i), w.workcell.red_bin.floor_z)[0]


def _poses(w: SimWorld) -> dict[int, np.ndarray]:
    return {i: w.object_pose(i) for i in w.object_ids()}


def test_a_preview_moves_nothing_and_runs_park_to_the_blue_bin(fresh: SimWorld) -> None:
    w = fresh
    q0, t0, poses = w.joint_state().q.copy(), w.sim_time, _poses(w)
    g = _grasp(w, CUBE)
    pv = w.plan_pick(g.T_world_tcp, g.width, CUBE)
    assert pv.ok, pv.reason
    assert np.array_equal(w.joint_state().q, q0) and w.sim_time == t0
    assert all(np.array_equal(T, poses[i]) for i, T in _poses(w).items())
    assert pv.revision == w.revision
    assert [name for name, _ in pv.segments] == ["approach", "descend", "lift", "transfer"]

    s = pv.samples(w.kin, w.config)
    assert np.all(np.diff(s.t) > 0) and s.duration > 3.0
    assert np.allclose(s.q[0], PARK_Q)
    # the descent ends at the grasp (forward kinematics, not the stored pose)
    end_descend = np.nonzero(s.phase == s.names.index("descend"))[0][-1]
    assert np.linalg.norm(s.tcp[end_descend] - pv.plan.T_grasp[:3, 3]) < 2e-3
    # the transfer ends over the blue bin
    assert w.workcell.blue_bin.contains_xy(s.tcp[-1])
    assert np.allclose(s.q[-1], pv.plan.q_place)
    spans = s.phase_spans()
    assert [n for n, _, _ in spans] == list(s.names)
    assert all(a <= b for _, a, b in spans)
    assert "approach" in pv.summary(s) and "total" in pv.summary(s)


def test_execute_runs_the_previewed_motion(fresh: SimWorld) -> None:
    w = fresh
    g = _grasp(w, CUBE)
    pv = w.plan_pick(g.T_world_tcp, g.width, CUBE)
    s = pv.samples(w.kin, w.config)
    states: list[JointState] = []
    out = w.pick_and_place(g.T_world_tcp, g.width, CUBE, on_joint_state=states.append, plan=pv)
    assert out.success, out.reason
    assert out.plan_note == "as previewed"
    # every streamed configuration of the approach and descent lies on the previewed path
    for phase in ("approach", "descend"):
        qs = np.array([js.q for js in states if js.phase == phase])
        assert len(qs) > 10
        gap = max(float(np.abs(s.q - q).max(1).min()) for q in qs)
        assert gap < 0.03, (phase, gap)
    # and takes the previewed time (the preview samples at 30 Hz, the executor at 240 Hz)
    ran = dict(out.phases)
    for name, a, b in s.phase_spans():
        assert abs(ran[name] - (b - a)) < 0.1 + 0.03 * (b - a), (name, ran[name], b - a)


def test_a_refused_preview_says_where_and_execute_refuses_it_unmoved(fresh: SimWorld) -> None:
    w = fresh
    pv = w.plan_pick(WALL_GRASP, None, None)
    assert not pv.ok and pv.plan is None
    assert "red_bin wall" in pv.reason and pv.phase == "descend"
    assert pv.where is not None and abs(pv.where[1] - 0.195) < 0.01  # at the wall, not at park
    assert "refused in the descend" in pv.summary()
    q0, t0 = w.joint_state().q.copy(), w.sim_time
    out = w.pick_and_place(WALL_GRASP, None, None, plan=pv)
    assert out.refused and out.failure == "P" and pv.reason in out.reason
    assert out.plan_note == "as previewed"
    assert np.array_equal(w.joint_state().q, q0) and w.sim_time == t0


def test_a_malformed_request_is_a_refused_preview_not_an_exception(world: SimWorld) -> None:
    T = top_grasp(0.5, 0.0, 0.05)
    T[0, 3] = math.nan
    pv = world.plan_pick(T, None, None)
    assert not pv.ok and pv.phase == "request" and pv.where is None and "NaN" in pv.reason
    outside = world.plan_pick(top_grasp(0.15, -0.45, 0.05), None, None)
    assert outside.phase == "grasp" and np.allclose(outside.where, [0.15, -0.45, 0.05])
    assert not world.plan_pick(np.eye(3), None, None).matches(np.eye(3), None, None)


def test_a_stale_or_other_preview_is_replanned_and_says_so(fresh: SimWorld) -> None:
    w = fresh
    g_cube, g_can = _grasp(w, CUBE), _grasp(w, CAN)
    pv = w.plan_pick(g_cube.T_world_tcp, g_cube.width, CUBE)
    out = w.pick_and_place(g_can.T_world_tcp, g_can.width, CAN, plan=pv)
    assert out.plan_note == "replanned: the preview was of another grasp"
    assert pv.revision != w.revision  # the can's pick moved the world on
    out = w.pick_and_place(g_cube.T_world_tcp, g_cube.width, CUBE, plan=pv)
    assert out.plan_note == "replanned: the scene changed since the preview"
    # what the new plan found is what a fresh preview finds (the can now stands in the
    # blue bin, where the stale plan would have put the cube)
    assert out.refused == (not w.plan_pick(g_cube.T_world_tcp, g_cube.width, CUBE).ok)


def test_samples_index_by_fraction() -> None:
    t = np.array([0.0, 0.5, 1.0, 2.0])
    s = PreviewSamples(t, np.zeros((4, 6)), np.zeros((4, 3)), np.array([0, 0, 1, 1]),
                       ("approach", "lift"))
    assert [s.index_at(f) for f in (-1.0, 0.0, 0.25, 0.5, 0.51, 1.0, 9.0)] == [0, 0, 1, 2, 3, 3, 3]
    assert s.phase_spans() == [("approach", 0.0, 0.5), ("lift", 1.0, 2.0)]
    empty = PickPreview(None, None, None, None).samples(None, None)  # type: ignore[arg-type]
    assert empty.duration == 0.0
    with pytest.raises(IndexError):
        empty.index_at(0.5)
