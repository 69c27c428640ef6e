"""Quaternion order conversion and pose helpers, checked against PyBullet."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from robots.errors import InvalidPose
from scenes.transforms import (
    check_transform,
    matrix_to_pose,
    matrix_to_pybullet_pose,
    matrix_to_quat_wxyz,
    pose_error,
    pose_to_matrix,
    pybullet_pose_to_matrix,
    quat_wxyz_to_matrix,
    rotation_angle,
    wxyz_to_xyzw,
    xyzw_to_wxyz,
)


def _random_quats(n: int, seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_order_conversion_round_trip_and_batches() -> None:
    q = np.array([0.1, 0.2, 0.3, 0.4])
    assert np.array_equal(wxyz_to_xyzw(q), [0.2, 0.3, 0.4, 0.1])
    assert np.array_equal(xyzw_to_wxyz(wxyz_to_xyzw(q)), q)
    batch = _random_quats(5, 0)
    assert np.array_equal(xyzw_to_wxyz(wxyz_to_xyzw(batch)), batch)
    with pytest.raises(InvalidPose):
        wxyz_to_xyzw([1.0, 0.0, 0.0])


def test_quaternions_agree_with_pybullet() -> None:
    for q in _random_quats(50, 1):
        R_pb = np.array(p.getMatrixFromQuaternion(wxyz_to_xyzw(q).tolist())).reshape(3, 3)
        assert np.allclose(quat_wxyz_to_matrix(q), R_pb, atol=1e-12)
        back = matrix_to_quat_wxyz(R_pb)
        assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-9
    # Euler example: yaw of 90 deg about z.
    xyzw = p.getQuaternionFromEuler([0.0, 0.0, math.pi / 2])
    assert np.allclose(xyzw_to_wxyz(xyzw), [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])


def test_matrix_to_quat_near_pi_rotations() -> None:
    for axis in np.eye(3):
        q = np.concatenate([[math.cos(math.pi / 2 - 1e-9)], axis * math.sin(math.pi / 2 - 1e-9)])
        R = quat_wxyz_to_matrix(q)
        assert np.allclose(quat_wxyz_to_matrix(matrix_to_quat_wxyz(R)), R, atol=1e-9)


def test_pose_round_trips() -> None:
    for q in _random_quats(20, 2):
        pos = np.array([0.1, -0.2, 0.3])
        T = pose_to_matrix(pos, q)
        p2, q2 = matrix_to_pose(T)
        assert np.allclose(p2, pos) and np.allclose(pose_to_matrix(p2, q2), T)
        pb_pos, pb_orn = matrix_to_pybullet_pose(T)
        assert np.allclose(pybullet_pose_to_matrix(pb_pos, pb_orn), T)


def test_rotation_angle_and_pose_error() -> None:
    a = pose_to_matrix([0, 0, 0], [1, 0, 0, 0])
    for ang in (0.0, 1e-7, 0.3, math.pi - 1e-6, math.pi):
        b = pose_to_matrix([0.3, 0.4, 0], [math.cos(ang / 2), 0, math.sin(ang / 2), 0])
        pe, re = pose_error(a, b)
        assert pe == pytest.approx(0.5)
        assert re == pytest.approx(ang, abs=1e-9)
    assert rotation_angle(np.eye(3), np.eye(3)) == 0.0


def test_check_transform_messages() -> None:
    assert check_transform(np.eye(4)).shape == (4, 4)
    bad = np.eye(4)
    bad[1, 1] = math.nan
    with pytest.raises(InvalidPose, match="NaN"):
        check_transform(bad, "T_goal")
    with pytest.raises(InvalidPose, match="T_goal must be a 4x4"):
        check_transform(np.zeros((3, 4)), "T_goal")
    with pytest.raises(InvalidPose, match="not a rigid"):
        check_transform(np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(InvalidPose):
        quat_wxyz_to_matrix([0.0, 0.0, 0.0, 0.0])
