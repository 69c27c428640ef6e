"""Closed-form inverse kinematics of the UR5e over its DH table (:mod:`robots.dh`).

A UR arm has three parallel shoulder/elbow/wrist-1 axes and a spherical-like wrist offset,
so every flange pose has up to eight solutions: shoulder left/right (theta1), wrist up/down
(theta5), elbow up/down (theta3). This follows K. P. Hawkins, "Analytic Inverse Kinematics
for the Universal Robots UR-5/UR-10 Arms" (2013), in the DH frames of :mod:`robots.dh`
(frame 0 the controller's base, frame 6 the flange). Angles are wrapped to (-pi, pi];
the caller picks the branch and the 2 pi turns (:meth:`robots.kinematics.ArmKinematics.ik`
keeps pinocchio as the reference and the joint-limit and branch logic as they are).

Poses where theta5 = 0 (wrist 1 and wrist 3 aligned) are singular: theta6 is then free and
is set to ``q6_free``. Poses out of reach give no solution.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from robots.dh import UR5E_A, UR5E_ALPHA, UR5E_D

_D1, _D4, _D5, _D6 = UR5E_D[0], UR5E_D[3], UR5E_D[4], UR5E_D[5]
_A2, _A3 = UR5E_A[1], UR5E_A[2]
_SINGULAR = 1e-9


def _wrap(a: float) -> float:
    """``a`` [rad] in [-pi, pi]."""
    return math.remainder(a, 2.0 * math.pi)


# Rigid transforms as (R, t): R a tuple of 3 row tuples, t a 3-tuple (floats: this runs
# thousands of times per plan, and numpy's per-call cost dwarfs a 3x3 product).
Rt = tuple[tuple[tuple[float, float, float], ...], tuple[float, float, float]]


_LINKS = tuple((math.cos(al), math.sin(al), a, d) for al, a, d in zip(UR5E_ALPHA, UR5E_A, UR5E_D,
                                                                    strict=True))


def _link(i: int, theta: float) -> Rt:
    """DH link ``i`` (0-based) at joint angle ``theta``: :func:`robots.dh.dh_transform`."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa, a, d = _LINKS[i]
    return (((ct, -st * ca, st * sa), (st, ct * ca, -ct * sa), (0.0, sa, ca)),
            (a * ct, a * st, d))


def _mul(x: Rt, y: Rt) -> Rt:
    (A, p), (B, q) = x, y
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    return (((a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21,
              a00 * b02 + a01 * b12 + a02 * b22),
             (a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21,
              a10 * b02 + a11 * b12 + a12 * b22),
             (a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21,
              a20 * b02 + a21 * b12 + a22 * b22)),
            (a00 * q[0] + a01 * q[1] + a02 * q[2] + p[0],
             a10 * q[0] + a11 * q[1] + a12 * q[2] + p[1],
             a20 * q[0] + a21 * q[1] + a22 * q[2] + p[2]))


def _inv(x: Rt) -> Rt:
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = x[0]
    p0, p1, p2 = x[1]
    return (((a00, a10, a20), (a01, a11, a21), (a02, a12, a22)),
            (-(a00 * p0 + a10 * p1 + a20 * p2), -(a01 * p0 + a11 * p1 + a21 * p2),
             -(a02 * p0 + a12 * p1 + a22 * p2)))


def ur5e_ik(T_dh0_dh6: NDArray[np.float64], q6_free: float = 0.0) -> NDArray[np.float64]:
    """Every joint solution (n, 6) [rad], n <= 8, for the flange pose ``T_dh0_dh6`` (4x4, DH
    base to flange, [m]); rows ordered shoulder, wrist, elbow branch. Empty (0, 6) when the
    pose is out of reach."""
    M = np.asarray(T_dh0_dh6, dtype=float).tolist()
    T: Rt = (tuple(tuple(r[:3]) for r in M[:3]), (M[0][3], M[1][3], M[2][3]))  # type: ignore[assignment]
    (R, p) = T
    p05 = (p[0] - _D6 * R[0][2], p[1] - _D6 * R[1][2])
    r = math.hypot(*p05)
    if r < abs(_D4):
        return np.zeros((0, 6))
    psi = math.atan2(p05[1], p05[0])
    phi = math.acos(max(-1.0, min(1.0, _D4 / r)))
    R60 = _inv(T)[0]
    out = []
    for t1 in (psi + phi + math.pi / 2, psi - phi + math.pi / 2):
        s1, c1 = math.sin(t1), math.cos(t1)
        c5 = (p[0] * s1 - p[1] * c1 - _D4) / _D6
        if abs(c5) > 1.0 + 1e-9:
            continue
        a5 = math.acos(max(-1.0, min(1.0, c5)))
        T10 = _inv(_link(0, t1))
        for t5 in (a5, -a5):
            s5 = math.sin(t5)
            if abs(s5) < _SINGULAR:
                t6 = q6_free
            else:
                t6 = math.atan2((-R60[1][0] * s1 + R60[1][1] * c1) / s5,
                                (R60[0][0] * s1 - R60[0][1] * c1) / s5)
            # frames 1 to 4: a planar two-link arm in frame 1's x-y plane (joints 2-4 turn
            # about parallel axes), frame 4's origin at (a2 c2 + a3 c23, a2 s2 + a3 s23, d4)
            R14, p14 = _mul(_mul(T10, T), _inv(_mul(_link(4, t5), _link(5, t6))))
            px, py = p14[0], p14[1]
            c3 = (px * px + py * py - _A2 * _A2 - _A3 * _A3) / (2.0 * _A2 * _A3)
            if abs(c3) > 1.0 + 1e-9:
                continue
            a3 = math.acos(max(-1.0, min(1.0, c3)))
            phi4 = math.atan2(R14[1][0], R14[0][0])  # theta2 + theta3 + theta4
            for t3 in (a3, -a3):
                t2 = math.atan2(py, px) - math.atan2(_A3 * math.sin(t3), _A2 + _A3 * math.cos(t3))
                out.append((_wrap(t1), _wrap(t2), _wrap(t3), _wrap(phi4 - t2 - t3), _wrap(t5),
                            _wrap(t6)))
    return np.array(out, dtype=float).reshape(-1, 6)
