"""The UR5e's closed-form IK against the official DH forward kinematics and pinocchio."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robots.analytic_ik import ur5e_ik
from robots.dh import ur5e_dh_fk
from robots.kinematics import HOME_Q, ArmKinematics
from robots.tools.bench_ik import sample_reachable


def _turns(a: np.ndarray, b: np.ndarray) -> float:
    """Largest joint difference [rad] modulo whole turns."""
    return float(np.abs(np.angle(np.exp(1j * (a - b)))).max())


def test_every_solution_reaches_the_pose_and_the_original_is_among_them() -> None:
    rng = np.random.default_rng(11)
    counts = []
    for _ in range(300):
        q = rng.uniform(-math.pi, math.pi, 6)
        T = ur5e_dh_fk(q)
        sols = ur5e_ik(T)
        counts.append(len(sols))
        assert sols.shape[1] == 6 and 0 < len(sols) <= 8
        for s in sols:  # the DH table's own FK, an independent source
            np.testing.assert_allclose(ur5e_dh_fk(s), T, atol=1e-9)
        assert min(_turns(s, q) for s in sols) < 1e-8
    assert max(counts) == 8  # a generic pose has all eight branches


def test_a_pose_out_of_reach_has_no_solution() -> None:
    T = np.eye(4)
    T[:3, 3] = (1.2, 0.0, 0.2)  # 1.2 m from the base: the UR5e reaches 0.85 m
    assert ur5e_ik(T).shape == (0, 6)


def test_the_tcp_pose_is_solved_nearest_the_current_joints() -> None:
    kin = ArmKinematics()
    qs, Ts = sample_reachable(kin, 50, np.random.default_rng(5))
    for q, T in zip(qs, Ts, strict=True):
        r = kin.ik_analytic(T, q_current=q)
        assert r.ok and np.abs(r.q - q).max() < 1e-6, r.message
        assert r.pos_err < 1e-6 and kin.within_limits(r.q)
        # the pinocchio DLS, started at the answer's branch, agrees
        np.testing.assert_allclose(kin.ik(T, r.q).q, r.q, atol=1e-4)
        assert all(kin.within_limits(s) for s in r.solutions)
        dists = [np.linalg.norm(s - q) for s in r.solutions]
        assert dists == sorted(dists)
    far = kin.ik_analytic(Ts[0], q_current=HOME_Q)
    assert far.ok and np.linalg.norm(far.q - HOME_Q) <= min(
        np.linalg.norm(s - HOME_Q) for s in far.solutions) + 1e-12


def test_an_unreachable_tcp_pose_says_so() -> None:
    T = np.eye(4)
    T[:3, 3] = (1.5, 0.0, 0.3)
    r = ArmKinematics().ik_analytic(T)
    assert not r.ok and r.q is None and "no closed-form solution" in r.message
    with pytest.raises(Exception, match="no closed-form solution"):
        r.unwrap()
