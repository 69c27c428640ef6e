"""Rigid-transform and quaternion helpers.

Conventions: quaternions are **wxyz** (scalar first) everywhere in FreeGrasp. PyBullet uses
**xyzw**; convert only with :func:`wxyz_to_xyzw` / :func:`xyzw_to_wxyz` at the PyBullet
boundary. Poses are 4x4 homogeneous matrices ``T_a_b`` mapping points from frame ``b`` into
frame ``a`` (``p_a = T_a_b @ p_b``); translations in [m], angles in [rad].
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scenes.errors import InvalidPose

Array = NDArray[np.float64]


def wxyz_to_xyzw(q_wxyz: ArrayLike) -> Array:
    """Reorder a quaternion (or an (..., 4) array of them) from wxyz to PyBullet's xyzw."""
    q = np.asarray(q_wxyz, dtype=float)
    if q.shape[-1] != 4:
        raise InvalidPose(f"a quaternion has 4 components, got shape {q.shape}")
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def xyzw_to_wxyz(q_xyzw: ArrayLike) -> Array:
    """Reorder a quaternion (or an (..., 4) array of them) from PyBullet's xyzw to wxyz."""
    q = np.asarray(q_xyzw, dtype=float)
    if q.shape[-1] != 4:
        raise InvalidPose(f"a quaternion has 4 components, got shape {q.shape}")
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def quat_wxyz_to_matrix(q_wxyz: ArrayLike) -> Array:
    """3x3 rotation matrix of a (not necessarily unit) wxyz quaternion."""
    q = np.asarray(q_wxyz, dtype=float).reshape(4)
    n = float(np.linalg.norm(q))
    if not np.isfinite(n) or n < 1e-12:
        raise InvalidPose(f"quaternion {q.tolist()} (wxyz) is zero or not finite")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat_wxyz(R: ArrayLike) -> Array:
    """Unit wxyz quaternion (w >= 0) of a 3x3 rotation matrix (Shepperd's method)."""
    m = np.asarray(R, dtype=float).reshape(3, 3)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    qa = np.asarray(q)
    qa /= np.linalg.norm(qa)
    return -qa if qa[0] < 0 else qa


def pose_to_matrix(position: ArrayLike, quat_wxyz: ArrayLike) -> Array:
    """4x4 ``T`` from a position [m] and a wxyz quaternion."""
    T = np.eye(4)
    T[:3, :3] = quat_wxyz_to_matrix(quat_wxyz)
    T[:3, 3] = np.asarray(position, dtype=float).reshape(3)
    return T


def matrix_to_pose(T: ArrayLike) -> tuple[Array, Array]:
    """(position [m], wxyz quaternion) of a 4x4 transform."""
    M = np.asarray(T, dtype=float).reshape(4, 4)
    return M[:3, 3].copy(), matrix_to_quat_wxyz(M[:3, :3])


def pybullet_pose_to_matrix(position: Sequence[float], quat_xyzw: Sequence[float]) -> Array:
    """4x4 ``T`` from a PyBullet (position, xyzw quaternion) pair."""
    return pose_to_matrix(position, xyzw_to_wxyz(quat_xyzw))


def matrix_to_pybullet_pose(T: ArrayLike) -> tuple[list[float], list[float]]:
    """PyBullet (position, xyzw quaternion) lists of a 4x4 transform."""
    p, q = matrix_to_pose(T)
    return p.tolist(), wxyz_to_xyzw(q).tolist()


def rot_x(a: float) -> Array:
    """4x4 rotation by ``a`` [rad] about x."""
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def rot_z(a: float) -> Array:
    """4x4 rotation by ``a`` [rad] about z."""
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def translation(x: float, y: float, z: float) -> Array:
    """4x4 pure translation [m]."""
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def rotation_angle(R_a: ArrayLike, R_b: ArrayLike) -> float:
    """Angle [rad] of the relative rotation ``R_a^T R_b`` (numerically safe near 0 and pi)."""
    Ra = np.asarray(R_a, dtype=float)[:3, :3]
    Rb = np.asarray(R_b, dtype=float)[:3, :3]
    R = Ra.T @ Rb
    # atan2 of (|vee(R - R^T)| / 2, (tr - 1) / 2) is accurate at both ends, unlike arccos.
    s = 0.5 * np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    c = 0.5 * (np.trace(R) - 1.0)
    return float(np.arctan2(s, c))


def pose_error(T_a: ArrayLike, T_b: ArrayLike) -> tuple[float, float]:
    """(position error [m], orientation error [rad]) between two 4x4 poses in the same frame."""
    A = np.asarray(T_a, dtype=float)
    B = np.asarray(T_b, dtype=float)
    return float(np.linalg.norm(A[:3, 3] - B[:3, 3])), rotation_angle(A, B)


def check_transform(T: ArrayLike, name: str = "T", tol: float = 1e-6) -> Array:
    """Return ``T`` as a float 4x4 array or raise :class:`InvalidPose` naming what is wrong.

    Checks shape, finiteness, an orthonormal right-handed rotation (within ``tol``) and the
    bottom row ``[0, 0, 0, 1]``.
    """
    M = np.asarray(T, dtype=float)
    if M.shape != (4, 4):
        raise InvalidPose(f"{name} must be a 4x4 homogeneous transform, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise InvalidPose(f"{name} contains NaN or inf: {np.array2string(M, precision=4)}")
    R = M[:3, :3]
    if (
        np.abs(R.T @ R - np.eye(3)).max() > tol
        or np.linalg.det(R) < 0
        or np.abs(M[3] - [0, 0, 0, 1]).max() > tol
    ):
        raise InvalidPose(
            f"{name} is not a rigid transform (rotation not orthonormal/right-handed or bottom "
            f"row not [0 0 0 1]): {np.array2string(M, precision=4)}"
        )
    return M


def describe_pose(T: ArrayLike) -> str:
    """Short human-readable pose: ``xyz=[...] m, wxyz=[...]``, for error messages."""
    M = np.asarray(T, dtype=float)
    try:
        p, q = matrix_to_pose(M)
    except Exception:  # malformed input: show the raw numbers instead
        return np.array2string(M, precision=4)
    return f"xyz=[{p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}] m, wxyz=[{q[0]:.4f}, {q[1]:.4f}, {q[2]:.4f}, {q[3]:.4f}]"
