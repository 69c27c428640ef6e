"""The checks and plans of a pick, made before the arm moves: pure geometry on the cell's
kinematics and collision checker (nothing is stepped or executed here).

:func:`validate_grasp` refuses malformed or unsafe grasps with a reason; :func:`plan_pick`
raises the grasp above the floor if needed, chooses between the two symmetric grasps,
and plans the pre-grasp, the straight descent, the lift and the transfer, all
collision-checked (a :class:`Refusal` or :class:`robots.planning.PlanningError` names
what was in the way). :mod:`robots.pick` executes the plan.

Frames: world = robot base [m]; grasps are ``T_world_tcp`` (z = approach, x = closing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robots.assets import gripper_joint_positions
from robots.cell import PickCell
from robots.errors import InvalidPose, RobotError
from robots.gripper_geometry import pad_corners
from robots.kinematics import HOME_Q
from robots.pick_config import PARK_Q, PickConfig
from robots.planning import PlanningError, cartesian_path, plan_joint_path
from scenes.bullet import pybullet
from scenes.transforms import check_transform, describe_pose, rot_z

Array = NDArray[np.float64]

__all__ = ["PARK_Q", "InvalidPose", "PickConfig", "PickPlan", "Refusal",
           "hang_below_tcp", "nearest_object", "place_point", "place_q", "plan_pick", "set_gripper",
           "validate_grasp"]


class Refusal(RobotError):
    """A pick refused before any motion (the message is the reason). ``phase`` names the
    part of the motion that failed ("grasp", "pre-grasp", "approach", "descend", "lift",
    "transfer"), ``where`` the world point [m] where it failed (None: nowhere in
    particular), ``partial`` the (phase, joint path (N, 6) [rad]) planned before it."""

    def __init__(self, message: str, phase: str = "", where: ArrayLike | None = None,
                 partial: tuple[tuple[str, Array], ...] = ()) -> None:
        super().__init__(message)
        self.phase = phase
        self.where = None if where is None else np.asarray(where, dtype=float).reshape(3)
        self.partial = partial


@dataclass
class PickPlan:
    """A checked pick, before motion: the grasp ``T_grasp`` (after the pi flip and the
    ``depth_raise`` [m]), the pre-shape opening [m], and the joint paths (N, 6) [rad] of
    each phase: ``approach`` (park -> pre-grasp ``q_pre``, joint space), ``descent`` and
    ``lift`` (Cartesian lines), ``transfer`` (lift end -> ``q_place`` above the blue bin,
    checked with the object left out: the executor checks it again with the object held).
    ``target``: the instance the grasp is for."""

    T_grasp: Array
    depth_raise: float
    preshape: float
    q_pre: Array
    approach: Array
    descent: Array
    lift: Array
    q_place: Array
    target: int | None
    transfer: Array | None = None

    @property
    def phases(self) -> tuple[tuple[str, Array], ...]:
        """(name, joint path) in the order they run."""
        out = [("approach", self.approach), ("descend", self.descent), ("lift", self.lift)]
        if self.transfer is not None:
            out.append(("transfer", self.transfer))
        return tuple(out)


def validate_grasp(w: PickCell, T_in: ArrayLike, width: float | None,
              expected: int | None) -> tuple[Array, str]:
    """The grasp as a checked 4x4 and an empty string, or a reason to refuse."""
    T = check_transform(T_in, "T_world_tcp")
    cfg = w.config
    if width is not None:
        try:
            wf = float(width)
        except (TypeError, ValueError):
            return T, f"width must be a number [m], got {width!r}"
        if not math.isfinite(wf) or wf < 0:
            return T, f"width must be finite and >= 0 [m], got {width!r}"
        if wf > w.gripper.max_width:
            return T, (f"width {wf * 1e3:.0f} mm exceeds the 2F-85's "
                       f"{w.gripper.max_width * 1e3:.0f} mm opening")
    if expected is not None and expected not in w.object_ids():
        return T, f"expected object {expected} is not in the world {list(w.object_ids())}"
    tilt = math.degrees(math.acos(float(np.clip(-T[2, 2], -1.0, 1.0))))
    if tilt > cfg.max_tilt_deg:
        return T, (f"approach {tilt:.0f} deg from straight down exceeds "
                   f"{cfg.max_tilt_deg:.0f} deg (grasp {describe_pose(T)})")
    b = w.workcell.red_bin
    p = T[:3, 3]
    if not b.contains_xy(p, cfg.bin_margin):
        return T, (f"grasp point ({p[0]:.3f}, {p[1]:.3f}) m is outside the red bin's footprint "
                   f"(x {b.centre[0] - b.inner_x / 2:.2f}..{b.centre[0] + b.inner_x / 2:.2f}, "
                   f"y {b.centre[1] - b.inner_y / 2:.2f}..{b.centre[1] + b.inner_y / 2:.2f} m)")
    if not (b.floor_z - 0.01 <= p[2] <= b.floor_z + b.wall_height + 0.3):
        return T, f"grasp height {p[2]:.3f} m is not within the red bin"
    return T, ""


def plan_pick(w: PickCell, T: Array, width: float | None, expected: int | None) -> PickPlan:
    """Every check and plan that can be made before moving (raises Refusal / PlanningError)."""
    cfg, kin, chk = w.config, w.kin, w.checker
    # depth: closed pads above the floor
    floor = w.workcell.red_bin.floor_z + cfg.floor_clearance
    corners = pad_corners(None if width is None else max(float(width) - 0.005, 0.0))
    low = float(np.min((corners @ T[:3, :3].T)[:, 2] + T[2, 3]))
    raise_by = 0.0
    if low < floor:
        raise_by = (floor - low) / max(-T[2, 2], 1e-6)
        T = T.copy()
        T[:3, 3] -= raise_by * T[:3, 2]
    target = expected if expected is not None else nearest_object(w, T[:3, 3])
    preshape = (w.gripper.max_width if width is None
                else min(w.gripper.max_width, float(width) + cfg.preshape_margin))

    # both symmetric grasps; keep the one whose pre-grasp is nearest the ready pose
    candidates = []
    for flip in (0.0, math.pi):
        Tg = T @ rot_z(flip)
        T_pre = Tg.copy()
        T_pre[:3, 3] -= cfg.pregrasp_distance * Tg[:3, 2]
        res = kin.ik(T_pre, HOME_Q, q_current=HOME_Q, max_restarts=6, min_solutions=1)
        if res.ok and res.q is not None:
            candidates.append((float(np.abs(res.q - HOME_Q).sum()), flip, Tg, res.q))
    if not candidates:
        T_pre = T.copy()
        T_pre[:3, 3] -= cfg.pregrasp_distance * T[:3, 2]
        raise Refusal(f"the pre-grasp pose {cfg.pregrasp_distance * 100:.0f} cm back along the "
                      f"approach of grasp {describe_pose(T)} is unreachable", "pre-grasp",
                      T_pre[:3, 3])
    candidates.sort(key=lambda c: c[0])
    body = w.bodies.get(target) if target is not None else None
    saved = w.gripper.angle()
    failures: list[Refusal] = []
    try:
        set_gripper(w, w.gripper.angle_for_width(preshape))
        for _, _, Tg, q_pre in candidates:
            partial: list[tuple[str, Array]] = []
            phase = "pre-grasp"
            try:
                chk.ignored, chk.finger_ignored = set(), set()
                with chk.probing():
                    hit = chk.check(q_pre, cfg.plan_margin)
                if hit is not None:
                    raise PlanningError(f"the pre-grasp configuration collides: {hit}", hit,
                                        kin.fk(q_pre)[:3, 3])
                phase = "descend"
                chk.finger_ignored = {body} if body is not None else set()
                descent = cartesian_path(chk, kin, q_pre, Tg, margin=cfg.approach_margin,
                                         what="approach")
                partial.append(("descend", descent))
                phase = "lift"
                T_lift = Tg.copy()
                T_lift[2, 3] = max(Tg[2, 3] + cfg.min_lift, cfg.lift_height)
                lift = cartesian_path(chk, kin, descent[-1], T_lift, margin=0.0, what="lift")
                partial.append(("lift", lift))
                phase = "transfer"
                chk.finger_ignored = set()
                if body is not None:
                    chk.ignored = {body}
                q_place = place_q(w, lift[-1], hang_below_tcp(w, Tg, body))
                transfer = plan_joint_path(chk, kin, lift[-1], q_place, margin=cfg.plan_margin,
                                           time_limit=cfg.plan_time, what="transfer")
                partial.append(("transfer", transfer))
                phase = "approach"
                chk.ignored = set()
                approach = plan_joint_path(chk, kin, PARK_Q, q_pre, margin=cfg.plan_margin,
                                           time_limit=cfg.plan_time, what="move to pre-grasp")
                return PickPlan(Tg, raise_by, preshape, q_pre, approach, descent, lift, q_place,
                                target, transfer)
            except PlanningError as err:
                last = partial[-1][1][-1] if partial else q_pre  # where planning stopped
                where = err.where if err.where is not None else kin.fk(last)[:3, 3]
                failures.append(Refusal(str(err), phase, where, tuple(partial)))
    finally:
        set_gripper(w, saved)
        chk.ignored, chk.finger_ignored = set(), set()
    raise failures[0]


def set_gripper(w: PickCell, angle: float) -> None:
    for name, q in gripper_joint_positions(angle).items():
        w.client.resetJointState(w.robot, w.gripper.joint_index[name], q, 0.0)
    w.gripper.command(angle)


def nearest_object(w: PickCell, p: Array, within: float = 0.03) -> int | None:
    """The object closest to world point ``p`` (within ``within`` [m]), by closest points."""
    best, best_d = None, within
    probe_shape = w.client.createCollisionShape(pybullet.GEOM_SPHERE, radius=1e-3)
    probe = w.client.createMultiBody(0, probe_shape, basePosition=p.tolist())
    w.client.setCollisionFilterGroupMask(probe, -1, 0, 0)
    try:
        for i, b in w.bodies.items():
            pts = w.client.getClosestPoints(probe, b, within)
            if pts:
                d = min(float(x[8]) for x in pts)
                if d < best_d:
                    best, best_d = i, d
    finally:
        w.client.removeBody(probe)
    return best


def hang_below_tcp(w: PickCell, T_world_tcp: Array, body: int | None) -> float:
    """How far [m] the object ``body`` reaches below the tcp at ``T_world_tcp`` (0: none)."""
    if body is None:
        return 0.0
    lo = w.client.getAABB(body, -1)[0]
    return max(0.0, float(T_world_tcp[2, 3]) - float(lo[2]))


PLACE_SPOTS = ((0.0, 0.0), (-0.3, -0.3), (-0.3, 0.3), (0.3, -0.3), (0.3, 0.3))
"""Where picks are dropped, as fractions of the blue bin's inner extents from its centre:
the centre first (:func:`place_point`)."""
PLACE_SPOT_HALF = 0.03
"""Half side [m] of the square under a drop spot whose placed objects count against it."""
PLACE_PILE = 0.03
"""How much higher [m] than into an empty bin a drop at the centre may start (a low pile
of placed objects) before another spot is taken."""


def _bounds(w: PickCell, instance: int) -> tuple[Array, Array]:
    """World-frame bounds (lo (3,), hi (3,)) [m] of an object's mesh where it lies now
    (PyBullet's bounding box of a compound collision shape can be twice as wide)."""
    T = w.object_pose(instance)
    v = np.asarray(w.model(instance).mesh.vertices) @ T[:3, :3].T + T[:3, 3]
    return v.min(axis=0), v.max(axis=0)


def place_point(w: PickCell, hang: float) -> tuple[float, float, float]:
    """Where the tcp drops the next pick into the blue bin, ``(x, y, z)`` world [m], for a
    held object reaching ``hang`` [m] below the tcp: its lowest point ``place_clearance``
    above the placed objects under the spot (or the floor), and the tcp at least 6 cm
    above the bin's walls. The centre, unless what stands there would make the drop start
    more than :data:`PLACE_PILE` higher than into an empty bin (an object dropped onto a
    tall one can balance on it, above the bin); then the spot of :data:`PLACE_SPOTS`
    needing the least height."""
    cfg, b = w.config, w.workcell.blue_bin
    usual = b.floor_z + b.wall_height + 0.06

    def drop_z(top: float) -> float:
        return max(top + hang + cfg.place_clearance, usual)

    boxes = [_bounds(w, i) for i in w.object_ids() if w.in_blue_bin(i)]

    def at(fx: float, fy: float) -> tuple[float, float, float]:
        x, y = b.centre[0] + fx * b.inner_x, b.centre[1] + fy * b.inner_y
        under = [float(hi[2]) for lo, hi in boxes
                 if lo[0] < x + PLACE_SPOT_HALF and hi[0] > x - PLACE_SPOT_HALF
                 and lo[1] < y + PLACE_SPOT_HALF and hi[1] > y - PLACE_SPOT_HALF]
        return x, y, drop_z(max([b.floor_z, *under]))

    centre = at(*PLACE_SPOTS[0])
    if centre[2] <= drop_z(b.floor_z) + PLACE_PILE:
        return centre
    spots = [centre, *(at(fx, fy) for fx, fy in PLACE_SPOTS[1:])]
    return min(spots, key=lambda p: p[2])  # the first of equals: the centre


def place_q(w: PickCell, q_from: Array, hang: float) -> Array:
    """Joint angles [rad] holding the tcp at the blue bin's drop point (:func:`place_point`),
    at the current orientation, with the wrist nearest its parking angle."""
    kin = w.kin
    T = kin.fk(q_from)
    x, y, z = place_point(w, hang)
    best = None
    for flip in (0.0, math.pi):
        Tp = np.eye(4)
        Tp[:3, :3] = (T @ rot_z(flip))[:3, :3]
        Tp[:3, 3] = [x, y, z]
        seed = q_from.copy()
        seed[0] = PARK_Q[0]
        res = kin.ik(Tp, seed, q_current=PARK_Q, max_restarts=6)
        if res.ok and res.q is not None:
            cost = float(np.abs(res.q - PARK_Q).sum())
            if best is None or cost < best[0]:
                best = (cost, res.q)
    if best is None:
        raise PlanningError(f"no IK solution above the blue bin at ({x:.3f}, {y:.3f}, "
                            f"{z:.3f}) m")
    return best[1]
