"""ArmKinematics: FK against the official DH table and PyBullet, Jacobian, IK."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest

from robots.assets import (
    ARM_JOINT_NAMES,
    COUPLING_OFFSET,
    TCP_Z_IN_GRIPPER,
    combined_urdf_path,
    gripper_joint_positions,
)
from robots.dh import (
    T_BASE_LINK_DH0,
    T_DH6_TOOL0,
    ur5e_dh_fk,
    ur5e_dh_fk_base_link_tool0,
)
from robots.errors import InvalidPose, RobotError, Unreachable
from robots.kinematics import HOME_Q, ArmKinematics, IkResult
from robots.tools.bench_ik import sample_reachable
from scenes.transforms import pose_error, pybullet_pose_to_matrix, rot_z, translation

POS_TOL = 1e-3  # [m]
ROT_TOL = math.radians(0.1)  # [rad]


@pytest.fixture(scope="module")
def kin() -> ArmKinematics:
    return ArmKinematics()


def _random_q(kin: ArmKinematics, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(kin.lower, kin.upper, size=(n, 6))


# --- forward kinematics --------------------------------------------------------------------


def test_fk_matches_official_dh_table(kin: ArmKinematics) -> None:
    # The fixed transforms between the DH frames and the URDF frames ...
    assert np.allclose(T_BASE_LINK_DH0, rot_z(math.pi), atol=1e-12)
    assert np.allclose(T_DH6_TOOL0, np.eye(4))
    # ... DH frame 0 is the URDF's ROS-Industrial 'base' frame (UR controller base) ...
    assert np.allclose(kin.fk(np.zeros(6), "base"), T_BASE_LINK_DH0, atol=1e-9)
    # ... and tool0 -> tcp is the coupling + gripper offset.
    T_tool0_tcp = translation(0, 0, COUPLING_OFFSET + TCP_Z_IN_GRIPPER) @ rot_z(math.pi / 2)
    for q in _random_q(kin, 200, seed=1):
        T_dh = ur5e_dh_fk_base_link_tool0(q)
        pe, re = pose_error(kin.fk(q, "tool0"), T_dh)
        assert pe < POS_TOL and re < ROT_TOL
        pe, re = pose_error(kin.fk(q), T_dh @ T_tool0_tcp)
        assert pe < POS_TOL and re < ROT_TOL
        # In fact they agree to round-off (the URDF's 1.570796327 rad twists).
        assert pe < 1e-8 and re < 1e-8


def test_dh_rejects_bad_input() -> None:
    with pytest.raises(InvalidPose):
        ur5e_dh_fk([0.0] * 5)
    with pytest.raises(InvalidPose):
        ur5e_dh_fk([0.0, 0.0, math.nan, 0.0, 0.0, 0.0])


def test_dh_zero_configuration_is_the_ur_reference() -> None:
    # UR zero pose: arm stretched along DH -x; flange at x = a2 + a3, y = -(d4 + d6), z = d1 - d5.
    T = ur5e_dh_fk(np.zeros(6))
    assert np.allclose(T[:3, 3], [-0.425 - 0.3922, -0.1333 - 0.0996, 0.1625 - 0.0997], atol=1e-12)


@pytest.fixture(scope="module")
def bullet() -> Iterator[tuple[int, int, list[int], dict[str, int]]]:
    cid = p.connect(p.DIRECT)
    body = p.loadURDF(str(combined_urdf_path()), useFixedBase=True, physicsClientId=cid)
    joints: dict[str, int] = {}
    links: dict[str, int] = {}
    for j in range(p.getNumJoints(body, physicsClientId=cid)):
        info = p.getJointInfo(body, j, physicsClientId=cid)
        joints[info[1].decode()] = j
        links[info[12].decode()] = j
    for name, v in gripper_joint_positions(0.0).items():
        p.resetJointState(body, joints[name], v, physicsClientId=cid)
    yield cid, body, [joints[n] for n in ARM_JOINT_NAMES], links
    p.disconnect(physicsClientId=cid)


def test_fk_matches_pybullet_link_states(
    kin: ArmKinematics, bullet: tuple[int, int, list[int], dict[str, int]]
) -> None:
    cid, body, arm, links = bullet
    frames = (
        "wrist_1_link",
        "wrist_3_link",
        "tool0",
        "tcp",
        "left_inner_finger_pad",
        "right_inner_finger_pad",
    )
    for q in _random_q(kin, 50, seed=2):
        for j, v in zip(arm, q, strict=True):
            p.resetJointState(body, j, float(v), physicsClientId=cid)
        for f in frames:
            st = p.getLinkState(body, links[f], computeForwardKinematics=True, physicsClientId=cid)
            pe, re = pose_error(kin.fk(q, f), pybullet_pose_to_matrix(st[4], st[5]))
            assert pe < POS_TOL and re < ROT_TOL, (f, pe, re)
            assert pe < 1e-5, (f, pe)


def test_fk_rejects_bad_input(kin: ArmKinematics) -> None:
    with pytest.raises(InvalidPose, match="NaN"):
        kin.fk([0.0, math.nan, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(InvalidPose, match="6 arm joint"):
        kin.fk(np.zeros(7))
    with pytest.raises(RobotError, match="unknown frame"):
        kin.fk(np.zeros(6), "no_such_frame")


def test_closed_gripper_model_moves_pads_not_tcp() -> None:
    open_, closed = ArmKinematics(gripper_opening=0.0), ArmKinematics(gripper_opening=0.8)
    q = HOME_Q
    assert np.allclose(open_.fk(q), closed.fk(q))
    d_open = np.linalg.norm(
        open_.fk(q, "left_inner_finger_pad")[:3, 3] - open_.fk(q, "right_inner_finger_pad")[:3, 3]
    )
    d_closed = np.linalg.norm(
        closed.fk(q, "left_inner_finger_pad")[:3, 3] - closed.fk(q, "right_inner_finger_pad")[:3, 3]
    )
    assert d_open > 0.09 and d_closed < 0.01


# --- Jacobian ------------------------------------------------------------------------------


def _log3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (for small angles; enough for finite differences)."""
    angle = math.acos(max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0)))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    return w if angle < 1e-12 else w * angle / math.sin(angle)


@pytest.mark.parametrize("world_aligned", [True, False])
def test_jacobian_matches_central_differences(kin: ArmKinematics, world_aligned: bool) -> None:
    h = 1e-6
    for q in _random_q(kin, 20, seed=3):
        J = kin.jacobian(q, world_aligned=world_aligned)
        assert J.shape == (6, 6)
        T0 = kin.fk(q)
        Jn = np.zeros((6, 6))
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            Tp, Tm = kin.fk(q + dq), kin.fk(q - dq)
            v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)  # base axes
            w = _log3(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)  # base axes
            if not world_aligned:
                v, w = T0[:3, :3].T @ v, T0[:3, :3].T @ w
            Jn[:, i] = np.concatenate([v, w])
        assert np.allclose(J, Jn, atol=1e-6), np.abs(J - Jn).max()


# --- inverse kinematics --------------------------------------------------------------------


@pytest.fixture(scope="module")
def reachable(kin: ArmKinematics) -> tuple[np.ndarray, np.ndarray]:
    return sample_reachable(kin, 100, np.random.default_rng(4))


def _check_solution(kin: ArmKinematics, r: IkResult, T: np.ndarray) -> None:
    assert r.ok, r.message
    assert r.q is not None and kin.within_limits(r.q)
    pe, re = pose_error(kin.fk(r.q), T)
    assert pe < POS_TOL and re < ROT_TOL
    assert pe < 2e-5 and re < 2e-4  # the solver's own tolerance (1e-5 m, 1e-4 rad)
    assert r.pos_err == pytest.approx(pe, abs=1e-9)


def test_ik_round_trips_from_home(
    kin: ArmKinematics, reachable: tuple[np.ndarray, np.ndarray]
) -> None:
    _, Ts = reachable
    for T in Ts:
        _check_solution(kin, kin.ik(T), T)


def test_ik_round_trips_warm_and_stays_near_the_seed(
    kin: ArmKinematics, reachable: tuple[np.ndarray, np.ndarray]
) -> None:
    qs, Ts = reachable
    rng = np.random.default_rng(5)
    for q, T in zip(qs, Ts, strict=True):
        seed = np.clip(q + rng.normal(0.0, 0.05, 6), kin.lower, kin.upper)
        r = kin.ik(T, seed)
        _check_solution(kin, r, T)
        assert r.attempts == 1
        assert np.abs(r.q - q).max() < 0.05 * 6  # same IK branch as the sample


def test_ik_warm_start_is_fast(
    kin: ArmKinematics, reachable: tuple[np.ndarray, np.ndarray]
) -> None:
    qs, Ts = reachable
    rng = np.random.default_rng(6)
    seeds = np.clip(qs + rng.normal(0.0, 0.1, qs.shape), kin.lower, kin.upper)
    times = []
    for seed, T in zip(seeds, Ts, strict=True):
        t0 = time.perf_counter()
        kin.ik(T, seed)
        times.append(time.perf_counter() - t0)
    # Target 0.5 ms (measured ~0.13 ms); loose here so a busy CI machine does not flake.
    assert np.median(times) < 2e-3


def test_ik_returns_the_solution_nearest_the_current_configuration(kin: ArmKinematics) -> None:
    q = np.array([0.4, -1.3, 1.5, -1.8, -1.57, -0.3])
    T = kin.fk(q)
    r = kin.ik(T, q + 0.02)
    assert r.ok and np.allclose(r.q, q, atol=1e-4)
    # Wrist 3 has +-2 pi limits: asking from a current wrist near 2 pi gives q6 + 2 pi, not q6.
    current = q.copy()
    current[5] += 2 * math.pi
    r = kin.ik(T, q, q_current=current)
    assert r.ok and r.q[5] == pytest.approx(q[5] + 2 * math.pi, abs=1e-4)
    # With several solutions requested, the nearest to q_current is returned.
    r = kin.ik(T, HOME_Q, q_current=q, min_solutions=4, max_restarts=40, rng=1)
    assert r.ok and len(r.solutions) >= 1
    d = [np.linalg.norm(s - q) for s in r.solutions]
    assert np.linalg.norm(r.q - q) == pytest.approx(min(d))


def test_ik_restarts_are_deterministic(
    kin: ArmKinematics, reachable: tuple[np.ndarray, np.ndarray]
) -> None:
    _, Ts = reachable
    bad_seed = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # stretched, singular: forces restarts
    a = kin.ik(Ts[0], bad_seed, max_iters=1, rng=7)
    b = kin.ik(Ts[0], bad_seed, max_iters=1, rng=np.random.default_rng(7))
    assert a.attempts == b.attempts and (a.q is None) == (b.q is None)
    if a.q is not None and b.q is not None:
        assert np.array_equal(a.q, b.q)


def test_unreachable_pose_is_reported_with_the_pose(kin: ArmKinematics) -> None:
    T = translation(2.0, 0.0, 0.5)
    r = kin.ik(T)
    assert not r.ok
    assert "unreachable" in r.message and "2.0000" in r.message and "0.5000" in r.message
    with pytest.raises(Unreachable, match=r"xyz=\[2\.0000, 0\.0000, 0\.5000\]"):
        r.unwrap()
    with pytest.raises(Unreachable):
        kin.ik_or_raise(T)


def test_out_of_reach_inside_the_cheap_bound_fails_after_restarts(kin: ArmKinematics) -> None:
    T = translation(1.1, 0.0, 0.2)  # beyond the ~1.0 m real reach, inside the 1.19 m bound
    r = kin.ik(T, max_restarts=4)
    assert not r.ok and r.attempts == 5
    assert "no IK solution" in r.message and "1.1000" in r.message
    assert r.q is not None and r.pos_err > 0.01


def test_nan_and_malformed_poses_are_refused(kin: ArmKinematics) -> None:
    T = np.eye(4)
    T[0, 3] = math.nan
    with pytest.raises(InvalidPose, match="NaN"):
        kin.ik(T)
    with pytest.raises(InvalidPose, match="4x4"):
        kin.ik(np.eye(3))
    with pytest.raises(InvalidPose, match="not a rigid transform"):
        kin.ik(np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(InvalidPose, match="q_seed"):
        kin.ik(np.eye(4), [0.0, math.inf, 0, 0, 0, 0])
