"""Episode evaluation, instruction statistics and the report: the three stop settings read
off one (P) run on hand-made step sequences, SR / PE / SPL per category on toy episodes,
real simulated episodes on the small dataset (files, contact sheets, resume), statistics
against hand-computed values, and the report of a folder of runs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.backends import BackendChoice
from pipeline.evaluation.episodes import (
    EpisodeResults,
    StepFacts,
    evaluate_episodes,
    settle,
    write_episodes,
)
from pipeline.evaluation.runner import UNITS_FILE
from pipeline.evaluation.stats import instruction_stats, pairwise_mean
from scenes.errors import DatasetError
from scenes.freegraspdata import Scenario

pytestmark = pytest.mark.slow  # long physics or a dataset build (make test-fast skips it)

SPM, PM, P = ("S", "P", "M"), ("P", "M"), ("P",)


def step(failure=None, placed=False, decided=True, stage="") -> StepFacts:
    return StepFacts(failure, stage, placed, decided)


def test_a_segmentation_failure_ends_only_the_strict_setting() -> None:
    run = [step("S", stage="segment"), step(placed=True)]  # the mask was off, the pick not
    assert settle(run, SPM).__dict__ == {"success": False, "picks": 1, "kind": "S",
                                         "stage": "segment", "step": 0}
    assert settle(run, PM).success and settle(run, PM).picks == 2
    assert settle(run, P).success and settle(run, P).picks == 2


def test_a_loss_in_motion_passes_only_under_p() -> None:
    run = [step("M", stage="execute"), step(None), step("P", stage="grasp")]
    assert (settle(run, SPM).kind, settle(run, PM).kind) == ("M", "M")
    p = settle(run, P)
    assert (p.success, p.kind, p.stage, p.step, p.picks) == (False, "P", "grasp", 2, 3)


def test_no_decision_is_a_reasoning_failure_and_a_full_run_ends_at_the_limit() -> None:
    assert settle([step(decided=False)], P).kind == "R"
    assert settle([step(), step()], SPM, "limit").__dict__ == {
        "success": False, "picks": 2, "kind": "limit", "stage": None, "step": None}


def _episode(cat: str, ok: bool, picks: int, oracle: int) -> dict:
    s = {"success": ok, "picks": picks, "kind": None if ok else "P", "stage": None if ok
         else "grasp", "step": None}
    return {"category": cat, "oracle_picks": oracle, "settled": {"SPM": s, "PM": s, "P": s},
            "seconds": 1.0}


def test_sr_pe_spl_per_category_on_toy_episodes() -> None:
    easy, hard = "Easy without ambiguity", "Hard with ambiguity"
    r = EpisodeResults([_episode(easy, True, 1, 1), _episode(easy, True, 3, 2),
                        _episode(easy, False, 2, 1), _episode(hard, True, 4, 2)], {}, "toy")
    t = r.table()["SPM"]
    # Easy: SR 2/3; PE mean(1/1, 2/3) = 5/6; SPL (1 + 2/3 + 0) / 3 = 5/9
    assert t[easy]["SR"] == pytest.approx(2 / 3) and t[easy]["PE"] == pytest.approx(5 / 6)
    assert t[easy]["SPL"] == pytest.approx(5 / 9) and t[easy]["N"] == 3
    assert t[hard] == {"SR": 1.0, "PE": 0.5, "SPL": 0.5, "N": 1}
    assert t["all"]["SR"] == pytest.approx(0.75)
    assert r.failures()["SPM"] == {"P/grasp": 1}
    md = r.markdown()
    assert "| (S,P,M) | SR | 0.67 (3) |" in md and "FreeGrasp (paper, real robot) (P)" in md
    # a category with episodes but no success: SR 0, PE undefined ("-"), SPL 0
    failed = EpisodeResults([_episode(easy, False, 2, 1)], {}, "toy").markdown()
    assert "| (S,P,M) | SR | 0.00 (1) | - |" in failed
    assert "| (S,P,M) | PE | - | - | - | - | - | - | - |" in failed


def test_simulated_episodes_write_records_and_resume(small_dataset, tmp_path: Path) -> None:
    data, _ = small_dataset
    out = tmp_path / "eps"
    choice = BackendChoice("oracle", "oracle", "oracle", "antipodal", recognizer="none")
    first = evaluate_episodes(data, out, choice, limit=1, max_steps=3)
    assert len(first.episodes) == 1
    for e in first.episodes:
        folder = out / "episodes" / f"row{e['row']}"
        doc = json.loads((folder / "episode.json").read_text())
        assert len(doc["steps"]) == e["steps"] >= 1 and doc["meta"]["row"] == e["row"]
        strict = e["settled"]["SPM"]
        assert (folder / "contact_sheet.png").exists() == (not strict["success"])
        # the settings are nested: what succeeds under (S,P,M) succeeds under (P)
        assert not strict["success"] or e["settled"]["P"]["success"]
        # what `freegrasp console --episode FILE` reviews: every step, with its RGB-D view
        from console.recording import open_recording

        rec = open_recording(folder / "episode.json")
        assert rec.kind == "episode" and len(rec.steps) == e["steps"]
        assert f"row {e['row']}" in rec.title and rec.meta["stop_reason"] == e["stop_reason"]
        obs = rec.steps[0].observation()
        assert obs is not None and obs.rgb.shape[:2] == obs.depth.shape
        assert [m.id for m in rec.steps[0].marks()] == [m["id"] for m in doc["steps"][0]["marks"]]
    told: list[int] = []
    again = evaluate_episodes(data, out, choice, limit=1, max_steps=3,
                              progress=lambda d, t, k: told.append(d))
    assert again.episodes == first.episodes and told == [0]  # nothing reran
    assert len((out / UNITS_FILE).read_text().splitlines()) == 1
    written = write_episodes(out, again, {"command": "freegrasp eval episodes ..."})
    assert (out / "episodes_sr.png").read_bytes()[:4] == b"\x89PNG" and len(written) == 3
    with pytest.raises(DatasetError, match="max_steps must be >= 1"):
        evaluate_episodes(data, tmp_path / "x", choice, limit=1, max_steps=0)


# ----------------------------------------------------------------------------- statistics


def _sc(scene: int, target: int, text: str, cat: str = "Easy without ambiguity") -> Scenario:
    d, amb = cat.split(" ")[0], "with ambiguity" in cat and "without" not in cat
    return Scenario(b"", scene, target, text, (target,), d, amb, "0")


def test_instruction_statistics_against_hand_computed_values() -> None:
    texts = {"the red mug": [1.0, 0.0], "the mug": [0.6, 0.8], "grab the cup": [0.0, 1.0],
             "the apple": [1.0, 0.0]}

    def encode(batch):
        return np.array([texts[t] for t in batch], np.float32)

    rows = [_sc(1, 2, "the red mug"), _sc(1, 2, "the mug"), _sc(1, 2, "grab the cup"),
            _sc(3, 0, "the apple", "Hard with ambiguity")]
    st = instruction_stats(rows, encode=encode)
    s = st.summary()
    # cosines: (red mug, mug) 0.6, (red mug, cup) 0, (mug, cup) 0.8 -> mean 1.4 / 3
    assert s["Easy without ambiguity"]["embedding"] == pytest.approx(1.4 / 3)
    # Rouge-L F: (the red mug | the mug) LCS 2: P 2/2 R 2/3 -> 0.8; (the red mug | grab the
    # cup) LCS 1: 2 * (1/3)(1/3) / (2/3) = 1/3; (the mug | grab the cup) LCS 1: P 1/3 R 1/2
    # -> 0.4
    assert s["Easy without ambiguity"]["rouge_l"] == pytest.approx((0.8 + 1 / 3 + 0.4) / 3)
    assert s["Hard with ambiguity"]["embedding"] is None  # one instruction: no pairs
    assert s["all"]["scenarios"] == 2 and s["all"]["instructions"] == 4
    assert pairwise_mean(np.eye(3)) == 0.0 and math.isclose(
        pairwise_mean(np.ones((2, 1))), 1.0)


def test_stats_and_report_commands(small_dataset, tmp_path: Path, capsys) -> None:
    from console.cli import main

    data, _ = small_dataset
    runs = tmp_path / "runs"
    assert main(["eval", "static", "--dataset", str(data), "--out", str(runs / "static"),
                 "--limit", "6"]) == 0
    assert main(["eval", "stats", "--dataset", str(data), "--out", str(runs / "stats"),
                 "--static", str(runs / "static")]) == 0
    stats = json.loads((runs / "stats" / "stats.json").read_text())
    assert stats["summary"]["all"]["scenarios"] == 12 and stats["summary"]["all"]["grounding"] \
        is not None
    assert main(["eval", "report", str(runs)]) == 0
    report = (runs / "report.md").read_text()
    assert "## Static evaluation (`static`)" in report and "## Instruction statistics" in report
    assert "- command: `freegrasp eval static --dataset" in report
    assert "build seed 5, 12 scenarios, 36 rows; 6 evaluated" in report
    run = json.loads((runs / "static" / "run.json").read_text())
    assert f"parquet sha256 {run['dataset_id']['parquet_sha256']}" in report
    assert "FreeGrasp (paper), GT localization" in report and "Like for like" in report
    capsys.readouterr()
    assert main(["eval", "report", str(tmp_path / "empty-not-there")]) == 2
    assert "not a folder" in capsys.readouterr().err
    # the README's results section, regenerated between its markers
    readme = tmp_path / "README.md"
    readme.write_text("# X\n\nbefore\n<!-- eval-report:begin -->\nold numbers\n"
                      "<!-- eval-report:end -->\nafter\n")
    assert main(["eval", "report", str(runs), "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert "old numbers" not in text and text.startswith("# X\n\nbefore\n")
    assert text.endswith("<!-- eval-report:end -->\nafter\n")
    assert "FreeGrasp (paper), GT localization" in text and "build seed 5" in text
    assert "| Easy without ambiguity | 2 | 6 |" in text  # the statistics table
    readme.write_text("# X\n<!-- eval-brief:begin -->\nold\n<!-- eval-brief:end -->\n")
    assert main(["eval", "report", str(runs), "--brief", str(readme)]) == 0
    text = readme.read_text()
    assert "old" not in text.split("eval-brief:begin")[1] and "| RSR | Easy |" in text
    assert "FreeGrasp (paper), GT localization" in text
    assert "episodes, SR" not in text  # no episodes were run into this folder
    assert text.count("\n| ") < 20  # one line per backend set, not the full tables
    readme.write_text("no markers here\n")
    assert main(["eval", "report", str(runs), "--readme", str(readme)]) == 2
    assert "needs one <!-- eval-report:begin --> line" in capsys.readouterr().err
    (runs / "static" / "results.json").write_text("{ torn")
    assert main(["eval", "report", str(runs)]) == 2
    err = capsys.readouterr().err
    assert "results.json: not readable JSON" in err and "rerun the eval command" in err
