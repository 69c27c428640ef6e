"""The 2F-85 in PyBullet: gear constraints keep the linkage consistent and the pads parallel;
closing is force-limited; the width table and the pad contacts are right."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet
import pytest
from pybullet_utils.bullet_client import BulletClient

from robots.assets import ARM_JOINT_NAMES, GRIPPER_CLOSED, combined_urdf_path
from robots.gripper import Gripper2F85
from robots.kinematics import HOME_Q, ArmKinematics
from scenes.transforms import matrix_to_pybullet_pose


@pytest.fixture
def rig() -> Iterator[tuple[BulletClient, int, Gripper2F85]]:
    """The robot, arm held at HOME_Q (tcp pointing down), gravity on, 1/240 s x 4 substeps."""
    c = BulletClient(connection_mode=pybullet.DIRECT)
    c.setGravity(0, 0, -9.81)
    c.setPhysicsEngineParameter(fixedTimeStep=1 / 240, numSubSteps=4)
    robot = c.loadURDF(str(combined_urdf_path()), useFixedBase=True,
                       flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
    idx = {c.getJointInfo(robot, j)[1].decode(): j for j in range(c.getNumJoints(robot))}
    arm = [idx[n] for n in ARM_JOINT_NAMES]
    for j, q in zip(arm, HOME_Q):
        c.resetJointState(robot, j, q)
    c.setJointMotorControlArray(robot, arm, pybullet.POSITION_CONTROL,
                                targetPositions=HOME_Q.tolist(), forces=[150] * 3 + [28] * 3)
    try:
        yield c, robot, Gripper2F85(c, robot)
    finally:
        c.disconnect()


def _parallel_error_deg(g: Gripper2F85) -> float:
    nl, nr = g.pad_normals()
    return float(np.degrees(np.arccos(np.clip(-nl @ nr, -1.0, 1.0))))


def test_width_table_spans_the_2f85_stroke(rig) -> None:
    _, _, g = rig
    assert 0.084 < g.max_width < 0.088  # 85 mm gripper
    assert g.width_for_angle(GRIPPER_CLOSED) < 0.003
    assert abs(g.width_for_angle(g.angle_for_width(0.040)) - 0.040) < 1e-4


def test_linkage_follows_the_driver_and_pads_stay_parallel(rig) -> None:
    c, _, g = rig
    g.close()
    worst_mimic, worst_parallel = 0.0, 0.0
    for _ in range(240):
        c.stepSimulation()
        worst_mimic = max(worst_mimic, max(abs(v) for v in g.mimic_errors().values()))
        worst_parallel = max(worst_parallel, _parallel_error_deg(g))
    assert g.angle() > 0.75  # closed on nothing
    assert worst_mimic < 0.02  # rad
    assert worst_parallel < 1.0  # deg
    g.open()
    for _ in range(240):
        c.stepSimulation()
    assert g.opening() > 0.08


def test_without_gear_constraints_the_linkage_falls_apart(rig) -> None:
    """Negative control: the check above is sensitive to what the constraints do."""
    c, _, g = rig
    for cid in g.constraints:
        c.removeConstraint(cid)
    g.close()
    for _ in range(240):
        c.stepSimulation()
    assert max(abs(v) for v in g.mimic_errors().values()) > 0.1


def test_force_limited_close_on_a_box_pinches_it(rig) -> None:
    c, _, g = rig
    kin = ArmKinematics()
    T = kin.fk(HOME_Q)  # tcp pose; put a fixed 40 mm box between the pads
    shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[0.020, 0.015, 0.015])
    pos, orn = matrix_to_pybullet_pose(T)
    box = c.createMultiBody(0, shape, basePosition=pos, baseOrientation=orn)
    g.close()
    for _ in range(240):
        c.stepSimulation()
    assert abs(g.opening() - 0.040) < 0.003  # stopped on the box, not closed
    contact = g.contacts()
    assert contact.pinched() == [box]
    for side in (contact.left, contact.right):
        assert 5.0 < side[box] < 80.0  # [N]: about 2 N m on the driver, not the gear's 100
    assert _parallel_error_deg(g) < 1.0
    assert max(abs(v) for v in g.mimic_errors().values()) < 0.02


def test_a_firm_close_squeezes_harder_and_opening_returns_to_the_gripper_force(rig) -> None:
    """``close(force)`` sets the driver's torque limit for that grasp: on the same fixed box,
    twice the torque presses each pad about twice as hard; ``open`` goes back to the
    gripper's own ``force``."""
    c, _, g = rig
    T = ArmKinematics().fk(HOME_Q)
    shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[0.020, 0.015, 0.015])
    pos, orn = matrix_to_pybullet_pose(T)
    box = c.createMultiBody(0, shape, basePosition=pos, baseOrientation=orn)

    def squeeze(force: float | None) -> float:
        g.close(force)
        for _ in range(240):
            c.stepSimulation()
        contact = g.contacts()
        assert contact.pinched() == [box]
        return min(contact.left[box], contact.right[box])

    soft = squeeze(None)
    assert g.squeeze == g.force
    firm = squeeze(2 * g.force)
    assert g.squeeze == 2 * g.force
    assert 1.5 * soft < firm < 2.5 * soft, (soft, firm)
    g.open()
    assert g.squeeze == g.force
