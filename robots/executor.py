"""Runs motions on the simulated UR5e + 2F-85: position-controlled joints at the physics tick,
joint-state streaming, emergency stop.

Every control tick is one PyBullet ``stepSimulation`` (1/240 s, 4 substeps, as configured by
:class:`scenes.physics.BinPhysics`). Arm joints are position-controlled (PyBullet
``POSITION_CONTROL`` with the trajectory's position and velocity as targets and the UR5e's
joint torque limits: 150 N m for the base, shoulder and elbow, 28 N m for the wrists); the
gripper is driven through :class:`robots.gripper.Gripper2F85`.

Streaming: a callback receives a :class:`JointState` every ``stream_every`` ticks (every 4 at
240 Hz = 60 Hz of simulated time). Emergency stop: a ``threading.Event``; when it is set the
next tick holds the arm where it is (targets = measured positions, zero velocity), leaves the
gripper as commanded, lets the arm come to rest for ``STOP_SETTLE`` [s] and raises
:class:`Stopped`, which the caller turns into an outcome. The simulation stays consistent:
nothing is teleported and no motor is left tracking a stale trajectory.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robots.assets import ARM_JOINT_NAMES
from robots.errors import RobotError
from robots.gripper import Gripper2F85
from robots.timing import CycleClock
from robots.trajectory import Trajectory
from scenes.bullet import BulletClient, pybullet

Array = NDArray[np.float64]

UR5E_TORQUE = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
"""UR5e joint torque limits [N m], base to wrist 3."""
POSITION_GAIN = 0.3
VELOCITY_GAIN = 1.0
STOP_SETTLE = 0.05
"""Simulated time [s] the arm is given to come to rest after an emergency stop."""


@dataclass(frozen=True)
class JointState:
    """One streamed sample: simulated time ``t`` [s] since the world was loaded or reset,
    arm joints ``q`` (6,) [rad] in ``names`` order, gripper driver angle ``gripper`` [rad]
    (0 open, 0.8 closed), pad opening ``opening`` [m], and the motion ``phase``."""

    t: float
    q: Array
    gripper: float
    opening: float
    phase: str
    names: tuple[str, ...] = ARM_JOINT_NAMES


class Stopped(RobotError):
    """The emergency stop was set; the robot holds still where it stopped."""


JointStateCallback = Callable[[JointState], None]


class Executor:
    """Drives the arm and gripper of ``robot`` in ``client``, one physics tick at a time.

    Args:
        client: PyBullet client (its ``fixedTimeStep`` must equal ``dt``).
        robot: robot body id; ``arm_joints`` its six arm joint indices.
        gripper: the gripper driver.
        dt: control tick = physics step [s].
        stream_every: ticks between two streamed joint states.
    """

    def __init__(self, client: BulletClient, robot: int, arm_joints: list[int],
                 gripper: Gripper2F85, dt: float, stream_every: int = 4) -> None:
        if stream_every < 1:
            raise RobotError("stream_every must be >= 1 tick")
        self.client = client
        self.robot = robot
        self.arm_joints = list(arm_joints)
        self.gripper = gripper
        self.dt = float(dt)
        self.stream_every = int(stream_every)
        self.time = 0.0
        self.ticks = 0
        self.phase = "idle"
        self.on_joint_state: JointStateCallback | None = None
        self.stop: threading.Event | None = None
        self.clock = CycleClock()
        self.after_tick: Callable[[], None] | None = None  # e.g. waking frozen objects

    # ------------------------------------------------------------------ state

    def q(self) -> Array:
        """Measured arm joint positions (6,) [rad]."""
        return np.array([s[0] for s in self.client.getJointStates(self.robot, self.arm_joints)])

    def qd(self) -> Array:
        """Measured arm joint velocities (6,) [rad/s]."""
        return np.array([s[1] for s in self.client.getJointStates(self.robot, self.arm_joints)])

    def joint_state(self) -> JointState:
        return JointState(self.time, self.q(), self.gripper.angle(), self.gripper.opening(),
                          self.phase)

    def teleport(self, q: Array) -> None:
        """Put the arm at ``q`` [rad] at rest and hold it there (loading, reset; not a motion)."""
        for j, v in zip(self.arm_joints, q):
            self.client.resetJointState(self.robot, j, float(v), 0.0)
        self.command(q, np.zeros(6))

    def command(self, q: Array, qd: Array) -> None:
        """Set the arm's position-motor targets: positions [rad] and velocities [rad/s]."""
        self.client.setJointMotorControlArray(
            self.robot, self.arm_joints, pybullet.POSITION_CONTROL,
            targetPositions=list(map(float, q)), targetVelocities=list(map(float, qd)),
            forces=list(UR5E_TORQUE), positionGains=[POSITION_GAIN] * 6,
            velocityGains=[VELOCITY_GAIN] * 6)

    # ------------------------------------------------------------------ ticking

    def tick(self) -> None:
        """One control tick: honour the e-stop, step the physics, stream when due."""
        if self.stop is not None and self.stop.is_set():
            self._halt()
        t0 = time.perf_counter()
        self.client.stepSimulation()
        self.clock.physics += time.perf_counter() - t0
        self.clock.ticks += 1
        if self.after_tick is not None:
            t1 = time.perf_counter()
            self.after_tick()
            self.clock.waking += time.perf_counter() - t1
        self.ticks += 1
        self.time = self.ticks * self.dt
        if self.on_joint_state is not None and self.ticks % self.stream_every == 0:
            self.on_joint_state(self.joint_state())

    def _halt(self) -> None:
        phase = self.phase
        self.phase = "stopped"
        self.command(self.q(), np.zeros(6))
        self.gripper.hold()
        for _ in range(max(1, round(STOP_SETTLE / self.dt))):
            self.client.stepSimulation()
            self.ticks += 1
            self.time = self.ticks * self.dt
            if self.on_joint_state is not None and self.ticks % self.stream_every == 0:
                self.on_joint_state(self.joint_state())
        self.command(self.q(), np.zeros(6))
        raise Stopped(f"emergency stop during {phase}")

    def follow(self, traj: Trajectory, phase: str,
               every_tick: Callable[[int], None] | None = None) -> None:
        """Track ``traj`` sample by sample (one tick each); ``every_tick(k)`` runs after tick k."""
        if abs(traj.dt - self.dt) > 1e-12:
            raise RobotError(f"trajectory sampled at {traj.dt} s, the controller ticks at {self.dt} s")
        self.phase = phase
        for k in range(1, len(traj)):
            self.command(traj.q[k], traj.qd[k])
            self.tick()
            if every_tick is not None:
                every_tick(k)
        self.command(traj.q[-1], np.zeros(6))

    def wait(self, seconds: float, phase: str,
             until: Callable[[], bool] | None = None, min_seconds: float = 0.0) -> float:
        """Tick for up to ``seconds`` [s] (arm holding its targets), returning early once
        ``until()`` holds after ``min_seconds``. Returns the simulated time spent [s]."""
        self.phase = phase
        n = max(1, round(seconds / self.dt))
        n_min = round(min_seconds / self.dt)
        for k in range(1, n + 1):
            self.tick()
            if until is not None and k >= n_min and until():
                return k * self.dt
        return n * self.dt

    def close_gripper(self, timeout: float = 1.5, min_time: float = 0.25,
                      force: float | None = None) -> float:
        """Close under the driver torque limit ``force`` [N m] (default: the gripper's) until
        the driver stops moving (or ``timeout`` [s]); returns [s]."""
        self.gripper.close(force)
        calm = [0]

        def settled() -> bool:
            calm[0] = calm[0] + 1 if abs(self.gripper.speed()) < 0.02 else 0
            return calm[0] >= 12

        return self.wait(timeout, "close", settled, min_time)

    def open_gripper(self, width: float | None = None, timeout: float = 1.0) -> float:
        """Open to ``width`` [m] (None: fully) and wait until there (or ``timeout`` [s])."""
        self.gripper.open(width)
        target = self.gripper.target
        return self.wait(timeout, "open", lambda: abs(self.gripper.angle() - target) < 0.01,
                         0.05)
