"""The evaluation's tables and runs: metrics on hand-computed toy results (std over the
splits included), results identical for any worker count and after an interrupted run,
a resumed run with other settings refused, and the command's files."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from pipeline.backends import BackendChoice
from pipeline.evaluation import RowResult, RunError, StaticResults, evaluate_static
from pipeline.evaluation.results import PAPER_COLUMNS, chart_png, markdown_tables
from pipeline.evaluation.runner import (
    UNITS_FILE,
    check_run,
    code_fingerprint,
    finished_units,
    run_units,
)
from scenes.errors import FreeGraspError

pytestmark = pytest.mark.slow  # long physics or a dataset build (make test-fast skips it)

EASY = "Easy without ambiguity"
HARD_AMB = "Hard with ambiguity"


def _row(k: int, split: str, category: str, rsr: bool, ssr: bool) -> RowResult:
    return RowResult(k, 0, 1, split, category, 2 if rsr else None, rsr, ssr, "ok")


def test_table_is_the_mean_and_population_std_over_splits() -> None:
    # Easy: split 0 -> 2/2, split 1 -> 1/2, split 2 -> 0/2  => RSR mean 0.5,
    # std sqrt(((1 - .5)^2 + 0 + (0 - .5)^2) / 3) = 0.4082; SSR all true => (1, 0)
    rows = [_row(0, "0", EASY, True, True), _row(1, "0", EASY, True, True),
            _row(2, "1", EASY, True, True), _row(3, "1", EASY, False, True),
            _row(4, "2", EASY, False, True), _row(5, "2", EASY, False, True),
            _row(6, "0", HARD_AMB, False, False)]
    r = StaticResults(rows, spec={"backends": {"reasoner": "toy"}}, labels="none", name="toy")
    t = r.table()
    assert list(t) == [EASY, HARD_AMB]
    assert t[EASY]["rows"] == 6
    assert t[EASY]["rsr"][0] == pytest.approx(0.5)
    assert t[EASY]["rsr"][1] == pytest.approx(math.sqrt(1 / 6))
    assert t[EASY]["ssr"] == (1.0, 0.0)
    assert t[HARD_AMB]["rsr"] == (0.0, 0.0)
    md = "\n".join(markdown_tables([r]))
    # our row and the paper's, in the paper's column order (Easy without ... Hard with)
    assert "| toy | 0.50 ± 0.41 | - | - | - | - | 0.00 ± 0.00 |" in md
    assert "| FreeGrasp (paper), GT localization | 0.83 | 0.77 | 0.46 | 0.31 | 0.21 | 0.16 |" in md
    assert "| ThinkGrasp (paper) | 0.63 | 0.46 | 0.13 | 0.16 | 0.05 | 0.15 |" in md


def test_chart_is_a_png_with_one_group_per_paper_column() -> None:
    import cv2

    r = StaticResults([_row(0, "0", EASY, True, True)], name="toy")
    img = cv2.imdecode(np.frombuffer(chart_png([r], "rsr"), np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.shape[1] == 60 + 20 + 150 * len(PAPER_COLUMNS)
    # the paper's Easy-with-ambiguity bar (0.77 GT localization) is drawn in its colour
    assert (img != 255).any()


# ----------------------------------------------------------------------------- the runner


def _square(payload: int):
    def work(key: str) -> dict:
        if key == "boom":
            raise ValueError("a unit that fails")
        if key == "bad-file":
            raise FreeGraspError("scene7/scene.json: damaged; rebuild it")
        return {"value": int(key) ** 2 + payload}
    return work


def test_runner_resumes_and_keeps_finished_units(tmp_path: Path) -> None:
    check_run(tmp_path, {"kind": "toy"})
    keys = [str(k) for k in range(6)]
    first = run_units(tmp_path, keys[:3], _square, 1)
    lines = (tmp_path / UNITS_FILE).read_text().splitlines()
    # a killed run: the last unit's line torn in half
    (tmp_path / UNITS_FILE).write_text("\n".join(lines[:2]) + "\n" + lines[2][:10])
    seen: list[str] = []
    all_ = run_units(tmp_path, keys, _square, 1, progress=lambda d, t, k: seen.append(k))
    assert all_[:3] == first and [u["value"] for u in all_] == [k * k + 1 for k in range(6)]
    assert seen[1:] == ["2", "3", "4", "5"]  # units 0 and 1 were not rerun
    # a failing unit: the same error in the parent as from worker processes
    with pytest.raises(RunError, match="unit boom failed: ValueError: a unit that fails; the "
                       "units finished so far are kept in"):
        run_units(tmp_path, [*keys, "boom"], _square, 1)
    assert len(finished_units(tmp_path)) == 6
    # an error that already says what is wrong passes unchanged
    with pytest.raises(FreeGraspError, match=r"scene7/scene\.json: damaged") as err:
        run_units(tmp_path, [*keys, "bad-file"], _square, 1)
    assert type(err.value) is FreeGraspError
    with pytest.raises(RunError, match="kind 'toy' -> 'other'"):
        check_run(tmp_path, {"kind": "other"})


def test_a_run_made_by_other_code_is_not_resumed(tmp_path: Path, monkeypatch) -> None:
    import pipeline.evaluation.runner as runner

    check_run(tmp_path, {"kind": "toy"})
    assert json.loads((tmp_path / "run.json").read_text())["code"] == code_fingerprint()
    check_run(tmp_path, {"kind": "toy"})  # same code: resumes
    monkeypatch.setattr(runner, "code_fingerprint", lambda: "0123456789abcdef")
    with pytest.raises(RunError, match=r"made by other code .* -> '0123456789abcdef'"):
        check_run(tmp_path, {"kind": "toy"})


def test_code_fingerprint_follows_the_source(tmp_path: Path, monkeypatch) -> None:
    """The fingerprint is a hash of the packages' files: an edit to one changes it."""
    import pipeline.evaluation.runner as runner

    for pkg in ("pipeline/evaluation", "scenes", "robots", "pipeline/recognize/weights"):
        (tmp_path / pkg).mkdir(parents=True, exist_ok=True)
    (tmp_path / "pipeline" / "evaluation" / "runner.py").write_text("x = 1\n")
    (tmp_path / "scenes" / "a.py").write_text("y = 2\n")
    monkeypatch.setattr(runner, "__file__", str(tmp_path / "pipeline" / "evaluation" / "runner.py"))
    first = code_fingerprint()
    assert first == code_fingerprint() and len(first) == 16
    (tmp_path / "scenes" / "a.py").write_text("y = 3\n")
    assert code_fingerprint() != first


def test_static_results_identical_for_any_worker_count_and_after_interruption(
        small_dataset, tmp_path: Path) -> None:
    data, _ = small_dataset
    choice = BackendChoice()  # the truth-free default
    one = evaluate_static(data, tmp_path / "one", choice, limit=10)
    two = evaluate_static(data, tmp_path / "two", choice, limit=10, workers=2)
    key = [(r.row, r.predicted, r.rsr, r.ssr, r.status, r.mark_id) for r in one.rows]
    assert key == [(r.row, r.predicted, r.rsr, r.ssr, r.status, r.mark_id) for r in two.rows]
    assert one.table() == two.table() and one.localization == two.localization
    # interrupt: keep the first unit only, then resume
    units = (tmp_path / "one" / UNITS_FILE).read_text().splitlines()
    assert len(units) > 1
    (tmp_path / "one" / UNITS_FILE).write_text(units[0] + "\n")
    again = evaluate_static(data, tmp_path / "one", choice, limit=10)
    assert [asdict(r) | {"reason_s": 0, "segment_s": 0} for r in again.rows] == \
        [asdict(r) | {"reason_s": 0, "segment_s": 0} for r in one.rows]
    with pytest.raises(RunError, match="other settings"):
        evaluate_static(data, tmp_path / "one", BackendChoice(reasoner="oracle"), limit=10)


def test_eval_static_command_writes_the_tables_and_charts(small_dataset, tmp_path: Path,
                                                         capsys) -> None:
    from console.cli import main

    data, _ = small_dataset
    out = tmp_path / "static"
    assert main(["eval", "static", "--dataset", str(data), "--out", str(out), "--limit", "6",
                 "--localizer", "oracle", "--reasoner", "oracle", "--segmenter", "oracle",
                 "--name", "oracle stages"]) == 0
    text = capsys.readouterr().out
    assert "RSR" in text and "localization AP 1.00" in text
    doc = json.loads((out / "results.json").read_text())["runs"][0]
    assert doc["rows"] == 6 and doc["spec"]["backends"]["reasoner"] == "oracle"
    assert all(v["rsr"] == [1.0, 0.0] for v in doc["table"].values())
    md = (out / "results.md").read_text()
    assert "| oracle stages | 1.00 ± 0.00" in md and "ThinkGrasp (paper)" in md
    assert (out / "rsr.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    last = json.loads(text.strip().splitlines()[-1])
    assert last["rows"] == 6 and set(last["stage_seconds"]) == {
        "localize", "mark", "recognize", "reason", "segment"}


def test_a_suite_takes_the_finished_static_run_as_ours(small_dataset, tmp_path: Path) -> None:
    """``eval all`` runs the base choice once: the suite's ``ours`` is the static run."""
    from pipeline.evaluation.suite import evaluate_suite

    data, _ = small_dataset
    static = evaluate_static(data, tmp_path / "static", BackendChoice(), limit=3)
    runs = evaluate_suite(data, tmp_path / "baselines", BackendChoice(), ["ours"], limit=3,
                          ours=static)
    assert runs[0].rows == static.rows and runs[0].name == "ours: the base choice"
    assert not (tmp_path / "baselines" / "ours").exists()  # nothing ran again
    with pytest.raises(FreeGraspError, match="other rows or backends"):
        evaluate_suite(data, tmp_path / "baselines", BackendChoice(), ["ours"], limit=4,
                       ours=static)
