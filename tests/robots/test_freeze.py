"""Objects at rest made static, woken when something comes near or moves under them, frozen
again once at rest, restored after."""

from __future__ import annotations

import numpy as np
import pytest
from scene_builders import box_scene

from robots.freeze import Freezer, freezer
from robots.pick_config import FREEZE_MODES
from robots.world import SimWorld

pytestmark = pytest.mark.slow  # long physics or a dataset build (make test-fast skips it)


@pytest.fixture
def world():
    scene = box_scene([("rubik's cube", 0.055, (0.45, 0.05, 0.04)),
                       ("rubik's cube", 0.055, (0.55, -0.05, 0.04)),
                       ("tennis ball", 0.065, (0.5, 0.1, 0.05))])
    w = SimWorld(scene, settle=1.0)
    yield w
    w.close()


def _masses(w: SimWorld) -> dict[int, float]:
    return {i: w.client.getDynamicsInfo(b, -1)[0] for i, b in w.sim.bodies.items()}


def test_freeze_and_thaw_keep_poses_and_restore_masses(world: SimWorld) -> None:
    before = _masses(world)
    poses = {i: world.object_pose(i) for i in world.object_ids()}
    with freezer(world.client, world.robot, world.sim.bodies) as fz:
        fz.freeze(keep={3})
        assert fz.frozen == {1, 2}
        m = _masses(world)
        assert m[1] == m[2] == 0.0 and m[3] == before[3]
        world.executor.wait(0.5, "test")
        assert all(np.allclose(world.object_pose(i), poses[i], atol=1e-6) for i in (1, 2))
        fz.thaw()
        assert _masses(world) == before and not fz.frozen
        fz.freeze()
    assert _masses(world) == before  # the context thaws whatever happened


def test_a_moving_object_is_not_frozen(world: SimWorld) -> None:
    world.client.resetBaseVelocity(world.body(3), [0.2, 0.0, 0.0], [0.0, 0.0, 0.0])
    fz = Freezer(world.client, world.robot, world.sim.bodies)
    fz.freeze()
    assert fz.frozen == {1, 2}
    fz.thaw()


def test_a_frozen_object_that_is_hit_wakes_and_moves(world: SimWorld) -> None:
    c = world.client
    p0 = world.object_pose(1)[:3, 3]
    ball = world.body(3)
    c.resetBasePositionAndOrientation(ball, [p0[0], p0[1] + 0.12, p0[2]], [0, 0, 0, 1])
    fz = Freezer(c, world.robot, world.sim.bodies)
    fz.freeze(keep={3})  # the ball is thrown: it may push what it hits
    c.resetBaseVelocity(ball, [0.0, -1.5, 0.0], [0.0, 0.0, 0.0])
    world.executor.after_tick = fz.wake_touched
    try:
        world.executor.wait(0.6, "test")
    finally:
        world.executor.after_tick = None
    assert 1 in fz.woken and 1 not in fz.frozen
    assert np.linalg.norm(world.object_pose(1)[:3, 3] - p0) > 0.005  # pushed
    assert 2 in fz.frozen and np.allclose(world.object_pose(2)[:3, 3],
                                          world.scene.poses[2].position, atol=0.01)
    fz.thaw()


@pytest.fixture
def stack():
    """A cube on a cube, and a ball apart."""
    scene = box_scene([("rubik's cube", 0.055, (0.50, 0.0, 0.03)),
                       ("rubik's cube", 0.055, (0.50, 0.0, 0.09)),
                       ("tennis ball", 0.065, (0.40, 0.12, 0.05))])
    w = SimWorld(scene, settle=1.5)
    yield w
    w.close()


def test_what_rests_on_a_moved_body_wakes_and_falls(stack: SimWorld) -> None:
    c = stack.client
    top0 = stack.object_pose(2)[:3, 3]
    fz = Freezer(c, stack.robot, stack.sim.bodies)
    fz.freeze(keep={1})  # the bottom cube may move; the top cube rests on it
    assert fz.frozen == {2, 3}
    stack.executor.after_tick = fz.wake_touched
    try:
        stack.executor.wait(0.3, "test")  # the bottom cube at rest: the top stays frozen
        assert fz.frozen == {2, 3} and not fz.woken
        bottom = stack.body(1)
        p, q = c.getBasePositionAndOrientation(bottom)
        c.resetBasePositionAndOrientation(bottom, [p[0], p[1] + 0.06, p[2]], q)  # pulled away
        stack.executor.wait(0.6, "test")
    finally:
        stack.executor.after_tick = None
    assert fz.woken == [2]
    assert stack.object_pose(2)[2, 3] < top0[2] - 0.03  # it fell to the floor
    assert 3 in fz.frozen
    fz.thaw()


def test_a_woken_object_at_rest_away_from_movers_is_frozen_again(world: SimWorld) -> None:
    c = world.client
    p0 = world.object_pose(1)[:3, 3]
    ball = world.body(3)
    c.resetBasePositionAndOrientation(ball, [p0[0], p0[1] + 0.12, p0[2]], [0, 0, 0, 1])
    fz = Freezer(c, world.robot, world.sim.bodies)
    fz.freeze(keep={3})
    c.resetBaseVelocity(ball, [0.0, -0.6, 0.0], [0.0, 0.0, 0.0])  # a gentle push
    world.executor.after_tick = fz.wake_touched
    try:
        world.executor.wait(2.5, "test")
    finally:
        world.executor.after_tick = None
    assert fz.woken[0] == 1 and 1 in fz.refrozen and 1 in fz.frozen
    assert 3 not in fz.frozen  # kept: never frozen again
    assert world.client.getDynamicsInfo(world.body(1), -1)[0] == 0.0
    fz.thaw()
    assert _masses(world)[1] > 0


@pytest.mark.parametrize("mode", FREEZE_MODES)
def test_a_pick_ends_the_same_in_every_freeze_mode(world: SimWorld, mode: str) -> None:
    from dataclasses import replace

    from robots.grasp_oracle import top_down_grasps

    grasps = top_down_grasps(world.model(1), world.object_pose(1), world.workcell.red_bin.floor_z)
    assert grasps
    g = grasps[0]
    world.config = replace(world.config, freeze=mode)
    before = _masses(world)
    r = world.pick_and_place(g.T_world_tcp, g.width, 1)
    assert (r.held, r.placed, r.failure) == (1, True, None)
    assert _masses(world) == before  # nothing left static after the pick
    assert np.allclose(world.object_pose(2)[:3, 3], world.scene.poses[2].position, atol=0.01)


def test_an_unknown_freeze_mode_is_refused() -> None:
    from robots.pick_config import PickConfig

    with pytest.raises(ValueError, match="freeze must be one of"):
        PickConfig(freeze="sometimes")


def test_the_cli_offers_the_same_freeze_modes() -> None:
    from console.cli_bench import FREEZE_MODES as CLI_MODES

    assert CLI_MODES == FREEZE_MODES
