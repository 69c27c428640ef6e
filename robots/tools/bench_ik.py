"""IK benchmark: our pinocchio DLS solver and the UR5e's closed form against PyBullet's
``calculateInverseKinematics``.

``bench_ik`` samples reachable tcp poses as the FK of random in-limit configurations whose
tcp is above the table (z > 5 cm) and points roughly down (tcp z axis within 60 deg of -z),
with the elbow and wrist above the table too. Each pose is solved by every solver from the
same seed (the closed form takes the solution nearest it), in two scenarios:

* ``warm``: seed = the sampled configuration + N(0, 0.1 rad) per joint (a robot already
  near the goal, e.g. along a trajectory);
* ``cold``: seed = :data:`robots.kinematics.HOME_Q` (tcp down in front of the robot).

Both solvers' answers are scored with our FK (pinocchio): a solve succeeds when the tcp is
within 1 mm and 0.1 deg of the target and the joints are within limits. Times are wall-clock
per solve (``time.perf_counter``), one thread, including PyBullet's joint resets to the seed.

PyBullet settings, the best of those tried on 200 poses: default DLS solver,
``maxNumIterations=100``, ``residualThreshold=1e-7``, no null-space arguments, and the call
repeated from its own answer (up to 20 calls) until PyBullet's FK puts the tcp within a tenth
of the tolerance. Tried and worse: null-space limits/ranges/rest poses (91 % warm / 2 % cold
success, 8x slower), a single call with 100 iterations (65 % warm: its residual threshold
checks position only and convergence is linear), one call with 1000 iterations (similar
success, 2x slower); the SDLS solver (``solver=1``) crashed the process.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robots.assets import ARM_JOINT_NAMES, TCP_LINK, combined_urdf_path, gripper_joint_positions
from robots.kinematics import HOME_Q, ArmKinematics
from scenes.transforms import matrix_to_pybullet_pose, pose_error, pybullet_pose_to_matrix

Array = NDArray[np.float64]

POS_TOL = 1e-3  # [m]
ROT_TOL = math.radians(0.1)  # [rad]
WARM_NOISE = 0.1  # [rad], std of the warm-start perturbation
MIN_TCP_Z = 0.05  # [m]
MAX_TILT = math.radians(60.0)  # [rad] between the tcp z axis and world -z
SOLVERS = ("ours", "analytic", "pybullet")
"""``ours``: pinocchio DLS from the seed (``ArmKinematics(analytic=False)``); ``analytic``:
the closed form
(:meth:`robots.kinematics.ArmKinematics.ik_analytic`, the solution nearest the seed);
``pybullet``: ``calculateInverseKinematics``."""


def sample_reachable(kin: ArmKinematics, n: int, rng: np.random.Generator) -> tuple[Array, Array]:
    """``n`` configurations (n, 6) [rad] and their tcp poses ``T_base_tcp`` (n, 4, 4)."""
    qs: list[Array] = []
    Ts: list[Array] = []
    cos_tilt = math.cos(MAX_TILT)
    while len(qs) < n:
        q = rng.uniform(kin.lower, kin.upper)
        T = kin.fk(q)
        if T[2, 3] < MIN_TCP_Z or -T[2, 2] < cos_tilt:
            continue
        if any(kin.fk(q, f)[2, 3] < 0.0 for f in ("forearm_link", "wrist_1_link", "wrist_2_link")):
            continue
        qs.append(q)
        Ts.append(T)
    return np.array(qs), np.array(Ts)


class PyBulletIk:
    """PyBullet's IK on the combined URDF, in its own DIRECT client (call :meth:`close`)."""

    def __init__(self, max_iters: int = 100, residual: float = 1e-7, outer: int = 20) -> None:
        from scenes.bullet import pybullet as p
        from scenes.bullet import quiet_c_stdout

        self.p = p
        with quiet_c_stdout():
            self.cid = p.connect(p.DIRECT)
        self.body = p.loadURDF(
            str(combined_urdf_path()), useFixedBase=True, physicsClientId=self.cid
        )
        self.max_iters = max_iters
        self.residual = residual
        self.outer = outer
        names = {}
        self.movable: list[int] = []
        for j in range(p.getNumJoints(self.body, physicsClientId=self.cid)):
            info = p.getJointInfo(self.body, j, physicsClientId=self.cid)
            names[info[1].decode()] = j
            if info[12].decode() == TCP_LINK:
                self.tcp = j
            if info[2] != p.JOINT_FIXED:
                self.movable.append(j)
        self.arm = [names[n] for n in ARM_JOINT_NAMES]
        self.arm_dof = [self.movable.index(j) for j in self.arm]  # positions in the IK output
        grip = gripper_joint_positions(0.0)
        self.grip = {names[n]: v for n, v in grip.items()}
        for j, v in self.grip.items():
            p.resetJointState(self.body, j, v, physicsClientId=self.cid)

    def _set(self, q: Array) -> None:
        for j, v in zip(self.arm, q, strict=True):
            self.p.resetJointState(self.body, j, float(v), physicsClientId=self.cid)

    def solve(self, T_base_tcp: Array, q_seed: Array) -> Array:
        """Arm joints (6,) [rad] from PyBullet's IK, seeded at ``q_seed``.

        Calls ``calculateInverseKinematics`` from the seed; while PyBullet's own FK of the
        answer is off by more than a tenth of the success tolerance, re-seeds from that
        answer and calls again (at most ``outer`` calls).
        """
        p = self.p
        pos, orn = matrix_to_pybullet_pose(T_base_tcp)
        q = np.asarray(q_seed, dtype=float)
        self._set(q)
        for _ in range(max(1, self.outer)):
            sol = p.calculateInverseKinematics(
                self.body,
                self.tcp,
                pos,
                orn,
                maxNumIterations=self.max_iters,
                residualThreshold=self.residual,
                physicsClientId=self.cid,
            )
            q = np.array([sol[i] for i in self.arm_dof])
            self._set(q)
            st = p.getLinkState(
                self.body, self.tcp, computeForwardKinematics=True, physicsClientId=self.cid
            )
            pe, re = pose_error(pybullet_pose_to_matrix(st[4], st[5]), T_base_tcp)
            if pe < 0.1 * POS_TOL and re < 0.1 * ROT_TOL:
                break
        return q

    def close(self) -> None:
        """Disconnect the PyBullet client."""
        self.p.disconnect(physicsClientId=self.cid)


def _stats(times: list[float], pe: Array, re: Array, ok: Array, lim: Array) -> dict[str, float]:
    return {
        "in_limits_rate": float(np.mean(lim)),
        "median_ms": float(np.median(times) * 1e3),
        "p95_ms": float(np.percentile(times, 95) * 1e3),
        "success_rate": float(np.mean(ok)),
        "median_pos_err_mm": float(np.median(pe) * 1e3),
        "max_pos_err_mm": float(np.max(pe) * 1e3),
        "median_rot_err_deg": float(np.degrees(np.median(re))),
        "max_rot_err_deg": float(np.degrees(np.max(re))),
    }


def bench_ik(n: int = 1000, seed: int = 0) -> dict[str, Any]:
    """Solve ``n`` sampled reachable poses with both solvers, warm and cold; return the figures.

    Returns ``{"n", "seed", "pos_tol_mm", "rot_tol_deg", "<scenario>": {"ours": stats,
    "pybullet": stats, "time_ratio_pybullet_over_ours": float}}`` with stats as in
    :func:`_stats` (times [ms], errors [mm] / [deg], success rate in [0, 1]).
    """
    rng = np.random.default_rng(seed)
    kin = ArmKinematics(analytic=False)  # "ours": the damped least squares alone
    qs, Ts = sample_reachable(kin, n, rng)
    seeds = {
        "warm": np.clip(qs + rng.normal(0.0, WARM_NOISE, qs.shape), kin.lower, kin.upper),
        "cold": np.tile(HOME_Q, (n, 1)),
    }
    fk_check = ArmKinematics()  # separate data, so scoring never disturbs the solver
    pb = PyBulletIk()
    out: dict[str, Any] = {
        "n": n,
        "seed": seed,
        "pos_tol_mm": POS_TOL * 1e3,
        "rot_tol_deg": math.degrees(ROT_TOL),
    }
    try:
        for name, sd in seeds.items():
            res: dict[str, Any] = {}
            for solver in SOLVERS:
                times: list[float] = []
                pe = np.empty(n)
                re = np.empty(n)
                ok = np.zeros(n, dtype=bool)
                lim = np.zeros(n, dtype=bool)
                for i in range(n):
                    t0 = time.perf_counter()
                    if solver == "ours":
                        r = kin.ik(Ts[i], sd[i])
                        q = r.q if r.q is not None else sd[i]
                    elif solver == "analytic":
                        r = kin.ik_analytic(Ts[i], q_current=sd[i])
                        q = r.q if r.q is not None else sd[i]
                    else:
                        q = pb.solve(Ts[i], sd[i])
                    times.append(time.perf_counter() - t0)
                    pe[i], re[i] = pose_error(fk_check.fk(q), Ts[i])
                    lim[i] = kin.within_limits(q)
                    ok[i] = pe[i] < POS_TOL and re[i] < ROT_TOL and lim[i]
                res[solver] = _stats(times, pe, re, ok, lim)
            res["time_ratio_pybullet_over_ours"] = (
                res["pybullet"]["median_ms"] / res["ours"]["median_ms"]
            )
            res["time_ratio_pybullet_over_analytic"] = (
                res["pybullet"]["median_ms"] / res["analytic"]["median_ms"]
            )
            out[name] = res
    finally:
        pb.close()
    return out


def format_table(result: dict[str, Any]) -> str:
    """Readable table of :func:`bench_ik` figures."""
    cols = [
        ("median_ms", "median ms", "{:.3f}"),
        ("p95_ms", "p95 ms", "{:.3f}"),
        ("success_rate", "success", "{:.1%}"),
        ("median_pos_err_mm", "med pos mm", "{:.2e}"),
        ("max_pos_err_mm", "max pos mm", "{:.2e}"),
        ("median_rot_err_deg", "med rot deg", "{:.2e}"),
        ("max_rot_err_deg", "max rot deg", "{:.2e}"),
    ]
    head = f"{'scenario':<9}{'solver':<10}" + "".join(f"{c[1]:>13}" for c in cols)
    lines = [
        f"IK benchmark: {result['n']} reachable tcp poses (seed {result['seed']}); success = "
        f"pos < {result['pos_tol_mm']:g} mm and rot < {result['rot_tol_deg']:g} deg, in limits",
        head,
        "-" * len(head),
    ]
    for scen in ("warm", "cold"):
        if scen not in result:
            continue
        for solver in SOLVERS:
            s = result[scen][solver]
            lines.append(
                f"{scen:<9}{solver:<10}" + "".join(f"{fmt.format(s[k]):>13}" for k, _, fmt in cols)
            )
        lines.append(
            f"{scen:<9}{'ratio':<10}{result[scen]['time_ratio_pybullet_over_ours']:>12.1f}x"
            "  (pybullet median time / ours)"
        )
        lines.append(
            f"{scen:<9}{'ratio':<10}{result[scen]['time_ratio_pybullet_over_analytic']:>12.1f}x"
            "  (pybullet median time / analytic)"
        )
    return "\n".join(lines)


def main_bench_ik(n: int = 1000, seed: int = 0) -> dict[str, Any]:
    """Run :func:`bench_ik`, print the table, then one JSON line of the figures."""
    result = bench_ik(n=n, seed=seed)
    print(format_table(result))
    print(json.dumps(result, sort_keys=True))
    return result


if __name__ == "__main__":
    main_bench_ik()
