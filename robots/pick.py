"""One pick-and-place cycle on a cell (:class:`robots.cell.PickCell`, e.g.
:class:`robots.world.SimWorld`): check and plan (:mod:`robots.pick_plan`), refuse or
execute, judge.

Grasp convention (what callers pass): ``T_world_tcp`` (4x4, world frame [m]) is the pose of
the tcp frame of :mod:`robots.assets` at the grasp: **z = approach direction** (from the
gripper into the object; straight down for a top grasp), **x = closing direction** (the
line joining the pads), origin = the point midway between the pads at the grasp depth
(the pad centres, averaged over the open and closed gripper). A grasp rotated by pi about
its approach axis is the same grasp for the symmetric 2F-85; the executor uses whichever
needs less wrist motion. ``width`` [m] is the object's width at the grasp; the gripper
pre-opens to ``width + 2 cm`` (None: fully open, 86 mm).

Cycle: park -> (joint-space plan, OMPL) pre-grasp ``pregrasp_distance`` back along the
approach axis -> straight-line Cartesian descent -> force-limited close -> straight lift
(world z) -> (joint-space plan with the object attached) above the blue bin -> release ->
park. Joint moves are min-jerk under the UR5e limits of :class:`robots.trajectory.JointLimits`.

Everything that can be checked is checked *before any motion* (refusal: failure "P" with a
reason, joints untouched): a malformed / NaN pose or width, an approach more than
``max_tilt_deg`` from straight down, a grasp point outside the red bin's footprint, an
unreachable pre-grasp / grasp / lift / place pose, a colliding approach (the fingers may
touch the target; the palm, wrist and arm may touch nothing), no collision-free path. The
grasp depth is raised along the approach axis, if needed, so that the pads, closed to
``width`` less 5 mm (fully, when no width is given), stay ``floor_clearance`` above the red
bin floor (``PickOutcome.depth_raise``): the 2F-85's pads move forward as they close.

Outcome: ``held`` is the object pinched by both fingers after closing (PyBullet contact
points of the pads and inner fingers, not the highest body); ``kept`` whether it was still
pinched by both fingers at the end of the transfer (how far it slid or turned in the grip
is in the reason when it was lost); ``placed`` whether it came to rest inside the blue bin. Failure kinds (the paper):
"P" = no reachable / safe grasp (refused), closed on nothing, or closed on another object
than ``expected``; "M" = lost during the motion (or released but not in the blue bin).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robots.cell import PickCell
from robots.errors import InvalidPose, RobotError
from robots.executor import JointStateCallback, Stopped
from robots.freeze import Freezer, freezer
from robots.pick_plan import (
    PARK_Q,
    PickConfig,
    PickPlan,
    Refusal,
    hang_below_tcp,
    place_q,
    plan_pick,
    validate_grasp,
)
from robots.pick_preview import PickPreview
from robots.planning import CHECK_STEP, PlanningError, cartesian_path, plan_joint_path
from robots.trajectory import retime_dense, retime_waypoints
from scenes.errors import FreeGraspError
from scenes.transforms import pybullet_pose_to_matrix

Array = NDArray[np.float64]

@dataclass(frozen=True)
class PickOutcome:
    """What a pick-and-place did. See the module docstring for the terms.

    ``held``: instance pinched after closing (None: nothing); ``expected``: the instance the
    caller meant; ``placed``: ``held`` came to rest in the blue bin; ``kept``: it stayed in
    the gripper through the motion; ``failure``: None, "P" or "M"; ``reason``: why (or
    "ok"); ``refused``: refused before any motion; ``stopped``: halted by the e-stop;
    ``final_position``: where ``held`` ended (world [m]); ``grasp``: the executed
    ``T_world_tcp`` (after the pi flip and the depth raise); ``depth_raise`` [m];
    ``sim_seconds`` / ``wall_seconds``: simulated and wall-clock duration; ``phases``:
    (name, simulated seconds) of each executed phase.
    """

    held: int | None
    placed: bool
    kept: bool
    failure: str | None
    reason: str
    stopped: bool = False
    refused: bool = False
    expected: int | None = None
    final_position: tuple[float, float, float] | None = None
    grasp: Array | None = field(default=None, repr=False)
    depth_raise: float = 0.0
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    phases: tuple[tuple[str, float], ...] = ()
    plan_note: str = ""
    """With a preview: "as previewed", or why (some of) the motion was planned again."""

    @property
    def success(self) -> bool:
        """Held the expected object (or any, if none was expected), kept it, placed it."""
        return self.failure is None and not self.stopped and self.placed and self.held is not None


# ------------------------------------------------------------------------------------ API


def pick_and_place(world: PickCell, T_world_tcp: ArrayLike, width: float | None = None,
                   expected: int | None = None, on_joint_state: JointStateCallback | None = None,
                   stop: threading.Event | None = None,
                   plan: PickPreview | None = None) -> PickOutcome:
    """Pick the object at grasp ``T_world_tcp`` and drop it in the blue bin (see module doc).

    Never raises for bad input or an unsafe grasp: the outcome says why it was refused.
    ``on_joint_state`` receives joint states at ``config.stream_hz`` of simulated time;
    setting ``stop`` halts the robot at the next control tick (``stopped=True``).

    ``plan``: a preview of this grasp (:func:`robots.pick_preview.preview_pick`). While the
    world is as it was planned in, the approach and descent run exactly as previewed and
    the previewed transfer is kept if it is still free with the object held; a refused
    preview is refused again without planning. Anything planned again is named in
    ``plan_note``.
    """
    run = ArmRun(world, on_joint_state, stop)
    try:
        return run.pick(T_world_tcp, width, expected, plan)
    finally:
        run.close()


def go_home(world: PickCell, on_joint_state: JointStateCallback | None = None,
            stop: threading.Event | None = None) -> bool:
    """Open the gripper, back out straight up if the arm touches anything, plan to park."""
    run = ArmRun(world, on_joint_state, stop)
    try:
        run.home()
        return True
    except (Stopped, PlanningError):
        return False
    finally:
        run.close()


# ------------------------------------------------------------------------------------ run


class ArmRun:
    """One call that moves the arm (a pick, a push, going home): its timing, phases and
    the executor's callbacks, and the motions every such call is made of."""

    def __init__(self, world: PickCell, cb: JointStateCallback | None,
                 stop: threading.Event | None) -> None:
        self.w = world
        self.cfg = world.config
        self.ex = world.executor
        self.ex.on_joint_state = cb
        self.ex.stop = stop
        self.stop = stop
        self.t0 = world.sim_time
        self.wall0 = time.perf_counter()
        self.freezer: Freezer | None = None
        self.phases: list[tuple[str, float]] = []
        self.previewed = False  # running a preview's plan
        self.notes: list[str] = []

    def close(self) -> None:
        self.ex.on_joint_state = None
        self.ex.stop = None
        self.ex.phase = "idle"
        w = self.w
        w.checker.ignored = set()
        w.checker.finger_ignored = set()
        w.checker.detach()

    def outcome(self, **kw: object) -> PickOutcome:
        return PickOutcome(sim_seconds=self.w.sim_time - self.t0,
                           wall_seconds=time.perf_counter() - self.wall0,
                           phases=tuple(self.phases), plan_note="; ".join(self.notes),
                           **kw)  # type: ignore[arg-type]

    def timed(self, name: str, fn, *args, **kw):  # type: ignore[no-untyped-def]
        t = self.w.sim_time
        try:
            return fn(*args, **kw)
        finally:
            self.phases.append((name, self.w.sim_time - t))

    # -------------------------------------------------------------- motions

    def move_joint_path(self, path: Array, phase: str) -> None:
        traj = retime_waypoints(path, self.cfg.limits, self.ex.dt)
        self.timed(phase, self.ex.follow, traj, phase)

    def move_line(self, path: Array, phase: str, speed: float,
                  every_tick=None) -> None:  # type: ignore[no-untyped-def]
        length = float(np.linalg.norm(self.w.kin.fk(path[-1])[:3, 3] - self.w.kin.fk(path[0])[:3, 3]))
        traj = retime_dense(path, self.cfg.limits, self.ex.dt,
                            min_duration=1.875 * length / max(speed, 1e-6))
        self.timed(phase, self.ex.follow, traj, phase, every_tick)

    def home(self) -> None:
        """Open, back out if touching anything, then plan to park (may raise)."""
        w, cfg = self.w, self.cfg
        self.timed("open", self.ex.open_gripper, None)
        q = self.ex.q()
        with w.checker.probing():
            touching = w.checker.check(q, 0.0) is not None
        if touching:
            T = w.kin.fk(q)
            T_up = T.copy()
            T_up[2, 3] = max(T[2, 3] + 0.10, cfg.lift_height)
            try:
                path = cartesian_path(None, w.kin, q, T_up, what="back out")
                self.move_line(path, "back out", cfg.lift_speed)
            except PlanningError:
                pass
        q = self.ex.q()
        if float(np.max(np.abs(q - PARK_Q))) < 1e-3:
            return
        try:
            path = plan_joint_path(w.checker, w.kin, q, PARK_Q, margin=cfg.plan_margin,
                                   time_limit=cfg.plan_time, what="return home")
        except PlanningError as err:
            # still touching an object (e.g. one left leaning on a finger): leave it be
            hit = err.collision
            if hit is not None and hit.body in w.bodies.values():
                w.checker.ignored = {hit.body}
            try:
                path = plan_joint_path(w.checker, w.kin, q, PARK_Q, margin=0.0,
                                       time_limit=cfg.plan_time, what="return home")
            finally:
                w.checker.ignored = set()
        self.move_joint_path(path, "home")

    # -------------------------------------------------------------- the cycle

    def pick(self, T_in: ArrayLike, width: float | None, expected: int | None,
             preview: PickPreview | None = None) -> PickOutcome:
        w = self.w
        if preview is not None:
            if not preview.matches(T_in, width, expected):
                preview = None
                self.notes.append("replanned: the preview was of another grasp")
            elif preview.revision != getattr(w, "revision", None):
                preview = None
                self.notes.append("replanned: the scene changed since the preview")
            elif not preview.ok:
                self.notes.append("as previewed")
                return self.outcome(held=None, placed=False, kept=False, failure="P",
                                    reason=f"refused: {preview.reason}", refused=True,
                                    expected=expected)
        try:
            T, reason = validate_grasp(w, T_in, width, expected)
        except InvalidPose as err:
            return self.outcome(held=None, placed=False, kept=False, failure="P",
                                reason=f"refused: {err}", refused=True, expected=expected)
        if reason:
            return self.outcome(held=None, placed=False, kept=False, failure="P",
                                reason=f"refused: {reason}", refused=True, expected=expected)
        if self.stop is not None and self.stop.is_set():
            return self.outcome(held=None, placed=False, kept=False, failure=None,
                                reason="emergency stop set before the motion", stopped=True,
                                expected=expected)
        try:
            if float(np.max(np.abs(self.ex.q() - PARK_Q))) > 1e-2:
                self.home()
            if preview is not None and preview.plan is not None:
                plan, self.previewed = preview.plan, True
                self.notes.append("as previewed")
            else:
                plan = plan_pick(w, T, width, expected)
        except Stopped as err:
            return self._stopped(err, None, expected)
        except (Refusal, PlanningError) as err:
            return self.outcome(held=None, placed=False, kept=False, failure="P",
                                reason=f"refused: {err}", refused=True, expected=expected)
        try:
            with self.frozen():
                return self._execute(plan, expected)
        except Stopped as err:
            held = self._pinched(plan.target)
            return self._stopped(err, held, expected, plan)
        except (RobotError, FreeGraspError) as err:
            # a plan made after the grasp failed: let go, go home, say why
            held = self._pinched(plan.target)
            with contextlib.suppress(RobotError, FreeGraspError):
                self.home()
            return self.outcome(held=held, placed=False, kept=False, failure="P",
                                reason=f"aborted after the grasp: {err}", expected=expected,
                                grasp=plan.T_grasp, depth_raise=plan.depth_raise)

    def _stopped(self, err: Exception, held: int | None, expected: int | None,
                 plan: PickPlan | None = None) -> PickOutcome:
        final = None
        if held is not None:
            final = tuple(float(v) for v in self.w.object_pose(held)[:3, 3])
        return self.outcome(held=held, placed=False, kept=held is not None, failure=None,
                            reason=str(err), stopped=True, expected=expected,
                            final_position=final,  # type: ignore[arg-type]
                            grasp=None if plan is None else plan.T_grasp,
                            depth_raise=0.0 if plan is None else plan.depth_raise)

    def _pinched(self, prefer: int | None = None) -> int | None:
        w = self.w
        bodies = {b: i for i, b in w.bodies.items()}
        pinched = [bodies[b] for b in w.gripper.contacts(bodies).pinched()]
        if prefer is not None and prefer in pinched:
            return prefer
        return pinched[0] if pinched else None

    def _execute(self, plan: PickPlan, expected: int | None) -> PickOutcome:
        w, cfg, ex = self.w, self.cfg, self.ex
        common = dict(expected=expected, grasp=plan.T_grasp, depth_raise=plan.depth_raise)
        w.gripper.open(plan.preshape)
        self.freeze()  # every object at rest static until the arm comes near
        self.move_joint_path(plan.approach, "approach")
        if self.cfg.freeze == "away":
            self.thaw()  # in the bin: every object simulated
        self.move_line(plan.descent, "descend", cfg.approach_speed)
        grip = cfg.grip_torque(plan.preshape - cfg.preshape_margin)
        self.timed("close", ex.close_gripper, cfg.close_timeout, force=grip)
        held = self._pinched(expected)
        if held is None:
            reason = (f"closed on nothing (gripper closed to {w.gripper.opening() * 1e3:.1f} mm "
                      "with no object between both fingers)")
            self.timed("open", ex.open_gripper, None)
            back = cartesian_path(None, w.kin, ex.q(), w.kin.fk(plan.descent[0]), what="retreat")
            self.move_line(back, "retreat", cfg.lift_speed)
            self.home()
            return self.outcome(held=None, placed=False, kept=False, failure="P", reason=reason,
                                **common)
        wrong = expected is not None and held != expected
        body = w.body(held)
        T_tcp_body0 = np.linalg.inv(self._tcp()) @ self._body_pose(body)

        # lift straight up, from where the arm is now
        q = ex.q()
        T_lift = w.kin.fk(q)
        T_lift[2, 3] = max(T_lift[2, 3] + cfg.min_lift, cfg.lift_height)
        lift = cartesian_path(None, w.kin, q, T_lift, what="lift")
        self.move_line(lift, "lift", cfg.lift_speed)

        if self._pinched(held) != held:  # dropped while lifting: nothing to carry
            drift = float(np.linalg.norm((np.linalg.inv(self._tcp()) @ self._body_pose(body)
                                          - T_tcp_body0)[:3, 3]))
            self.home()
            failure, reason = ("P", f"grasped object {held}, not the expected object {expected}"
                               ) if wrong else ("M", f"object {held} was lost during the lift "
                                                     f"(moved {drift * 1e3:.0f} mm in the gripper)")
            return self.outcome(held=held, placed=w.in_blue_bin(held), kept=False,
                                failure=failure, reason=reason,
                                final_position=tuple(float(v) for v in
                                                     w.object_pose(held)[:3, 3]),
                                **common)  # type: ignore[arg-type]

        # transfer with the object attached (fallback: the path checked without it); what
        # is left in the red bin is at rest and out of reach from here on
        self.freeze(keep={held})
        q = ex.q()
        T_tcp_body = np.linalg.inv(self._tcp()) @ self._body_pose(body)
        w.checker.attach(body, T_tcp_body, f"object {held}")
        path = self._previewed_transfer(plan, q, f"object {held}") if not wrong else None
        try:
            if path is None:
                q_place = place_q(w, q, hang_below_tcp(w, self._tcp(), body))
                path = plan_joint_path(w.checker, w.kin, q, q_place, margin=cfg.plan_margin,
                                       time_limit=cfg.plan_time, what="transfer")
        except PlanningError as first:
            # fall back to the arm alone (the path checked before the grasp, from here)
            w.checker.detach()
            w.checker.ignored = {body}
            try:
                path = plan_joint_path(w.checker, w.kin, q, plan.q_place, margin=0.0,
                                       time_limit=cfg.plan_time, what="transfer")
            except PlanningError as second:
                raise PlanningError(f"{first}; without the object: {second}") from second
            finally:
                w.checker.ignored = set()
        w.checker.detach()
        self.move_joint_path(path, "transfer")

        drift = float(np.linalg.norm((np.linalg.inv(self._tcp()) @ self._body_pose(body)
                                      - T_tcp_body0)[:3, 3]))
        kept = self._pinched(held) == held
        self.timed("release", ex.open_gripper, None)

        def at_rest() -> bool:
            v, _ = w.client.getBaseVelocity(body)
            return float(np.linalg.norm(v)) < 0.02

        self.timed("drop", ex.wait, cfg.release_timeout, "drop", at_rest, 0.25)
        placed = w.in_blue_bin(held)
        final = tuple(float(v) for v in w.object_pose(held)[:3, 3])
        note = ""
        try:
            self.home()
        except PlanningError as err:  # the pick is over; say why the arm is not parked
            note = f"; not parked: {err}"
        if wrong:
            failure, reason = "P", f"grasped object {held}, not the expected object {expected}"
        elif not kept:
            failure, reason = "M", (f"object {held} was lost during the motion (moved "
                                    f"{drift * 1e3:.0f} mm in the gripper)")
        elif not placed:
            failure, reason = "M", (f"object {held} was released but did not end in the blue "
                                    f"bin (at {np.round(final, 3).tolist()})")
        else:
            failure, reason = None, "ok"
        return self.outcome(held=held, placed=placed, kept=kept, failure=failure,
                            reason=reason + note, final_position=final,
                            **common)  # type: ignore[arg-type]

    def _previewed_transfer(self, plan: PickPlan, q: Array, held: str) -> Array | None:
        """The preview's transfer from ``q`` (where the lift ended), if it is still free with
        the object held (the checker has it attached); None to plan it again."""
        if not self.previewed or plan.transfer is None:
            return None
        path = np.array(plan.transfer, dtype=float)
        path[0] = q
        w = self.w
        with w.checker.probing():
            bad = w.checker.check_path(path, CHECK_STEP, self.cfg.plan_margin)
        if bad is None:
            return path
        self.notes.append(f"transfer replanned after the grasp: the previewed path is not free "
                          f"with the {held} held ({bad[1]})")
        return None

    @contextlib.contextmanager
    def frozen(self) -> Iterator[None]:
        """Within: objects at rest can be made static (:meth:`freeze`, :mod:`robots.freeze`,
        unless ``PickConfig.freeze`` is "off"), each woken when the arm touches it."""
        w = self.w
        with freezer(w.client, w.robot, w.bodies) as fz:
            self.freezer = fz if self.cfg.freeze != "off" else None
            self.ex.after_tick = fz.wake_touched
            try:
                yield
            finally:
                self.ex.after_tick = None
                self.freezer = None

    def freeze(self, keep: set[int] = frozenset()) -> None:  # type: ignore[assignment]
        if self.freezer is not None:
            self.freezer.freeze(keep)

    def thaw(self) -> None:
        if self.freezer is not None:
            self.freezer.thaw()

    def _tcp(self) -> Array:
        w = self.w
        s = w.client.getLinkState(w.robot, w.checker.tcp, computeForwardKinematics=True)
        return pybullet_pose_to_matrix(s[4], s[5])

    def _body_pose(self, body: int) -> Array:
        p, q = self.w.client.getBasePositionAndOrientation(body)
        return pybullet_pose_to_matrix(p, q)




__all__ = ["PARK_Q", "ArmRun", "PickConfig", "PickOutcome", "Refusal", "go_home", "pick_and_place"]
