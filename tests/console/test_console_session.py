"""Session records (JSONL + images, atomic) and the FreeGraspData export of annotations."""

from __future__ import annotations

from pathlib import Path

import pytest
from console_fakes import record_session

from console.annotations import export_annotations, session_rows
from console.cli import main
from console.session import SessionRecorder, read_steps
from console.state import Annotation
from scenes.errors import DatasetError
from scenes.freegraspdata import COLUMNS, FreeGraspDataset, read_parquet


def test_every_step_is_on_disk_at_once(make_controller) -> None:
    ctl, _ = make_controller()
    ctl.run_step("the mug")
    ctl.wait(30)
    folder = ctl.recorder.folder
    lines = read_steps(folder)
    assert len(lines) == 1 and lines[0]["status"] == "proposed"
    files = lines[0]["files"]
    for key in ("rgb", "marked", "mask", "instances"):
        assert (folder / files[key]).stat().st_size > 100, key
    assert lines[0]["truth"]["mark_instances"] == {"1": 1, "2": 2, "3": 3, "4": 4}
    assert lines[0]["scene"]["kind"] == "generated" and lines[0]["scene"]["seed"] == 0
    rec = lines[0]["record"]
    assert rec["decision"]["mark_id"] == 4 and rec["mask"]["area"] > 100
    assert len(rec["grasps"]) == 3 and "T_world_grasp" in rec["grasps"][0]
    assert not list(folder.glob(".*.tmp"))  # no temporary file left behind
    ctl.approve()
    ctl.wait(30)
    assert read_steps(folder)[0]["status"] == "approved"
    ctl.execute()
    ctl.wait(30)
    line = read_steps(folder)[0]
    assert line["status"] == "executed" and line["record"]["outcome"]["held"] == 4


def test_recorder_continues_a_folder_and_checks_annotations(make_controller) -> None:
    ctl, _ = make_controller()
    ctl.run_step("the mug")
    ctl.wait(30)
    again = SessionRecorder(ctl.recorder.folder)
    assert [ln["id"] for ln in again.lines] == [0]
    with pytest.raises(DatasetError, match="no mark 9"):
        again.annotate(0, Annotation(correct_mark=9))
    with pytest.raises(DatasetError, match="3 grasp candidates"):
        again.annotate(0, Annotation(correct_grasp=5))
    with pytest.raises(DatasetError, match="no step 4"):
        again.annotate(4, Annotation())


def test_rows_from_answers(make_controller) -> None:
    ctl = record_session(make_controller)
    r = session_rows(ctl.recorder.folder)
    assert len(r.rows) == 2, r.skipped
    mug, cube = r.rows
    assert (mug.annotation, mug.ground_truth, mug.target) == ("the mug", (3,), 3)
    assert (mug.difficulty, mug.ambiguous, mug.split, mug.scene_id) == ("Easy", False, "0", 0)
    assert (cube.annotation, cube.ground_truth, cube.target) == ("the sponge", (2,), 1)
    assert (cube.difficulty, cube.ambiguous) == ("Medium", False)
    assert cube.image().shape == (240, 320, 3)
    reasons = dict(r.skipped)
    assert any("no correct answer" in v for v in reasons.values())


def test_export_writes_a_freegraspdata_parquet(make_controller, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    ctl = record_session(make_controller)
    out = tmp_path / "grown" / "fg.parquet"
    assert main(["annotations", "export", str(ctl.recorder.folder), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "2 rows" in text and "skipped" in text
    rows = read_parquet(out)
    assert [r.annotation for r in rows] == ["the mug", "the sponge"]
    import pyarrow.parquet as pq

    assert tuple(pq.read_table(out).column_names) == COLUMNS
    assert len(FreeGraspDataset(out.parent)) == 2


def test_export_of_a_session_without_answers_fails_clearly(make_controller, tmp_path: Path) -> None:
    ctl, _ = make_controller()
    ctl.run_step("the mug")
    ctl.wait(30)
    with pytest.raises(DatasetError, match="no step has a known answer"):
        export_annotations(ctl.recorder.folder, tmp_path / "x.parquet")
    assert main(["annotations", "export", str(tmp_path / "none"), "--out",
                 str(tmp_path / "y.parquet")]) == 2


@pytest.mark.slow
def test_export_a_selection_of_sessions_as_a_folder_with_masks(make_controller, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]
                                                              ) -> None:
    """Two sessions into one FreeGraspData folder: each exported image its own scene, its
    instance map in npz_file/, the masks matching the simulator's objects in the image."""
    import json

    import cv2
    import numpy as np

    first = record_session(make_controller).recorder.folder
    second = record_session(make_controller).recorder.folder
    out = tmp_path / "grown"
    assert main(["annotations", "export", str(first), str(second), "--out", str(out)]) == 0
    assert "4 rows" in capsys.readouterr().out
    ds = FreeGraspDataset(out)
    assert len(ds) == 4 and ds.scene_ids == [0, 1, 2, 3]
    ds.check_rows()  # every target and answer is an object of its scene's npz
    sources = json.loads((out / "sources.json").read_text())
    assert [(Path(s["session"]).name, s["step"]) for s in sources] == [
        (first.name, 0), (first.name, 1), (second.name, 0), (second.name, 1)]
    for row, src in zip(ds, sources):
        line = next(ln for ln in read_steps(src["session"]) if ln["id"] == src["step"])
        recorded = cv2.imread(str(Path(src["session"]) / line["files"]["instances"]),
                              cv2.IMREAD_UNCHANGED)
        assert np.array_equal(ds.masks(row.scene_id).instances, recorded)
        answer = row.ground_truth[0] + 1  # 1-based in the map
        assert ds.masks(row.scene_id).mask(answer).sum() > 50  # the answer is in the image
        assert row.image().shape[:2] == recorded.shape
    # --kind: the operator filed the second step of each session under S
    sel = tmp_path / "only_S"
    assert main(["annotations", "export", str(first), str(second), "--out", str(sel),
                 "--kind", "S"]) == 0
    assert [r.annotation for r in FreeGraspDataset(sel)] == ["the sponge", "the sponge"]
    assert main(["annotations", "export", str(first), "--out", str(tmp_path / "z"),
                 "--kind", "bogus"]) == 2
    assert main(["annotations", "export", str(first), str(second), "--out",
                 str(tmp_path / "two.parquet")]) == 2  # a parquet holds one session
