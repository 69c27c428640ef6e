"""The Robotiq 2F-85 in PyBullet: linkage by gear constraints, force-limited driver, pad contacts.

PyBullet ignores URDF ``<mimic>``. The inner knuckle and inner finger of each side are tied
to that side's outer knuckle by ``JOINT_GEAR`` constraints (gear ratio = minus the mimic
multiplier, ``erp = 1``, ``maxForce = 100``), their own motors switched off, so the pads stay
parallel. The two outer knuckles (``finger_joint``, the driver, and
``right_outer_knuckle_joint``, mimic x1) are both position-controlled to the same target
under the same torque limit, so closing is force-limited and both pads press equally.
Measured on a fixed 40 mm box: with the right knuckle geared to the driver (one motor,
2 N m) the pads pressed 23 N and 12 N; with the two motors 34 N and 35 N. Position-
controlling every finger joint instead twists the pads out of parallel and loses force
control.

Angles: ``finger_joint`` [rad], 0 = open (86 mm between the pad faces), 0.8 = closed.
Opening: distance [m] between the inner faces of the two pads, from the driver angle through
the table of :mod:`robots.gripper_geometry` (URDF kinematics). Contacts: bodies touching the left and the right
finger (pad or inner finger link).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from robots.assets import (
    FINGER_PAD_LINKS,
    GRIPPER_CLOSED,
    GRIPPER_DRIVER_JOINT,
    GRIPPER_MIMIC,
    GRIPPER_OPEN,
    gripper_joint_positions,
)
from robots.errors import RobotError
from robots.gripper_geometry import angle_for_width, width_for_angle
from scenes.bullet import BulletClient, pybullet

DRIVER_FORCE = 0.6
"""Torque limit [N m] of each knuckle's position motor: 10-12 N per pad on a fixed box 20 to
70 mm wide (1.2 N m: 20-22 N). The real 2F-85 grips with 20-235 N; in PyBullet a squeeze of
20 N spits out gram-weight objects (a 5 g brick on its side: 3 of 8 lost at 1.2 N m with the
pad friction below, none at 0.6 N m, ``freegrasp bench pick``), while 10 N per pad with the
friction below can hold 16-24 N, about 2 kg (the heaviest catalog object is 0.6 kg). The
default of every command; the executor closes harder on wide objects
(``PickConfig.firm_grip_torque``)."""
DRIVER_MAX_VELOCITY = 2.0
"""Speed limit [rad/s] of the driver (0.8 rad in 0.4 s, the 2F-85's ~150 mm/s)."""
RIGHT_DRIVER_JOINT = "right_outer_knuckle_joint"
"""The right finger's knuckle, motorised like ``finger_joint`` (see the module docstring)."""
GEAR_MAX_FORCE = 100.0
"""Force limit of each gear constraint (measured: enough, and stable with erp = 1)."""
PAD_FRICTION = 2.0
"""Lateral friction of the pads and fingers; PyBullet multiplies it with the object's (0.4 to
0.6 in the catalog), giving 0.8-1.2, as for rubber on plastic or steel. With 1.0 (0.4-0.6)
rounded objects pinched a little off their widest section slid out while lifting (spoons
3 of 6)."""
PAD_SPINNING_FRICTION = 0.02
"""Torsional friction of the pads [m]: PyBullet combines it as ``0.02 * mu_object`` (plus the
object's own, tiny, spinning friction times the pad's). A pad contact is a 22 x 37 mm rubber
patch, not a point: without this, an object pinched on a thin band (one contact point per
pad) pivots freely about the closing axis and swings out during the transfer."""

LEFT_FINGER_LINKS = ("left_inner_finger", "left_inner_finger_pad")
RIGHT_FINGER_LINKS = ("right_inner_finger", "right_inner_finger_pad")
FINGER_LINKS = (*LEFT_FINGER_LINKS, *RIGHT_FINGER_LINKS, "left_inner_knuckle",
                "right_inner_knuckle", "left_outer_finger", "right_outer_finger",
                "left_outer_knuckle", "right_outer_knuckle")
"""Every moving gripper link (for contact and collision filtering)."""


@dataclass(frozen=True)
class GraspContact:
    """Bodies touching the fingers: ``left`` and ``right`` map body id -> total normal force [N]."""

    left: dict[int, float]
    right: dict[int, float]

    def pinched(self) -> list[int]:
        """Bodies touching both fingers, strongest total force first."""
        both = set(self.left) & set(self.right)
        return sorted(both, key=lambda b: -(self.left[b] + self.right[b]))


class Gripper2F85:
    """The 2F-85 of robot ``body`` in ``client``: sets up the linkage and drives it.

    Args:
        client: the PyBullet client holding the robot.
        body: robot body id (the combined UR5e + 2F-85 URDF).
        force: driver torque limit [N m].
        max_velocity: driver speed limit [rad/s].
    """

    def __init__(self, client: BulletClient, body: int, force: float = DRIVER_FORCE,
                 max_velocity: float = DRIVER_MAX_VELOCITY) -> None:
        self.client = client
        self.body = body
        self.force = float(force)
        self._squeeze = self.force  # the torque limit of the latest command [N m]
        self.max_velocity = float(max_velocity)
        joints: dict[str, int] = {}
        links: dict[str, int] = {}
        for j in range(client.getNumJoints(body)):
            info = client.getJointInfo(body, j)
            joints[info[1].decode()] = j
            links[info[12].decode()] = j
        missing = [n for n in (GRIPPER_DRIVER_JOINT, *GRIPPER_MIMIC) if n not in joints]
        assert RIGHT_DRIVER_JOINT in GRIPPER_MIMIC
        if missing:
            raise RobotError(f"robot body {body} lacks the 2F-85 joints {missing}")
        self.joint_index = {n: joints[n] for n in (GRIPPER_DRIVER_JOINT, *GRIPPER_MIMIC)}
        self.driver = joints[GRIPPER_DRIVER_JOINT]
        self.right_driver = joints[RIGHT_DRIVER_JOINT]
        self.motors = (self.driver, self.right_driver)
        self.left_links = tuple(links[n] for n in LEFT_FINGER_LINKS)
        self.right_links = tuple(links[n] for n in RIGHT_FINGER_LINKS)
        self.pad_links = tuple(links[n] for n in FINGER_PAD_LINKS)
        self.finger_links = tuple(links[n] for n in FINGER_LINKS)
        self.constraints: list[int] = []
        for name, mult in GRIPPER_MIMIC.items():
            if name == RIGHT_DRIVER_JOINT:
                continue
            j = joints[name]
            right = name.startswith("right_")
            parent = self.right_driver if right else self.driver
            ratio = mult / GRIPPER_MIMIC[RIGHT_DRIVER_JOINT] if right else mult
            client.setJointMotorControl2(body, j, pybullet.VELOCITY_CONTROL, targetVelocity=0,
                                         force=0)
            c = client.createConstraint(body, parent, body, j, pybullet.JOINT_GEAR,
                                        [0, 1, 0], [0, 0, 0], [0, 0, 0])
            client.changeConstraint(c, gearRatio=-ratio, maxForce=GEAR_MAX_FORCE, erp=1.0)
            self.constraints.append(c)
        for link in self.finger_links:
            client.changeDynamics(body, link, lateralFriction=PAD_FRICTION)
        for link in self.pad_links:
            client.changeDynamics(body, link, spinningFriction=PAD_SPINNING_FRICTION)
        self._target = GRIPPER_OPEN
        self.reset(GRIPPER_OPEN)

    # ------------------------------------------------------------------ geometry

    def angle_for_width(self, width: float) -> float:
        """Driver angle [rad] at which the pad faces are ``width`` [m] apart (clipped)."""
        return angle_for_width(width)

    def width_for_angle(self, angle: float) -> float:
        """Pad-face distance [m] at driver angle ``angle`` [rad]."""
        return width_for_angle(angle)

    @property
    def max_width(self) -> float:
        """Opening [m] of the fully open gripper."""
        return width_for_angle(GRIPPER_OPEN)

    # ------------------------------------------------------------------ state and commands

    def _reset_joints(self, angle: float) -> None:
        for name, q in gripper_joint_positions(angle).items():
            self.client.resetJointState(self.body, self.joint_index[name], q, 0.0)

    def reset(self, angle: float = GRIPPER_OPEN) -> None:
        """Teleport the linkage to driver ``angle`` [rad] (every joint consistent), zero
        velocity, and hold it there."""
        self._reset_joints(angle)
        self.command(angle)

    def command(self, angle: float) -> None:
        """Drive ``finger_joint`` towards ``angle`` [rad] under the torque limit (non-blocking)."""
        a = float(np.clip(angle, GRIPPER_OPEN, GRIPPER_CLOSED))
        self._target = a
        for j in self.motors:
            self.client.setJointMotorControl2(
                self.body, j, pybullet.POSITION_CONTROL, targetPosition=a,
                force=self._squeeze, maxVelocity=self.max_velocity)

    def open(self, width: float | None = None) -> None:
        """Command the opening ``width`` [m] (None: fully open) under the gripper's ``force``."""
        self._squeeze = self.force
        self.command(GRIPPER_OPEN if width is None else self.angle_for_width(width))

    def close(self, force: float | None = None) -> None:
        """Command full closure; the torque limit, ``force`` [N m] (default: the gripper's
        ``force``), stops the pads on an object and sets how hard they squeeze it."""
        self._squeeze = self.force if force is None else float(force)
        self.command(GRIPPER_CLOSED)

    @property
    def squeeze(self) -> float:
        """The driver torque limit [N m] the gripper holds with now."""
        return self._squeeze

    def hold(self) -> None:
        """Keep the current driver angle (e-stop): the grip force stays as commanded so far."""
        if self._target < GRIPPER_CLOSED:  # a closing gripper keeps squeezing; else freeze
            self.command(self.angle())

    @property
    def target(self) -> float:
        """The last commanded driver angle [rad]."""
        return self._target

    def angle(self) -> float:
        """Driver angle [rad] from the joint state."""
        return float(self.client.getJointState(self.body, self.driver)[0])

    def speed(self) -> float:
        """Driver angular speed [rad/s]."""
        return float(self.client.getJointState(self.body, self.driver)[1])

    def opening(self) -> float:
        """Distance between the pad faces [m], from the driver angle."""
        return self.width_for_angle(self.angle())

    def mimic_errors(self) -> dict[str, float]:
        """Per mimic joint, ``q - multiplier * q_driver`` [rad] (0 when the linkage is consistent)."""
        qd = self.angle()
        return {n: float(self.client.getJointState(self.body, self.joint_index[n])[0]) - m * qd
                for n, m in GRIPPER_MIMIC.items()}

    def pad_normals(self) -> tuple[np.ndarray, np.ndarray]:
        """World directions of the two pads' inner-face normals (pad link y axes)."""
        out = []
        for link in self.pad_links:
            q = self.client.getLinkState(self.body, link, computeForwardKinematics=True)[5]
            R = np.asarray(self.client.getMatrixFromQuaternion(q)).reshape(3, 3)
            out.append(R[:, 1])
        return out[0], out[1]

    def contacts(self, bodies: Iterable[int] | None = None) -> GraspContact:
        """Bodies (all, or only ``bodies``) touching the left and right fingers."""
        allowed = None if bodies is None else set(bodies)
        sides: list[dict[int, float]] = [{}, {}]
        for side, links in enumerate((self.left_links, self.right_links)):
            for link in links:
                for cp in self.client.getContactPoints(bodyA=self.body, linkIndexA=link):
                    other = cp[2]
                    if other == self.body or (allowed is not None and other not in allowed):
                        continue
                    sides[side][other] = sides[side].get(other, 0.0) + float(cp[9])
        return GraspContact(sides[0], sides[1])
