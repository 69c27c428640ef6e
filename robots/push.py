"""A push on a cell: the closed gripper presses on an object's top and drags it across the
floor, to bring an object that no grasp can reach (flush against a wall, a neighbour or in a
corner) into the open before it is picked.

Push convention (what callers pass): ``start`` and ``end`` [m, world frame] are where the
lowest point of the closed pads is at the start and at the end of the drag; the drag is
horizontal (``end`` is taken at ``start``'s height) and ``start`` lies a few millimetres
below the object's top (the press). ``yaw`` [rad] is the closing direction's angle about
world z (None: across the drag, so both fingers lead side by side); ``lean`` [rad] tips the
gripper's top towards the drag (:func:`push_pose`). The gripper closes, comes down along
its approach onto ``start``, drags in a straight line to ``end`` at
``PushConfig.speed``, lifts straight up and parks.

Checked before any motion (a refusal with a reason, joints untouched): finite points, both
inside the red bin's footprint and above its floor, a drag no longer than
``PushConfig.max_distance``; the pre-push pose reachable; the descent free but for the
fingers on ``expected``; drag and lift reachable as straight lines, the wrist, palm and arm
touching nothing (the fingers may touch objects: they push them) and the fingers no wall.

Outcome: ``moved`` how far [m] the ``expected`` object's origin moved in the floor plane
(the simulator's truth, for judging; None without ``expected``).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robots.cell import PickCell
from robots.errors import RobotError
from robots.executor import JointStateCallback, Stopped
from robots.gripper_geometry import pad_reach
from robots.kinematics import HOME_Q
from robots.pick import ArmRun
from robots.pick_plan import PARK_Q, Refusal, set_gripper
from robots.planning import PlanningError, cartesian_path, plan_joint_path
from scenes.errors import FreeGraspError

Array = NDArray[np.float64]

__all__ = ["PushConfig", "PushOutcome", "PushPlan", "plan_push_motion", "push_object",
           "push_pose"]


@dataclass(frozen=True)
class PushConfig:
    """Settings of a push. Lengths [m], speeds [m/s]."""

    speed: float = 0.05
    """Drag speed: slow enough that a pressed object follows the pads rather than tipping."""
    max_distance: float = 0.15
    pregrasp_distance: float = 0.12
    """How far above ``start`` the pads come down from."""
    lift: float = 0.10
    """How far the pads rise straight up after the drag."""
    approach_margin: float = 0.0


@dataclass(frozen=True)
class PushOutcome:
    """What a push did: ``pushed`` the drag ran to its end; ``refused`` refused before any
    motion; ``stopped`` halted by the e-stop; ``reason`` why (or "ok"); ``moved`` [m] (see
    the module doc); ``sim_seconds`` / ``wall_seconds``; ``phases`` (name, simulated s)."""

    pushed: bool
    reason: str
    refused: bool = False
    stopped: bool = False
    expected: int | None = None
    moved: float | None = None
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    phases: tuple[tuple[str, float], ...] = field(default=(), repr=False)


@dataclass
class PushPlan:
    """A checked push, before motion: the joint paths (N, 6) [rad] of ``approach`` (park
    -> above the start, joint space), ``descent``, ``drag`` and ``lift`` (Cartesian lines),
    and ``T_start`` the tcp pose [m] at the start of the drag."""

    T_start: Array
    approach: Array
    descent: Array
    drag: Array
    lift: Array


def push_pose(tip: ArrayLike, yaw: float, lean: float = 0.0,
              toward: ArrayLike | None = None) -> Array:
    """``T_world_tcp`` (4, 4) of the closed gripper with the lowest point of its pads at
    ``tip`` [m] and its closing direction at ``yaw`` [rad] about world z: pointing straight
    down, or with its top leant ``lean`` [rad] towards the world xy direction ``toward``
    (the drag's: the gripper pulls the object towards itself, its body away from the wall
    the object leaves)."""
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.eye(3)
    R[:, 0] = [c, s, 0.0]  # x = closing, z = approach (down), y = z cross x
    R[:, 2] = [0.0, 0.0, -1.0]
    R[:, 1] = np.cross(R[:, 2], R[:, 0])
    if lean:
        u = np.zeros(3)
        u[:2] = np.asarray(toward, dtype=float).reshape(-1)[:2]
        u /= max(float(np.linalg.norm(u)), 1e-12)
        k = np.cross([0.0, 0.0, 1.0], u)  # rotating world z about k tips it towards u
        kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        R = (np.eye(3) + math.sin(lean) * kx + (1 - math.cos(lean)) * kx @ kx) @ R
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(tip, dtype=float).reshape(3) - pad_reach(None) * R[:, 2]
    return T


def _check_points(w: PickCell, start: Array, end: Array, cfg: PushConfig) -> str:
    """A reason to refuse the push's points, or ""."""
    if start.shape != (3,) or end.shape != (3,) or not (np.isfinite(start).all()
                                                         and np.isfinite(end).all()):
        return f"push points must be two finite (3,) world points [m], got {start}, {end}"
    b = w.workcell.red_bin
    for name, p in (("start", start), ("end", end)):
        if not b.contains_xy(p):
            return (f"push {name} ({p[0]:.3f}, {p[1]:.3f}) m is outside the red bin's "
                    "footprint")
    if not b.floor_z <= float(start[2]) <= b.floor_z + b.wall_height + 0.3:
        return f"push height {start[2]:.3f} m is not within the red bin"
    length = float(np.linalg.norm(end[:2] - start[:2]))
    if length > cfg.max_distance:
        return f"a {length * 100:.0f} cm push is longer than the {cfg.max_distance * 100:.0f} cm allowed"
    if length < 1e-3:
        return "the push starts and ends at the same point"
    return ""


def plan_push_motion(w: PickCell, start: Array, end: Array, yaw: float, lean: float,
                     expected: int | None, cfg: PushConfig) -> PushPlan:
    """Every check and plan that can be made before moving (raises Refusal / PlanningError)."""
    kin, chk, pick = w.kin, w.checker, w.config
    body = w.bodies.get(expected) if expected is not None else None
    objects = set(w.bodies.values())
    failures: list[Refusal] = []
    saved = w.gripper.angle()
    try:
        set_gripper(w, w.gripper.angle_for_width(0.0))
        for flip in (0.0, math.pi):  # the closed gripper is the same turned by pi
            T0 = push_pose(start, yaw + flip, lean, end - start)
            T1 = push_pose(end, yaw + flip, lean, end - start)
            T_pre = T0.copy()
            T_pre[:3, 3] -= cfg.pregrasp_distance * T0[:3, 2]
            res = kin.ik(T_pre, HOME_Q, q_current=HOME_Q, max_restarts=6, min_solutions=1)
            if not res.ok or res.q is None:
                failures.append(Refusal(f"the pose {cfg.pregrasp_distance * 100:.0f} cm above the "
                                        "push start is unreachable", "pre-push", T_pre[:3, 3]))
                continue
            phase = "pre-push"
            try:
                chk.ignored, chk.finger_ignored = set(), set()
                with chk.probing():
                    hit = chk.check(res.q, pick.plan_margin)
                if hit is not None:
                    raise PlanningError(f"the pose above the push start collides: {hit}", hit,
                                        T_pre[:3, 3])
                phase = "descend"
                chk.finger_ignored = {body} if body is not None else set()
                descent = cartesian_path(chk, kin, res.q, T0, margin=cfg.approach_margin,
                                         what="push descent")
                phase = "drag"
                chk.finger_ignored = objects
                drag = cartesian_path(chk, kin, descent[-1], T1, margin=0.0, what="push")
                phase = "lift"
                T_up = T1.copy()
                T_up[2, 3] += cfg.lift
                lift = cartesian_path(chk, kin, drag[-1], T_up, margin=0.0, what="lift")
                phase = "approach"
                chk.ignored, chk.finger_ignored = set(), set()
                approach = plan_joint_path(chk, kin, PARK_Q, res.q, margin=pick.plan_margin,
                                           time_limit=pick.plan_time, what="move above the push")
                return PushPlan(T0, approach, descent, drag, lift)
            except PlanningError as err:
                failures.append(Refusal(str(err), phase, err.where))
    finally:
        set_gripper(w, saved)
        chk.ignored, chk.finger_ignored = set(), set()
    raise failures[0]


def push_object(world: PickCell, start: ArrayLike, end: ArrayLike, yaw: float | None = None,
                lean: float = 0.0, expected: int | None = None, config: PushConfig | None = None,
                on_joint_state: JointStateCallback | None = None,
                stop: threading.Event | None = None) -> PushOutcome:
    """Push with the closed gripper from ``start`` to ``end`` (see the module doc). Never
    raises for bad input or an unsafe push: the outcome says why it was refused."""
    cfg = config or PushConfig()
    run = ArmRun(world, on_joint_state, stop)
    w = world
    try:
        p0 = np.asarray(start, dtype=float).reshape(-1)
        p1 = np.asarray(end, dtype=float).reshape(-1)
        reason = _check_points(w, p0, p1, cfg) if p0.shape == p1.shape == (3,) else \
            f"push points must be (3,) world points [m], got shapes {p0.shape} and {p1.shape}"
        if not reason and not (math.isfinite(float(lean)) and
                               0.0 <= math.degrees(lean) <= w.config.max_tilt_deg):
            reason = (f"lean must be 0 to {w.config.max_tilt_deg:.0f} deg, got "
                      f"{math.degrees(lean):.1f}")
        if not reason and expected is not None and expected not in w.object_ids():
            reason = f"expected object {expected} is not in the world {list(w.object_ids())}"
        if reason:
            return _outcome(run, False, f"refused: {reason}", refused=True, expected=expected)
        p1 = np.array([p1[0], p1[1], p0[2]])
        d = p1[:2] - p0[:2]
        yaw = float(yaw) if yaw is not None else math.atan2(d[1], d[0]) + math.pi / 2
        if stop is not None and stop.is_set():
            return _outcome(run, False, "emergency stop set before the motion", stopped=True,
                            expected=expected)
        before = _xy(w, expected)
        try:
            if float(np.max(np.abs(run.ex.q() - PARK_Q))) > 1e-2:
                run.home()
            plan = plan_push_motion(w, p0, p1, yaw, lean, expected, cfg)
        except (Refusal, PlanningError) as err:
            return _outcome(run, False, f"refused: {err}", refused=True, expected=expected)
        try:
            with run.frozen():
                run.freeze()
                run.timed("close", run.ex.close_gripper, w.config.close_timeout)
                run.move_joint_path(plan.approach, "approach")
                run.thaw()  # the drag moves the object and whatever it meets
                run.move_line(plan.descent, "descend", w.config.approach_speed)
                run.move_line(plan.drag, "push", cfg.speed)
                run.freeze()  # what came to rest is static again while the arm leaves
                run.move_line(plan.lift, "lift", w.config.lift_speed)
                moved = _moved(w, expected, before)
                note = ""
                try:
                    run.home()
                except PlanningError as err:
                    note = f"; not parked: {err}"
            return _outcome(run, True, "ok" + note, expected=expected, moved=moved)
        except Stopped as err:
            return _outcome(run, False, str(err), stopped=True, expected=expected,
                            moved=_moved(w, expected, before))
        except (RobotError, FreeGraspError) as err:
            with contextlib.suppress(RobotError, FreeGraspError):
                run.home()
            return _outcome(run, False, f"aborted during the push: {err}", expected=expected,
                            moved=_moved(w, expected, before))
    finally:
        run.close()


def _xy(w: PickCell, instance: int | None) -> Array | None:
    return None if instance is None else w.object_pose(instance)[:2, 3].copy()


def _moved(w: PickCell, instance: int | None, before: Array | None) -> float | None:
    after = _xy(w, instance)
    return None if after is None or before is None else float(np.linalg.norm(after - before))


def _outcome(run: ArmRun, pushed: bool, reason: str, **kw: object) -> PushOutcome:
    return PushOutcome(pushed, reason, sim_seconds=run.w.sim_time - run.t0,
                       wall_seconds=time.perf_counter() - run.wall0, phases=tuple(run.phases),
                       **kw)  # type: ignore[arg-type]
