"""Official UR5e Denavit-Hartenberg forward kinematics, in plain numpy.

An independent check of the URDF/pinocchio model; nothing in the control path uses it.

Standard DH (Universal Robots, "DH parameters for calculations of kinematics and dynamics"):
link i transforms as ``Rot_z(theta_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i)``, with
``theta_i = q_i`` (no offsets). Frame 0 is the UR controller's "Base" frame; frame 6 is the
tool flange ("Tool" frame of the controller with a zero TCP).

Relation to the URDF (verified in tests/robots/test_kinematics.py):
``T_base_link_dh0 = Rot_z(pi)`` (the URDF ``base_link`` is REP-103 aligned; the UR base looks
backwards) and ``T_dh6_tool0 = identity``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robots.errors import InvalidPose

UR5E_D: tuple[float, ...] = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
"""Link offsets d_i [m]."""
UR5E_A: tuple[float, ...] = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
"""Link lengths a_i [m]."""
UR5E_ALPHA: tuple[float, ...] = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
"""Link twists alpha_i [rad]."""

T_BASE_LINK_DH0: NDArray[np.float64] = np.array(
    [[-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)
"""URDF ``base_link`` to DH frame 0: a rotation by pi about z."""
T_DH6_TOOL0: NDArray[np.float64] = np.eye(4)
"""DH frame 6 to URDF ``tool0``: identity."""


def dh_transform(theta: float, d: float, a: float, alpha: float) -> NDArray[np.float64]:
    """Standard DH link transform ``Rot_z(theta) Trans_z(d) Trans_x(a) Rot_x(alpha)``."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def ur5e_dh_fk(q: ArrayLike) -> NDArray[np.float64]:
    """``T_dh0_dh6``: DH base to flange for joint angles ``q`` (6,) [rad]."""
    qa = np.asarray(q, dtype=float).reshape(-1)
    if qa.shape != (6,) or not np.all(np.isfinite(qa)):
        raise InvalidPose(f"UR5e DH FK needs 6 finite joint angles [rad], got {qa.tolist()}")
    T = np.eye(4)
    for i in range(6):
        T = T @ dh_transform(float(qa[i]), UR5E_D[i], UR5E_A[i], UR5E_ALPHA[i])
    return T


def ur5e_dh_fk_base_link_tool0(q: ArrayLike) -> NDArray[np.float64]:
    """``T_base_link_tool0`` from the DH table, in the URDF's frames."""
    return T_BASE_LINK_DH0 @ ur5e_dh_fk(q) @ T_DH6_TOOL0
