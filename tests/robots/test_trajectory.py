"""Time parameterisation: limits respected, endpoints exact, continuity, paths kept."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from robots.errors import RobotError
from robots.trajectory import (
    DEFAULT_ACCELERATION,
    DEFAULT_VELOCITY,
    UR5E_MAX_VELOCITY,
    JointLimits,
    limit_ratio,
    min_jerk,
    retime_dense,
    retime_waypoints,
    segment_duration,
)

DT = 1.0 / 240.0


def _continuity(traj, limits: JointLimits) -> None:
    """Consecutive samples differ by no more than the limits allow over one period."""
    dq = np.abs(np.diff(traj.q, axis=0))
    dqd = np.abs(np.diff(traj.qd, axis=0))
    assert np.all(dq <= limits.velocity * DT * 1.001 + 1e-12)
    assert np.all(dqd <= limits.acceleration * DT * 1.001 + 1e-12)
    # the sampled velocity is the derivative of the sampled position
    fd = np.diff(traj.q, axis=0) / np.diff(traj.t)[:, None]
    mid = 0.5 * (traj.qd[1:] + traj.qd[:-1])
    assert np.abs(fd - mid).max() < 0.01 * limits.velocity.max()


def test_defaults_are_the_stated_conservative_limits() -> None:
    lim = JointLimits()
    assert np.allclose(lim.velocity, DEFAULT_VELOCITY) and DEFAULT_VELOCITY == 1.0
    assert np.allclose(lim.acceleration, DEFAULT_ACCELERATION) and DEFAULT_ACCELERATION == 2.0
    assert math.isclose(UR5E_MAX_VELOCITY, math.radians(180))
    with pytest.raises(RobotError):
        JointLimits(np.full(6, 4.0), np.full(6, 2.0))  # above the UR5e's 180 deg/s
    with pytest.raises(RobotError):
        JointLimits(np.full(6, 1.0), np.zeros(6))


def test_min_jerk_profile_boundaries() -> None:
    s, ds, dds = min_jerk(np.array([0.0, 0.5, 1.0]))
    assert np.allclose(s, [0.0, 0.5, 1.0])
    assert np.allclose(ds[[0, 2]], 0.0) and math.isclose(ds[1], 15 / 8)
    assert np.allclose(dds, 0.0, atol=1e-12)


def test_segment_duration_binds_the_tighter_limit() -> None:
    lim = JointLimits()
    big = np.array([2.0, 0, 0, 0, 0, 0])  # velocity-bound: 15/8 * 2 / 1 = 3.75 s
    assert math.isclose(segment_duration(big, lim), 3.75)
    small = np.array([0.01, 0, 0, 0, 0, 0])  # acceleration-bound
    assert math.isclose(segment_duration(small, lim), math.sqrt(10 / math.sqrt(3) * 0.01 / 2.0))


def test_waypoints_limits_endpoints_continuity_and_segments() -> None:
    lim = JointLimits()
    wp = np.array([[0, 0, 0, 0, 0, 0], [1.0, -0.5, 0.3, 0, 0.2, -1.0],
                   [1.2, -0.4, 0.3, 0.5, 0.2, -1.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    traj = retime_waypoints(wp, lim, DT)
    assert np.array_equal(traj.q[0], wp[0]) and np.array_equal(traj.q[-1], wp[-1])
    assert np.allclose(traj.qd[[0, -1]], 0) and np.allclose(traj.qdd[[0, -1]], 0)
    v, a = limit_ratio(traj, lim)
    assert v <= 1.0 + 1e-9 and a <= 1.0 + 1e-9
    assert v > 0.9  # not needlessly slow: the long segment reaches the speed limit
    assert np.allclose(np.diff(traj.t), DT)
    _continuity(traj, lim)
    # every waypoint is reached at rest, and every sample lies on its straight segment
    for w in wp:
        k = int(np.argmin(np.linalg.norm(traj.q - w, axis=1)))
        assert np.linalg.norm(traj.q[k] - w) < 1e-9 and np.linalg.norm(traj.qd[k]) < 1e-9
    for q in traj.q:
        d = min(_dist_to_segment(q, a_, b_) for a_, b_ in itertools.pairwise(wp))
        assert d < 1e-9


def _dist_to_segment(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    s = float(np.clip((q - a) @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.linalg.norm(q - (a + s * ab)))


def test_dense_path_limits_knots_and_min_duration() -> None:
    lim = JointLimits(np.full(6, 0.8), np.full(6, 1.5))
    s = np.linspace(0, 1, 41)[:, None]
    path = np.hstack([np.sin(2 * s), s**2, -s, 0.3 * s, np.cos(s) - 1, 0 * s])
    traj = retime_dense(path, lim, DT)
    assert np.array_equal(traj.q[0], path[0]) and np.array_equal(traj.q[-1], path[-1])
    assert np.allclose(traj.qd[[0, -1]], 0)
    v, a = limit_ratio(traj, lim)
    assert v <= 1.0 + 1e-6 and a <= 1.0 + 1e-6
    _continuity(traj, lim)
    # the spline passes through every knot of the path (within sampling resolution)
    for p in path:
        assert np.linalg.norm(traj.q - p, axis=1).min() < 2e-3
    slow = retime_dense(path, lim, DT, min_duration=5.0)
    assert slow.duration >= 5.0 - 1e-9 and slow.duration < 5.0 + 2 * DT


def test_degenerate_and_bad_paths() -> None:
    one = retime_dense(np.zeros((3, 6)), JointLimits(), DT)
    assert len(one) == 1
    two = retime_dense(np.array([np.zeros(6), np.ones(6) * 0.1]), JointLimits(), DT)
    assert np.allclose(two.q[-1], 0.1)
    with pytest.raises(RobotError):
        retime_waypoints(np.full((2, 6), np.nan))
    with pytest.raises(RobotError):
        retime_waypoints(np.zeros((2, 5)))


def test_then_joins_without_repeating_the_seam() -> None:
    a = retime_waypoints(np.array([np.zeros(6), np.full(6, 0.2)]), dt=DT)
    b = retime_waypoints(np.array([np.full(6, 0.2), np.zeros(6)]), dt=DT)
    ab = a.then(b)
    assert len(ab) == len(a) + len(b) - 1
    assert np.allclose(np.diff(ab.t), DT)
    assert np.array_equal(ab.q[-1], np.zeros(6))
