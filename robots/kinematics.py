"""UR5e + 2F-85 arm kinematics with pinocchio: forward kinematics, Jacobians, inverse kinematics.

Frames: ``base`` below means the URDF root ``base_link`` (FreeGrasp puts it at the world
origin, so ``T_base_x`` is also ``T_world_x``). Joint vectors ``q`` are the six UR5e joints of
:data:`robots.assets.ARM_JOINT_NAMES` [rad]. The gripper is not part of the 6 DoF: its joints
are locked at a fixed opening (open by default), so gripper frames move rigidly with the
wrist. Translations [m], angles [rad].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from robots.analytic_ik import ur5e_ik
from robots.assets import (
    ARM_JOINT_NAMES,
    GRIPPER_OPEN,
    TCP_LINK,
    combined_urdf_string,
    gripper_joint_positions,
)
from robots.dh import T_BASE_LINK_DH0
from robots.errors import InvalidPose, RobotError, Unreachable
from scenes.transforms import check_transform, describe_pose

Array = NDArray[np.float64]

HOME_Q: Array = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
"""A compact, singularity-free configuration with the tcp pointing down in front of the
robot [rad]; the default IK seed."""

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class IkResult:
    """Outcome of :meth:`ArmKinematics.ik`.

    ``q`` is the solution (6,) [rad] when ``ok``, else the best configuration found (or None
    when no iteration ran). ``pos_err`` [m] and ``rot_err`` [rad] are the residuals of ``q``;
    ``iterations`` counts DLS steps over all seeds, ``attempts`` the seeds tried.
    """

    ok: bool
    q: Array | None
    pos_err: float
    rot_err: float
    iterations: int
    attempts: int
    message: str = ""
    solutions: tuple[Array, ...] = field(default=(), repr=False)

    def unwrap(self) -> Array:
        """The solution, or raise :class:`Unreachable` with :attr:`message`."""
        if not self.ok or self.q is None:
            raise Unreachable(self.message)
        return self.q


class ArmKinematics:
    """Pinocchio model of the UR5e with the 2F-85 locked at ``gripper_opening``.

    One instance holds one pinocchio ``Data`` buffer: not thread-safe; use one per thread.

    Args:
        urdf_xml: combined URDF text; default :func:`robots.assets.combined_urdf_string`.
        gripper_opening: ``finger_joint`` position [rad] at which the gripper is frozen
            (0 = open, 0.8 = closed).
        tcp_frame: frame that :meth:`fk`, :meth:`jacobian` and :meth:`ik` use by default.
        analytic: :meth:`ik` on the tcp tries the closed form (:meth:`ik_analytic`) first
            and falls back to the damped least squares when it has no in-limit solution.
    """

    def __init__(
        self,
        urdf_xml: str | None = None,
        gripper_opening: float = GRIPPER_OPEN,
        tcp_frame: str = TCP_LINK,
        analytic: bool = True,
    ) -> None:
        xml = combined_urdf_string() if urdf_xml is None else urdf_xml
        full = pin.buildModelFromXML(xml)
        grip = gripper_joint_positions(gripper_opening)
        q_ref = pin.neutral(full)
        lock: list[int] = []
        for jid in range(1, full.njoints):
            name = full.names[jid]
            if name in ARM_JOINT_NAMES:
                continue
            lock.append(jid)
            if name in grip:
                q_ref[full.joints[jid].idx_q] = grip[name]
        model = pin.buildReducedModel(full, lock, q_ref)
        names = tuple(model.names[j] for j in range(1, model.njoints))
        if names != ARM_JOINT_NAMES or model.nq != 6 or model.nv != 6:
            raise RobotError(f"expected the 6 UR5e joints {ARM_JOINT_NAMES}, model has {names}")
        self.model: pin.Model = model
        self.data: pin.Data = model.createData()
        self.lower: Array = np.array(model.lowerPositionLimit, dtype=float)
        self.upper: Array = np.array(model.upperPositionLimit, dtype=float)
        self.gripper_opening = float(gripper_opening)
        self.tcp_frame = tcp_frame
        self.analytic = bool(analytic)
        self._frame_ids: dict[str, int] = {}
        self._frame_id(tcp_frame)  # fail early on a bad name
        # Reach bound: distance from the shoulder to the tcp can never exceed the sum of the
        # link lengths (a loose, cheap pre-check that spares IK on hopeless poses).
        q0 = np.zeros(6)
        self._shoulder: Array = self.fk(q0, "shoulder_link")[:3, 3]
        links = sum(
            float(np.linalg.norm(model.jointPlacements[j].translation)) for j in range(2, 7)
        )
        hand = float(
            np.linalg.norm(self.fk(q0, tcp_frame)[:3, 3] - self.fk(q0, "wrist_3_link")[:3, 3])
        )
        self._reach = links + hand
        # the closed form solves for the flange (DH frame 6 = tool0); the tcp is rigid on it
        self._tool0_tcp: Array = np.linalg.inv(self.fk(q0, "tool0")) @ self.fk(q0, tcp_frame)
        self._tcp_tool0: Array = np.linalg.inv(self._tool0_tcp)
        self._dh0_base: Array = np.linalg.inv(T_BASE_LINK_DH0)

    # ------------------------------------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        """The six arm joint names, in ``q`` order."""
        return ARM_JOINT_NAMES

    @property
    def frame_names(self) -> tuple[str, ...]:
        """Every frame (links, joints) known to the model."""
        return tuple(f.name for f in self.model.frames)

    def _frame_id(self, frame: str) -> int:
        fid = self._frame_ids.get(frame)
        if fid is None:
            if not self.model.existFrame(frame):
                raise RobotError(f"unknown frame {frame!r}; e.g. 'tcp', 'tool0', 'wrist_3_link'")
            fid = self.model.getFrameId(frame)
            self._frame_ids[frame] = fid
        return fid

    def check_q(self, q: ArrayLike, name: str = "q") -> Array:
        """``q`` as a (6,) float array, or raise :class:`InvalidPose` if malformed/non-finite."""
        qa = np.asarray(q, dtype=float).reshape(-1)
        if qa.shape != (6,):
            raise InvalidPose(
                f"{name} must hold the 6 arm joint angles [rad], got shape {qa.shape}"
            )
        if not np.all(np.isfinite(qa)):
            raise InvalidPose(f"{name} contains NaN or inf: {qa.tolist()}")
        return qa

    def within_limits(self, q: ArrayLike, tol: float = 1e-9) -> bool:
        """True if every joint of ``q`` lies within its limits (± ``tol`` [rad])."""
        qa = np.asarray(q, dtype=float)
        return bool(np.all(qa >= self.lower - tol) and np.all(qa <= self.upper + tol))

    # ------------------------------------------------------------------------------------------
    def fk(self, q: ArrayLike, frame: str | None = None) -> Array:
        """``T_base_frame`` (4x4) for joint angles ``q`` [rad]; ``frame`` defaults to the tcp."""
        qa = self.check_q(q)
        fid = self._frame_id(self.tcp_frame if frame is None else frame)
        pin.forwardKinematics(self.model, self.data, qa)
        return np.array(pin.updateFramePlacement(self.model, self.data, fid).homogeneous)

    def jacobian(self, q: ArrayLike, frame: str | None = None, world_aligned: bool = True) -> Array:
        """Frame Jacobian (6x6) with rows ``[v; omega]`` (linear [m/s], angular [rad/s]).

        ``world_aligned=True`` (default): velocity of the frame origin and angular velocity,
        both in ``base`` axes (pinocchio ``LOCAL_WORLD_ALIGNED``), i.e. ``d p_base_frame / dq``
        for the top rows. ``False``: both expressed in the frame's own axes (``LOCAL``).
        """
        qa = self.check_q(q)
        fid = self._frame_id(self.tcp_frame if frame is None else frame)
        ref = pin.LOCAL_WORLD_ALIGNED if world_aligned else pin.LOCAL
        return np.array(pin.computeFrameJacobian(self.model, self.data, qa, fid, ref))

    # ------------------------------------------------------------------------------------------
    def nearest_equivalent(self, q: ArrayLike, q_ref: ArrayLike) -> Array:
        """Shift each joint of ``q`` (6,) or (n, 6) by multiples of 2 pi, staying in limits,
        to be nearest ``q_ref``."""
        qa = np.array(q, dtype=float)
        ref = np.asarray(q_ref, dtype=float)
        k = np.round((ref - qa) / _TWO_PI)
        cand = qa + k * _TWO_PI
        # If the nearest copy leaves the limits, step one turn back toward the original.
        cand = np.where(cand > self.upper, cand - _TWO_PI, cand)
        cand = np.where(cand < self.lower, cand + _TWO_PI, cand)
        ok = (cand >= self.lower) & (cand <= self.upper)
        return np.where(ok, cand, qa)

    def _solve_from(
        self,
        oMt: pin.SE3,
        q0: Array,
        fid: int,
        max_iters: int,
        pos_tol: float,
        rot_tol: float,
    ) -> tuple[bool, Array, float, float, int]:
        """Damped least squares from ``q0``; returns (ok, q, pos_err, rot_err, iterations).

        Newton step on the SE(3) log error in the frame: ``e = log6(T_cur^-1 T_target)``,
        ``J_e = Jlog6(T_target^-1 T_cur) J_local``, ``dq = J_e^T (J_e J_e^T + lambda^2 I)^-1 e``
        with ``lambda^2 = 1e-6 + 1e-3 |e|^2`` (heavier damping far away, near-Newton near the
        goal), steps capped at 0.6 rad per joint, joints clamped to their limits.
        """
        model, data = self.model, self.data
        lo, hi = self.lower, self.upper
        q = np.clip(q0, lo, hi)
        eye6 = np.eye(6)
        pos_err = rot_err = math.inf
        for it in range(max_iters + 1):
            pin.computeJointJacobians(model, data, q)  # includes forward kinematics
            iMt = pin.updateFramePlacement(model, data, fid).actInv(oMt)
            e = pin.log6(iMt).vector
            pos_err = float(np.linalg.norm(iMt.translation))
            rot_err = float(np.linalg.norm(e[3:]))
            if pos_err < pos_tol and rot_err < rot_tol:
                return True, q, pos_err, rot_err, it
            if it == max_iters:
                break
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
            Je = pin.Jlog6(iMt.inverse()) @ J
            lam2 = 1e-6 + 1e-3 * float(e @ e)
            dq = Je.T @ np.linalg.solve(Je @ Je.T + lam2 * eye6, e)
            m = float(np.abs(dq).max())
            if m > 0.6:
                dq *= 0.6 / m
            q = np.clip(q + dq, lo, hi)
        return False, q, pos_err, rot_err, max_iters

    def ik(
        self,
        T_base_target: ArrayLike,
        q_seed: ArrayLike | None = None,
        *,
        q_current: ArrayLike | None = None,
        frame: str | None = None,
        max_restarts: int = 24,
        min_solutions: int = 1,
        rng: np.random.Generator | int | None = None,
        max_iters: int = 60,
        pos_tol: float = 1e-5,
        rot_tol: float = 1e-4,
    ) -> IkResult:
        """Joint angles that put ``frame`` (default tcp) at ``T_base_target``.

        On the tcp (and ``analytic``), the closed form answers first: its in-limit solution
        nearest ``q_current`` (default ``q_seed``). Otherwise, or when it has none, seeds
        are tried in order: ``q_seed`` (default :data:`HOME_Q`), then up to
        ``max_restarts`` uniform random in-limit configurations drawn from ``rng`` (a
        Generator, or an int seed; default seed 0, so results are deterministic). Each seed
        runs damped least squares (see :meth:`_solve_from`) to ``pos_tol`` [m] and
        ``rot_tol`` [rad]. The search stops once ``min_solutions`` solutions are found (1 by
        default: the first success, which from a nearby seed is the nearby branch); each
        solution is shifted by 2 pi turns toward ``q_current`` (default ``q_seed``) and the
        one nearest ``q_current`` (Euclidean in joint space) is returned.

        Returns an :class:`IkResult`; ``ok`` is False, with a message naming the pose, when
        no seed converged. Raises :class:`InvalidPose` for a malformed/NaN target or seed.
        """
        T = check_transform(T_base_target, "T_base_target")
        seed = HOME_Q.copy() if q_seed is None else self.check_q(q_seed, "q_seed")
        ref = seed if q_current is None else self.check_q(q_current, "q_current")
        fname = self.tcp_frame if frame is None else frame
        fid = self._frame_id(fname)
        oMt = pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())

        if fname == self.tcp_frame:
            dist = float(np.linalg.norm(T[:3, 3] - self._shoulder))
            if dist > self._reach:
                return IkResult(
                    False,
                    None,
                    math.inf,
                    math.inf,
                    0,
                    0,
                    f"pose {describe_pose(T)} ({fname} in base_link) is unreachable: "
                    f"{dist:.3f} m from the shoulder, beyond the arm's {self._reach:.3f} m reach",
                )

        if fname == self.tcp_frame and self.analytic:  # the closed form first: microseconds
            closed = self.ik_analytic(T, ref, pos_tol, rot_tol)
            if closed.ok:
                return closed

        solutions: list[Array] = []
        best: tuple[float, Array, float, float] | None = None
        iters = 0
        attempts = 0
        gen: np.random.Generator | None = rng if isinstance(rng, np.random.Generator) else None
        for attempt in range(1 + max(0, max_restarts)):
            if attempt == 0:
                q0 = seed
            else:
                if gen is None:
                    gen = np.random.default_rng(0 if rng is None else rng)
                q0 = gen.uniform(self.lower, self.upper)
            attempts += 1
            ok, q, pe, re, n = self._solve_from(oMt, q0, fid, max_iters, pos_tol, rot_tol)
            iters += n
            score = pe + 0.1 * re  # [m]; 0.1 m per rad for ranking failures only
            if best is None or score < best[0]:
                best = (score, q, pe, re)
            if ok:
                solutions.append(self.nearest_equivalent(q, ref))
                if len(solutions) >= min_solutions:
                    break

        if solutions:
            dists = [float(np.linalg.norm(s - ref)) for s in solutions]
            q_best = solutions[int(np.argmin(dists))]
            pin.forwardKinematics(self.model, self.data, q_best)
            oMf = pin.updateFramePlacement(self.model, self.data, fid)
            iMt = oMf.actInv(oMt)
            pe = float(np.linalg.norm(iMt.translation))
            re = float(np.linalg.norm(pin.log3(iMt.rotation)))
            return IkResult(True, q_best, pe, re, iters, attempts, "", tuple(solutions))

        assert best is not None
        _, qb, pe, re = best
        return IkResult(
            False,
            qb,
            pe,
            re,
            iters,
            attempts,
            f"no IK solution for pose {describe_pose(T)} ({fname} in base_link) after "
            f"{attempts} seeds: best residual {pe * 1e3:.2f} mm, {math.degrees(re):.3f} deg",
        )

    def ik_analytic(self, T_base_target: ArrayLike, q_current: ArrayLike | None = None,
                    pos_tol: float = 1e-5, rot_tol: float = 1e-4) -> IkResult:
        """The tcp at ``T_base_target`` by the UR5e's closed form (:mod:`robots.analytic_ik`):
        every in-limit solution (each shifted by 2 pi turns toward ``q_current``, default
        :data:`HOME_Q`); the one nearest ``q_current`` is returned, checked with pinocchio's
        FK to ``pos_tol`` [m] and ``rot_tol`` [rad] (``solutions`` holds them all, nearest
        first). No iterations and no seeds: microseconds where :meth:`ik` takes
        a fraction of a millisecond."""
        T = check_transform(T_base_target, "T_base_target")
        ref = HOME_Q if q_current is None else self.check_q(q_current, "q_current")
        qs = ur5e_ik(self._dh0_base @ T @ self._tcp_tool0)
        if len(qs):  # every solution at its turn nearest ref
            qs = self.nearest_equivalent(qs, ref)
            qs = qs[np.all((qs >= self.lower) & (qs <= self.upper), axis=1)]
        if not len(qs):
            return IkResult(False, None, math.inf, math.inf, 0, 1,
                            f"no closed-form solution within the joint limits for pose "
                            f"{describe_pose(T)} (tcp in base_link)")
        qs = qs[np.argsort(np.linalg.norm(qs - ref, axis=1), kind="stable")]
        q = qs[0]
        pin.forwardKinematics(self.model, self.data, q)
        oMt = pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())
        iMt = pin.updateFramePlacement(self.model, self.data,
                                       self._frame_id(self.tcp_frame)).actInv(oMt)
        pe = float(np.linalg.norm(iMt.translation))
        re = float(np.linalg.norm(pin.log3(iMt.rotation)))
        if pe >= pos_tol or re >= rot_tol:  # the closed form is the DH table's, FK the URDF's
            return IkResult(False, q, pe, re, 0, 1,
                            f"the closed form misses pose {describe_pose(T)} by "
                            f"{pe * 1e3:.3f} mm, {math.degrees(re):.4f} deg")
        return IkResult(True, q, pe, re, 0, 1, "", tuple(qs))

    def ik_or_raise(
        self, T_base_target: ArrayLike, q_seed: ArrayLike | None = None, **kw: object
    ) -> Array:
        """Like :meth:`ik` but return ``q`` directly, raising :class:`Unreachable` on failure."""
        return self.ik(T_base_target, q_seed, **kw).unwrap()  # type: ignore[arg-type]
