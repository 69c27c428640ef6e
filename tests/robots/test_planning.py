"""Collision checks, OMPL joint-space planning around an obstacle, Cartesian lines."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet
import pytest
from pybullet_utils.bullet_client import BulletClient

from robots.assets import ARM_JOINT_NAMES, combined_urdf_path
from robots.collision import CollisionChecker
from robots.kinematics import HOME_Q, ArmKinematics
from robots.planning import PlanningError, cartesian_path, plan_joint_path
from robots.trajectory import retime_dense
from scenes.transforms import rot_x, translation


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics()


@pytest.fixture
def world(kin: ArmKinematics) -> Iterator[tuple[BulletClient, int, int, CollisionChecker]]:
    """Robot at the origin and a 12 cm box where the tcp is at HOME_Q."""
    c = BulletClient(connection_mode=pybullet.DIRECT)
    robot = c.loadURDF(str(combined_urdf_path()), useFixedBase=True)
    centre = kin.fk(HOME_Q)[:3, 3]
    shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[0.06, 0.06, 0.06])
    box = c.createMultiBody(0, shape, basePosition=centre.tolist())
    chk = CollisionChecker(c, robot, {box: "obstacle box"})
    try:
        yield c, robot, box, chk
    finally:
        c.disconnect()


def _arm_q(c: BulletClient, robot: int) -> np.ndarray:
    idx = {c.getJointInfo(robot, j)[1].decode(): j for j in range(c.getNumJoints(robot))}
    return np.array([c.getJointState(robot, idx[n])[0] for n in ARM_JOINT_NAMES])


def test_checker_names_link_and_body_and_restores_the_state(world, kin) -> None:
    c, robot, _, chk = world
    before = _arm_q(c, robot)
    with chk.probing():
        hit = chk.check(HOME_Q)
        free = chk.check(HOME_Q + np.array([1.2, 0, 0, 0, 0, 0]))
    assert hit is not None and free is None
    assert hit.a.startswith("robot link ") and hit.b == "obstacle box" and hit.distance <= 0
    assert "hits obstacle box" in str(hit)
    assert np.array_equal(_arm_q(c, robot), before)  # probing put the arm back


def test_planner_goes_around_the_box(world, kin) -> None:
    chk = world[3]
    qa = HOME_Q + np.array([-0.8, 0, 0, 0, 0, 0])
    qb = HOME_Q + np.array([0.8, 0, 0, 0, 0, 0])
    with chk.probing():
        assert chk.check_segment(qa, qb) is not None  # the straight move hits the box
    path = plan_joint_path(chk, kin, qa, qb, time_limit=2.0)
    assert len(path) >= 3
    assert np.array_equal(path[0], qa) and np.array_equal(path[-1], qb)
    with chk.probing():
        assert chk.check_path(path, step=0.005) is None  # free at a finer step than planned


def test_planner_refuses_a_colliding_goal_naming_the_pair(world, kin) -> None:
    _, _, _, chk = world
    qa = HOME_Q + np.array([-0.8, 0, 0, 0, 0, 0])
    with pytest.raises(PlanningError) as err:
        plan_joint_path(chk, kin, qa, HOME_Q)
    msg = str(err.value)
    assert "goal configuration collides" in msg and "obstacle box" in msg and "robot link" in msg
    assert err.value.collision is not None and err.value.collision.b == "obstacle box"


def test_cartesian_descent_stays_on_the_line(kin) -> None:
    T_top = translation(0.5, 0.05, 0.30) @ rot_x(np.pi)
    T_low = translation(0.5, 0.05, 0.12) @ rot_x(np.pi)
    q0 = kin.ik(T_top, HOME_Q).unwrap()
    path = cartesian_path(None, kin, q0, T_low, step=0.005)
    traj = retime_dense(path, dt=1 / 240)
    a, b = T_top[:3, 3], T_low[:3, 3]
    u = (b - a) / np.linalg.norm(b - a)
    for q in traj.q:  # the executed samples, not only the IK knots
        T = kin.fk(q)
        p = T[:3, 3] - a
        off_line = np.linalg.norm(p - (p @ u) * u)
        assert off_line < 1e-3
        assert -1e-3 <= p @ u <= np.linalg.norm(b - a) + 1e-3
        assert np.degrees(np.arccos(np.clip(-T[2, 2], -1, 1))) < 0.5  # still pointing down
    assert np.linalg.norm(kin.fk(traj.q[-1])[:3, 3] - b) < 1e-4


def test_cartesian_line_out_of_reach_is_refused(kin) -> None:
    q0 = kin.ik(translation(0.5, 0.0, 0.3) @ rot_x(np.pi), HOME_Q).unwrap()
    with pytest.raises(PlanningError, match="unreachable"):
        cartesian_path(None, kin, q0, translation(1.4, 0.0, 0.3) @ rot_x(np.pi))


def test_cartesian_line_into_the_box_names_the_collision(world, kin) -> None:
    _, _, _, chk = world
    centre = kin.fk(HOME_Q)[:3, 3]
    T_top = translation(centre[0], centre[1], centre[2] + 0.2) @ rot_x(np.pi)
    q0 = kin.ik(T_top, HOME_Q).unwrap()
    with pytest.raises(PlanningError, match="obstacle box"):
        cartesian_path(chk, kin, q0, translation(*centre) @ rot_x(np.pi))


_PLAN_AROUND_THE_BOX = """
import numpy as np, pybullet
from pybullet_utils.bullet_client import BulletClient
from robots.assets import combined_urdf_path
from robots.collision import CollisionChecker
from robots.kinematics import HOME_Q, ArmKinematics
from robots.planning import plan_joint_path
kin = ArmKinematics()
c = BulletClient(connection_mode=pybullet.DIRECT)
robot = c.loadURDF(str(combined_urdf_path()), useFixedBase=True)
shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[0.06, 0.06, 0.06])
box = c.createMultiBody(0, shape, basePosition=kin.fk(HOME_Q)[:3, 3].tolist())
chk = CollisionChecker(c, robot, {box: "obstacle box"})
step = np.array([0.8, 0, 0, 0, 0, 0])
print(plan_joint_path(chk, kin, HOME_Q - step, HOME_Q + step, time_limit=5.0).round(9).tolist())
"""


@pytest.mark.slow
def test_the_planner_plans_the_same_path_in_every_process() -> None:
    """OMPL is seeded on import (``PLANNER_SEED``): two fresh processes planning around the
    box return the same path (unseeded, OMPL seeds from the clock)."""
    import json
    import subprocess
    import sys

    paths = [subprocess.run([sys.executable, "-c", _PLAN_AROUND_THE_BOX], check=True,
                            capture_output=True, text=True).stdout.strip().splitlines()[-1]
             for _ in range(2)]
    assert len(json.loads(paths[0])) >= 3  # went around the box, not straight
    assert paths[0] == paths[1]
