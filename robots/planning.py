"""Collision-free arm paths: OMPL RRTConnect in joint space, IK-tracked Cartesian lines.

Joint space: the planner library is OMPL (PyPI ``ompl`` wheels, ``RRTConnect`` plus
``PathSimplifier.simplifyMax``) over the six UR5e joints, with a Python validity callback
that asks :class:`robots.collision.CollisionChecker` (PyBullet closest points). The straight
segment from start to goal is tried first (no planner call when it is free); every returned
path is re-checked at a fine joint step before it is accepted, since OMPL checks motions
only at its own resolution.

Cartesian lines (approach, lift): the tcp moves on a straight line at constant orientation;
each step of at most ``step`` [m] is solved by :class:`robots.kinematics.ArmKinematics`
warm-started from the previous solution; a joint jump larger than ``max_joint_step`` [rad]
between steps (a branch switch) refuses the line, and each configuration is collision-checked.

Failures raise :class:`PlanningError` whose message says what collided (link and body) or
which pose was unreachable. Angles [rad], lengths [m], times [s].
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou
from scipy.spatial.transform import Rotation, Slerp

from robots.collision import Collision, CollisionChecker
from robots.errors import RobotError
from robots.kinematics import ArmKinematics
from scenes.transforms import check_transform, describe_pose, rotation_angle

Array = NDArray[np.float64]

ou.setLogLevel(ou.LOG_WARN)
PLANNER_SEED = 20240917
"""Seed of OMPL's generator of per-sampler seeds, set on import (before OMPL makes any
generator): the same calls plan the same paths in every run (unseeded, OMPL seeds from the
clock: a pick test failed in one clean-clone run of the suite and passed in two others).
RRTConnect's time limit can still cut a search short on a loaded machine."""
ou.RNG.setSeed(PLANNER_SEED)
CHECK_STEP = 0.01
"""Largest joint change [rad] between two collision-checked configurations of a path."""


class PlanningError(RobotError):
    """No safe path. ``collision`` is set when a collision was the reason; ``where`` is the
    world point [m] of the tcp at the configuration or pose that failed (None: the search
    as a whole failed, no one place)."""

    def __init__(self, message: str, collision: Collision | None = None,
                 where: ArrayLike | None = None) -> None:
        super().__init__(message)
        self.collision = collision
        self.where = None if where is None else np.asarray(where, dtype=float).reshape(3)


def plan_joint_path(checker: CollisionChecker, kin: ArmKinematics, q_start: ArrayLike,
                    q_goal: ArrayLike, *, margin: float | None = None, time_limit: float = 2.0,
                    attempts: int = 3, what: str = "motion") -> Array:
    """Collision-free joint path (N, 6) [rad] from ``q_start`` to ``q_goal`` (both included).

    Raises :class:`PlanningError` if the start or goal collides (naming the pair) or no path
    is found within ``attempts`` x ``time_limit`` [s] of RRTConnect. Its wall time is added
    to ``checker.clock.planning``.
    """
    with checker.clock.measure("planning"):
        return _plan_joint_path(checker, kin, q_start, q_goal, margin, time_limit, attempts,
                                what)


def _plan_joint_path(checker: CollisionChecker, kin: ArmKinematics, q_start: ArrayLike,
                     q_goal: ArrayLike, margin: float | None, time_limit: float,
                     attempts: int, what: str) -> Array:
    qs = kin.check_q(q_start, "q_start")
    qg = kin.check_q(q_goal, "q_goal")
    if not (kin.within_limits(qs, 1e-6) and kin.within_limits(qg, 1e-6)):
        raise PlanningError(f"{what}: start or goal outside the joint limits")
    with checker.probing():
        for name, q in (("start", qs), ("goal", qg)):
            hit = checker.check(q, margin)
            if hit is not None:
                raise PlanningError(f"{what}: the {name} configuration collides: {hit}", hit,
                                    kin.fk(q)[:3, 3])
        if checker.check_segment(qs, qg, CHECK_STEP, margin) is None:
            return np.array([qs, qg])
        lo = np.maximum(kin.lower, np.minimum(qs, qg) - math.pi / 2)
        hi = np.minimum(kin.upper, np.maximum(qs, qg) + math.pi / 2)
        last = ""
        for _ in range(max(1, attempts)):
            path = _rrt_connect(checker, qs, qg, lo, hi, margin, time_limit)
            if path is None:
                last = f"RRTConnect found no path in {time_limit:.1f} s"
                continue
            bad = checker.check_path(path, CHECK_STEP, margin)
            if bad is None:
                return path
            last = f"the simplified path collides: {bad[1]}"
    raise PlanningError(f"{what}: no collision-free joint path ({last})")


def _rrt_connect(checker: CollisionChecker, qs: Array, qg: Array, lo: Array, hi: Array,
                 margin: float | None, time_limit: float) -> Array | None:
    space = ob.RealVectorStateSpace(6)
    bounds = ob.RealVectorBounds(6)
    for i in range(6):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    q = np.zeros(6)

    def valid(state: object) -> bool:
        for i in range(6):
            q[i] = state[i]  # type: ignore[index]
        return checker.check(q, margin) is None

    si.setStateValidityChecker(valid)
    si.setStateValidityCheckingResolution(CHECK_STEP / max(space.getMaximumExtent(), 1e-9))
    si.setup()
    start, goal = si.allocState(), si.allocState()
    for i in range(6):
        start[i] = float(qs[i])
        goal[i] = float(qg[i])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal)
    planner = og.RRTConnect(si)
    planner.setProblemDefinition(pdef)
    planner.setup()
    status = planner.solve(float(time_limit))
    if status.asString() != "Exact solution":
        return None
    path = pdef.getSolutionPath()
    og.PathSimplifier(si).simplifyMax(path)
    out = np.array([[path.getState(k)[i] for i in range(6)] for k in range(path.getStateCount())])
    out[0], out[-1] = qs, qg
    return out


def cartesian_path(checker: CollisionChecker | None, kin: ArmKinematics, q_start: ArrayLike,
                   T_goal: ArrayLike, *, step: float = 0.005, max_joint_step: float = 0.15,
                   margin: float | None = None, what: str = "line") -> Array:
    """Joint path (N, 6) [rad] moving the tcp on a straight line from ``fk(q_start)`` to
    ``T_goal`` (4x4, base frame) at the start orientation interpolated to the goal's.

    Each configuration is collision-checked when ``checker`` is given (the wall time then
    counts in ``checker.clock.planning``). Raises :class:`PlanningError` naming the
    unreachable pose or the colliding pair.
    """
    if checker is None:
        return _cartesian_path(None, kin, q_start, T_goal, step, max_joint_step, margin, what)
    with checker.clock.measure("planning"):
        return _cartesian_path(checker, kin, q_start, T_goal, step, max_joint_step, margin, what)


def _cartesian_path(checker: CollisionChecker | None, kin: ArmKinematics, q_start: ArrayLike,
                    T_goal: ArrayLike, step: float, max_joint_step: float,
                    margin: float | None, what: str) -> Array:
    q0 = kin.check_q(q_start, "q_start")
    Tg = check_transform(T_goal, "T_goal")
    T0 = kin.fk(q0)
    dist = float(np.linalg.norm(Tg[:3, 3] - T0[:3, 3]))
    ang = rotation_angle(T0, Tg)
    n = max(1, math.ceil(max(dist / step, ang / 0.05)))
    R0, R1 = T0[:3, :3], Tg[:3, :3]
    qs = [q0]
    for k in range(1, n + 1):
        s = k / n
        T = np.eye(4)
        T[:3, 3] = T0[:3, 3] + s * (Tg[:3, 3] - T0[:3, 3])
        T[:3, :3] = _slerp(R0, R1, s)
        res = kin.ik(T, qs[-1], max_restarts=0)
        if not res.ok or res.q is None:
            raise PlanningError(f"{what}: tcp pose {describe_pose(T)} is unreachable "
                                f"along the line ({res.message})", where=T[:3, 3])
        jump = float(np.max(np.abs(res.q - qs[-1])))
        if jump > max_joint_step:
            raise PlanningError(f"{what}: joint jump of {jump:.2f} rad at tcp pose "
                                f"{describe_pose(T)} (singularity or branch switch)",
                                where=T[:3, 3])
        qs.append(res.q)
    path = np.array(qs)
    if checker is not None:
        with checker.probing():
            bad = checker.check_path(path, CHECK_STEP, margin)
        if bad is not None:
            raise PlanningError(f"{what}: {bad[1]}", bad[1], kin.fk(bad[0])[:3, 3])
    return path


def _slerp(R0: Array, R1: Array, s: float) -> Array:
    """Rotation matrix a fraction ``s`` of the way from ``R0`` to ``R1`` (geodesic)."""
    if s <= 0.0:
        return R0.copy()
    if s >= 1.0:
        return R1.copy()
    key = Rotation.from_matrix(np.stack([R0, R1]))
    return Slerp([0.0, 1.0], key)([s]).as_matrix()[0]
