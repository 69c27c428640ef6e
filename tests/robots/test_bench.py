"""The IK benchmark runs, reports every figure, and ends with one JSON line."""

from __future__ import annotations

import json

import pytest

from robots.tools.bench_ik import bench_ik, format_table, main_bench_ik


def test_bench_ik_small_run_reports_all_figures() -> None:
    res = bench_ik(n=20, seed=3)
    assert res["n"] == 20
    for scen in ("warm", "cold"):
        for solver in ("ours", "analytic", "pybullet"):
            s = res[scen][solver]
            for key in (
                "median_ms",
                "success_rate",
                "median_pos_err_mm",
                "max_pos_err_mm",
                "median_rot_err_deg",
                "max_rot_err_deg",
                "in_limits_rate",
            ):
                assert key in s
        assert res[scen]["ours"]["success_rate"] == 1.0
        assert res[scen]["analytic"]["success_rate"] == 1.0
        assert res[scen]["time_ratio_pybullet_over_ours"] > 0
        assert res[scen]["time_ratio_pybullet_over_analytic"] > 0
    assert "pybullet" in format_table(res)


def test_main_bench_ik_prints_table_then_one_json_line(capsys: pytest.CaptureFixture[str]) -> None:
    res = main_bench_ik(n=5, seed=1)
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("IK benchmark")
    assert json.loads(lines[-1]) == json.loads(json.dumps(res))
