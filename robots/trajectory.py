"""Time parameterisation of joint paths under UR5e velocity and acceleration limits.

Two hand-written schemes, both minimum-jerk (quintic, zero velocity and acceleration at the
ends), both sampled at a fixed period ``dt`` [s] (the simulation's control tick):

* :func:`retime_waypoints`: a path of straight joint-space segments (a planner's output) is
  run segment by segment, rest to rest, all joints in sync, so the executed motion stays
  exactly on the segments that were collision-checked. Segment duration
  ``T = max_j max(15/8 |dq_j| / v_j, sqrt(10 / sqrt(3) |dq_j| / a_j))``: the peak speed of a
  min-jerk profile is ``15/8 dq / T`` and its peak acceleration ``10 / sqrt(3) dq / T^2``.
* :func:`retime_dense`: a dense path (IK of a Cartesian line at small steps) is fitted
  with a cubic spline over its normalised joint-space arc length ``u``, and ``u(t)`` follows
  one min-jerk profile; the duration grows until the sampled velocities and accelerations
  respect the limits (and, optionally, until a minimum duration, e.g. from a tcp speed).

Units: joint angles [rad], velocities [rad/s], accelerations [rad/s^2], times [s]. Limits
are conservative defaults (:data:`DEFAULT_VELOCITY` 1.0 rad/s, :data:`DEFAULT_ACCELERATION`
2.0 rad/s^2); the UR5e's own maximum joint speed is 180 deg/s (:data:`UR5E_MAX_VELOCITY`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

from robots.errors import RobotError

Array = NDArray[np.float64]

UR5E_MAX_VELOCITY = math.pi
"""UR5e data-sheet maximum speed of every joint [rad/s] (180 deg/s)."""
DEFAULT_VELOCITY = 1.0
"""Default joint speed limit [rad/s] (conservative, about a third of the UR5e maximum)."""
DEFAULT_ACCELERATION = 2.0
"""Default joint acceleration limit [rad/s^2]."""

_PEAK_V = 15.0 / 8.0  # peak of ds/dtau for s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5
_PEAK_A = 10.0 / math.sqrt(3.0)  # peak of |d2s/dtau2|


@dataclass(frozen=True)
class JointLimits:
    """Per-joint speed [rad/s] and acceleration [rad/s^2] limits, (6,) each."""

    velocity: Array = field(default_factory=lambda: np.full(6, DEFAULT_VELOCITY))
    acceleration: Array = field(default_factory=lambda: np.full(6, DEFAULT_ACCELERATION))

    def __post_init__(self) -> None:
        v = np.asarray(self.velocity, dtype=float).reshape(-1)
        a = np.asarray(self.acceleration, dtype=float).reshape(-1)
        if v.shape != a.shape or not (np.all(v > 0) and np.all(a > 0)):
            raise RobotError(f"joint limits must be positive and of equal length, got {v}, {a}")
        if np.any(v > UR5E_MAX_VELOCITY + 1e-9):
            raise RobotError(f"joint speed limits {v} exceed the UR5e's {UR5E_MAX_VELOCITY:.3f} rad/s")
        object.__setattr__(self, "velocity", v)
        object.__setattr__(self, "acceleration", a)


@dataclass(frozen=True)
class Trajectory:
    """Joint trajectory sampled every ``dt`` [s]: ``t`` (K,) [s] from 0, ``q``, ``qd``, ``qdd``
    (K, n) [rad], [rad/s], [rad/s^2]. The last sample is exactly the path's end."""

    t: Array
    q: Array
    qd: Array
    qdd: Array
    dt: float

    @property
    def duration(self) -> float:
        """Time [s] of the last sample."""
        return float(self.t[-1])

    def __len__(self) -> int:
        return len(self.t)

    def then(self, other: Trajectory) -> Trajectory:
        """This trajectory followed by ``other`` (its first sample is dropped when it repeats
        this one's last position)."""
        if abs(other.dt - self.dt) > 1e-12:
            raise RobotError("cannot join trajectories of different sample periods")
        start = 1 if np.allclose(other.q[0], self.q[-1], atol=1e-9) else 0
        t = np.concatenate([self.t, self.t[-1] + self.dt * (1 - start) + other.t[start:]])
        return Trajectory(t, np.vstack([self.q, other.q[start:]]),
                          np.vstack([self.qd, other.qd[start:]]),
                          np.vstack([self.qdd, other.qdd[start:]]), self.dt)


def min_jerk(tau: ArrayLike) -> tuple[Array, Array, Array]:
    """Minimum-jerk profile ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` on ``tau`` in [0, 1]
    and its first two derivatives with respect to ``tau``."""
    x = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    x2 = x * x
    s = x2 * x * (10.0 - 15.0 * x + 6.0 * x2)
    ds = 30.0 * x2 * (1.0 - x) ** 2
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds


def segment_duration(dq: ArrayLike, limits: JointLimits) -> float:
    """Shortest duration [s] of a synchronised min-jerk move by ``dq`` [rad] within ``limits``."""
    d = np.abs(np.asarray(dq, dtype=float))
    t_v = _PEAK_V * d / limits.velocity
    t_a = np.sqrt(_PEAK_A * d / limits.acceleration)
    return float(max(np.max(t_v), np.max(t_a), 0.0))


def _check_path(path: ArrayLike, limits: JointLimits, dt: float) -> Array:
    P = np.asarray(path, dtype=float)
    if P.ndim != 2 or len(P) < 1 or P.shape[1] != len(limits.velocity):
        raise RobotError(f"a joint path is (N, {len(limits.velocity)}) [rad], got shape {P.shape}")
    if not np.all(np.isfinite(P)):
        raise RobotError("joint path contains NaN or inf")
    if not (dt > 0 and math.isfinite(dt)):
        raise RobotError(f"sample period must be > 0, got {dt}")
    return P


def _samples(T: float, dt: float) -> Array:
    """Times 0, dt, ... with the final sample exactly at ``T`` (at least two samples)."""
    n = max(1, math.ceil(T / dt - 1e-9))
    return np.append(np.arange(n) * dt, T) if n * dt > T + 1e-12 else np.arange(n + 1) * dt


def retime_waypoints(waypoints: ArrayLike, limits: JointLimits | None = None,
                     dt: float = 1.0 / 240.0, min_segment: float = 0.0) -> Trajectory:
    """Rest-to-rest min-jerk motion along each straight segment of ``waypoints`` (N, n) [rad].

    Each segment takes :func:`segment_duration` (at least ``min_segment`` [s]), rounded up to
    whole ``dt``; the samples lie on the segments, which are what a planner checked.
    """
    limits = limits or JointLimits()
    P = _check_path(waypoints, limits, dt)
    ts, qs, qds, qdds = [np.zeros(1)], [P[:1]], [np.zeros((1, P.shape[1]))], [np.zeros((1, P.shape[1]))]
    t0 = 0.0
    for a, b in itertools.pairwise(P):
        dq = b - a
        if not np.any(np.abs(dq) > 1e-12):
            continue
        T = max(segment_duration(dq, limits), min_segment, dt)
        T = math.ceil(T / dt - 1e-9) * dt
        t = np.arange(1, round(T / dt) + 1) * dt
        s, ds, dds = min_jerk(t / T)
        qs.append(a + s[:, None] * dq)
        qds.append((ds / T)[:, None] * dq)
        qdds.append((dds / T**2)[:, None] * dq)
        ts.append(t0 + t)
        t0 += T
    q = np.vstack(qs)
    q[-1] = P[-1]
    return Trajectory(np.concatenate(ts), q, np.vstack(qds), np.vstack(qdds), dt)


def retime_dense(path: ArrayLike, limits: JointLimits | None = None, dt: float = 1.0 / 240.0,
                 min_duration: float = 0.0) -> Trajectory:
    """One min-jerk sweep along a dense path (N, n) [rad] through a cubic spline of its points.

    The spline is parameterised by normalised joint-space arc length; its knots are the path
    points, so it passes through every one of them. The duration starts from the spline's
    steepest slope and grows until every sampled speed and acceleration is within ``limits``
    (1e-6 relative slack), and is at least ``min_duration`` [s].
    """
    limits = limits or JointLimits()
    P = _check_path(path, limits, dt)
    steps = np.linalg.norm(np.diff(P, axis=0), axis=1)
    keep = np.concatenate([[True], steps > 1e-12])
    P = P[keep]
    if len(P) < 2:
        return Trajectory(np.zeros(1), P[:1].copy(), np.zeros((1, P.shape[1])),
                          np.zeros((1, P.shape[1])), dt)
    u = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    u /= u[-1]
    if len(P) == 2:
        return retime_waypoints(P, limits, dt, min_segment=min_duration)
    spline = CubicSpline(u, P, axis=0, bc_type="natural")
    d1, d2 = spline.derivative(1), spline.derivative(2)
    fine = np.linspace(0.0, 1.0, max(200, 8 * len(P)))
    slope = np.abs(d1(fine)).max(axis=0)
    T = max(float(np.max(_PEAK_V * slope / limits.velocity)), min_duration, dt)
    for _ in range(8):
        T = math.ceil(T / dt - 1e-9) * dt
        t = _samples(T, dt)
        s, ds, dds = min_jerk(t / T)
        g1, g2 = d1(s), d2(s)
        qd = g1 * (ds / T)[:, None]
        qdd = g2 * (ds / T)[:, None] ** 2 + g1 * (dds / T**2)[:, None]
        ratio = max(float(np.max(np.abs(qd) / limits.velocity)),
                    math.sqrt(float(np.max(np.abs(qdd) / limits.acceleration))))
        if ratio <= 1.0 + 1e-6:
            break
        T *= ratio * 1.01
    q = spline(s)
    q[0], q[-1] = P[0], P[-1]
    return Trajectory(t, q, qd, qdd, dt)


def limit_ratio(traj: Trajectory, limits: JointLimits) -> tuple[float, float]:
    """Largest |qd| / v_max and |qdd| / a_max over the samples (<= 1 means within limits)."""
    return (float(np.max(np.abs(traj.qd) / limits.velocity)),
            float(np.max(np.abs(traj.qdd) / limits.acceleration)))
