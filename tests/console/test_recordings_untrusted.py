"""Recordings are untrusted input: a session folder is copied around and passed on for
annotation, so every file its index names must lie inside it and be the PNG it claims,
and a damaged line is skipped with a warning (or, with nothing left, one error line and
exit 2), never a traceback."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from console_fakes import record_session

from console.annotations import export_folder, session_rows
from console.cli import main
from console.recording import ReviewNotes, open_recording, open_sessions
from console.session import SessionRecorder, read_steps
from pipeline.vlm.errors import ModelCallError
from pipeline.vlm.replay import CallStore
from scenes.errors import DatasetError
from scenes.freegraspdata import FreeGraspDataset, read_parquet
from scenes.metagraspnet import decode_png, encode_png
from scenes.untrusted_files import read_json_lines


@pytest.fixture
def copied_session(make_controller, tmp_path: Path) -> tuple[Path, Path, bytes]:
    """A recorded session (4 steps, 2 with known answers) copied to ``tmp/received/s1``,
    and beside it, outside, a mode-0600 ``secret.png``: a valid PNG of the recorded size
    (so only the folder check keeps it out)."""
    folder = tmp_path / "received" / "s1"
    shutil.copytree(record_session(make_controller).recorder.folder, folder)
    rgb = decode_png((folder / "step0000_rgb.png").read_bytes(), "rgb")
    secret = tmp_path / "secret.png"
    secret.write_bytes(encode_png(255 - rgb))
    os.chmod(secret, 0o600)
    return folder, secret, secret.read_bytes()


def _rename(folder: Path, step: int, role: str, name: str) -> None:
    lines = read_steps(folder)
    next(ln for ln in lines if ln["id"] == step)["files"][role] = name
    (folder / "steps.jsonl").write_text("".join(json.dumps(ln) + "\n" for ln in lines))


def _ways_out(folder: Path, secret: Path) -> dict[str, str]:
    """How a tampered index can name the secret: a relative path out, its absolute path,
    and a symlink inside the folder that points at it."""
    (folder / "innocent.png").symlink_to(secret)
    return {"relative": os.path.relpath(secret, folder), "absolute": str(secret),
            "symlink": "innocent.png"}


@pytest.mark.slow
@pytest.mark.parametrize("way", ["relative", "absolute", "symlink"])
def test_a_file_outside_the_session_reaches_no_output(copied_session, tmp_path: Path, way: str,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    folder, secret, secret_png = copied_session
    _rename(folder, 0, "rgb", _ways_out(folder, secret)[way])
    # the parquet export: the tampered step is skipped, the good one exported
    out = tmp_path / "rows.parquet"
    assert main(["annotations", "export", str(folder), "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "freegrasp: warning:" in cap.err and "step 0" in cap.err
    assert ("lies outside the folder" in cap.err), cap.err
    rows = read_parquet(out)
    assert [r.annotation for r in rows] == ["the sponge"]
    assert all(r.image_png != secret_png for r in rows)
    # the folder export and eval stats on what it exported
    grown = tmp_path / "grown"
    assert main(["annotations", "export", str(folder), "--out", str(grown)]) == 0
    assert all(r.image_png != secret_png for r in FreeGraspDataset(grown))
    assert len(FreeGraspDataset(grown)) == 1
    if way == "relative":  # eval stats on the exported rows: from the one good step alone
        stats = tmp_path / "stats"
        assert main(["eval", "stats", "--dataset", str(grown), "--out", str(stats)]) == 0
        assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert all(secret_png not in f.read_bytes() for f in stats.iterdir())
    # the review (and its .viser export) of the session, and of every session under a root
    for flag, path in (("--session", folder), ("--sessions", folder.parent)):
        viser = tmp_path / f"{flag.strip('-')}.viser"
        assert main(["console", flag, str(path), "--export-viser", str(viser)]) == 0
        cap = capsys.readouterr()
        assert "lies outside the folder" in cap.err and "3 steps" in cap.out, (flag, cap)
    rec = open_recording(folder)
    assert [s.key for s in rec.steps] == ["step0001", "step0002", "step0003"]
    assert any("step 0's rgb" in w for w in rec.warnings)
    real = Path(os.path.realpath(folder))
    assert all(Path(os.path.realpath(p)).is_relative_to(real)
               for s in rec.steps for p in s.files.values())


def test_the_instance_map_of_a_folder_export_stays_inside_too(copied_session, tmp_path: Path) -> None:
    """The folder export reads each step's instance map into npz_file/: a map named
    outside the session is skipped like an image."""
    folder, _, _ = copied_session
    inst = cv2.imread(str(folder / "step0001_instances.png"), cv2.IMREAD_UNCHANGED)
    outside = tmp_path / "outside_instances.png"
    cv2.imwrite(str(outside), (inst * 0 + 7).astype(np.uint16))  # 16-bit, the right size
    _rename(folder, 1, "instances", str(outside))
    r = export_folder([folder], tmp_path / "grown")
    assert r.step_ids == [0] and any("instances" in w and "outside" in w for w in r.warnings)
    ds = FreeGraspDataset(tmp_path / "grown")
    assert not (ds.masks(0).instances == 7).all()


def test_an_episode_naming_a_file_outside_is_skipped(copied_session, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """``console --episode``: the same rule for an evaluation episode's ``files``."""
    folder, secret, _ = copied_session
    ep = tmp_path / "row0"  # beside the secret
    ep.mkdir()
    lines = read_steps(folder)
    steps = []
    for k, ln in enumerate(lines[:2]):
        files = {}
        for role, name in ln["files"].items():
            if role != "instances":
                shutil.copyfile(folder / name, ep / f"step{k}_{role}.png")
                files[role] = f"step{k}_{role}.png"
        steps.append({**ln["record"], "index": k, "files": files, "camera": ln["camera"]})
    steps[0]["files"]["marked"] = "../secret.png"
    (ep / "episode.json").write_text(json.dumps({"steps": steps, "meta": {"row": 0},
                                                 "success": False, "stop_reason": "x"}))
    rec = open_recording(ep / "episode.json")
    assert [s.key for s in rec.steps] == ["step1"] and "lies outside" in rec.warnings[0]
    assert main(["console", "--episode", str(ep), "--export-viser", str(tmp_path / "e.viser")]) == 0
    assert "1 steps" in capsys.readouterr().out
    steps[1]["files"]["rgb"] = str(secret)
    (ep / "episode.json").write_text(json.dumps({"steps": steps}))
    assert main(["console", "--episode", str(ep), "--export-viser", str(tmp_path / "f.viser")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("freegrasp: error: ") and "no step of the recording" in err


def test_a_file_of_another_kind_or_size_is_refused(copied_session, tmp_path: Path) -> None:
    """Inside the folder but not what it claims: the depth map as the RGB, a text file as
    the mask, an RGB of another size."""
    folder, _, _ = copied_session
    (folder / "notes.png").write_text("not a picture")
    small = cv2.resize(cv2.imread(str(folder / "step0002_rgb.png")), (32, 24))
    cv2.imwrite(str(folder / "small.png"), small)
    _rename(folder, 0, "rgb", "step0000_depth.png")
    _rename(folder, 1, "mask", "notes.png")
    _rename(folder, 2, "marked", "small.png")
    rec = open_recording(folder)
    assert [s.key for s in rec.steps] == ["step0003"]
    said = "\n".join(rec.warnings)
    assert "must be an 8-bit colour image, this PNG has 16-bit" in said
    assert "notes.png: not a PNG file" in said
    assert "32 x 24 px, but the step was recorded at 320 x 240 px" in said


@pytest.mark.parametrize("line", [b"[1, 2, 3]", b'"a string"', b"\xff\xfe not utf-8",
                                  b'{"id": "zero"}', b"{ torn"])
def test_a_damaged_steps_line_is_skipped_with_a_warning(copied_session, line: bytes, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    """Valid JSON that is not an object, bytes that are not UTF-8, a line without a whole
    id: skipped, naming the file and line, in the review, the export and ``--sessions``."""
    folder, _, _ = copied_session
    path = folder / "steps.jsonl"
    path.write_bytes(path.read_bytes() + line + b"\n")
    rec = open_recording(folder)
    assert len(rec.steps) == 4 and rec.warnings[0].startswith(f"{path}:5: ")
    assert len(open_sessions(folder.parent).steps) == 4
    assert main(["annotations", "export", str(folder), "--out", str(tmp_path / "r.parquet")]) == 0
    cap = capsys.readouterr()
    assert f"freegrasp: warning: {path}:5: " in cap.err and "2 rows" in cap.out
    with pytest.raises(DatasetError, match=r"steps\.jsonl:5: .*a recorder continues only"):
        SessionRecorder(folder)  # it rewrites the file whole: it must not drop the line


def test_a_session_with_nothing_readable_is_one_error_line(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "steps.jsonl").write_bytes(b"[1,2,3]\n\xff\xfe\n")
    for argv in (["console", "--session", str(folder), "--export-viser", str(tmp_path / "x.viser")],
                 ["console", "--sessions", str(tmp_path), "--export-viser", str(tmp_path / "y.viser")],
                 ["annotations", "export", str(folder), "--out", str(tmp_path / "o.parquet")]):
        assert main(argv) == 2, argv
        cap = capsys.readouterr()
        errors = [ln for ln in cap.err.splitlines() if ln.startswith("freegrasp: error:")]
        assert len(errors) == 1 and "steps.jsonl:1: a JSON array, not an object" in errors[0], \
            (argv, cap.err)
        assert "Traceback" not in cap.err


def test_a_line_over_the_cap_is_skipped_without_being_read_whole(tmp_path: Path) -> None:
    """A 200 MB line costs no more than the cap: read in bounded pieces and skipped."""
    import tracemalloc

    path = tmp_path / "steps.jsonl"
    with open(path, "wb") as f:
        f.write(b'{"id": 0}\n')
        f.write(b'{"id": 1, "pad": "' + b"x" * (40 * 2**20) + b'"}\n')
        f.write(b'{"id": 2}\n')
    tracemalloc.start()
    read = read_json_lines(path, max_line_bytes=2**20)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert [obj["id"] for _, obj in read.objects] == [0, 2]
    assert read.warnings == [f"{path}:2: longer than 1 MiB; line skipped"]
    assert peak < 8 * 2**20, peak  # the 40 MiB line was never held


def test_review_notes_and_replay_files_that_are_not_utf8(copied_session, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    folder, _, _ = copied_session
    (folder / "review.jsonl").write_bytes(b'{"step": "step0000", "failures": ["S"]}\n\xff\n[1]\n')
    notes = ReviewNotes.load(folder)
    assert notes.verdicts() == {"step0000": ["S"]} and len(notes.warnings) == 2
    calls = tmp_path / "calls"
    calls.mkdir()
    (calls / "model_calls.jsonl").write_bytes(b"\xff\xfe\n")
    with pytest.raises(ModelCallError, match=r"model_calls\.jsonl:1: not UTF-8 text"):
        CallStore(calls)
    assert main(["run", "--scene", str(tmp_path), "--instruction", "the mug",
                 "--reasoner", "openai", "--replay", str(calls)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "not UTF-8" in err and err.count("\n") == 1


def test_eval_report_on_a_results_file_of_another_shape(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    for name, doc in (("results.json", {"runs": 5}), ("results.json", {"runs": [7]}),
                      ("episodes.json", {"per_episode": "x"}), ("stats.json", {"meta": []})):
        run = tmp_path / name.split(".")[0] / "a"
        run.mkdir(parents=True, exist_ok=True)
        (run / name).write_text(json.dumps(doc))
        assert main(["eval", "report", str(run)]) == 2, doc
        err = capsys.readouterr().err
        assert err.startswith(f"freegrasp: error: {run / name}: not the {name} an eval "
                              "command writes"), err
        (run / name).unlink()


def test_a_mistyped_review_path_gives_no_robot(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """``--session`` reviews a recording only; a path that is none is an error (it started
    a live console recording there); recording into a chosen folder is ``--record``."""
    typo = tmp_path / "sesions" / "20261224-1000"
    assert main(["console", "--session", str(typo)]) == 2
    err = capsys.readouterr().err
    assert "--session" in err and "no such folder" in err and "--record DIR" in err
    assert not typo.exists()
    (tmp_path / "empty").mkdir()
    assert main(["console", "--session", str(tmp_path / "empty")]) == 2
    assert "not a recorded console session" in capsys.readouterr().err
    done = tmp_path / "done"
    done.mkdir()
    (done / "steps.jsonl").write_text("")
    assert main(["console", "--record", str(done)]) == 2
    assert "already holds a recorded session" in capsys.readouterr().err
    assert main(["console", "--record", str(tmp_path / "new"), "--session", str(done)]) == 2
    assert "records nothing" in capsys.readouterr().err


def test_errors_name_the_flag_the_user_gave(copied_session, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    folder, _, _ = copied_session
    (tmp_path / "a_folder.viser").mkdir()
    assert main(["console", "--session", str(folder), "--export-viser",
                 str(tmp_path / "a_folder.viser")]) == 2
    assert "give a file name for --export-viser" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert main(["console", "--record", str(tmp_path / "file")]) == 2
    assert "give a folder for --record" in capsys.readouterr().err


def test_session_rows_skip_a_step_without_touching_the_rest(copied_session) -> None:
    folder, _, secret_png = copied_session
    _rename(folder, 1, "rgb", "../../secret.png")
    r = session_rows(folder)
    assert r.step_ids == [0] and len(r.warnings) == 1 and r.rows[0].image_png != secret_png


@pytest.mark.slow
def test_the_recordings_fuzz_finds_no_traceback_and_no_read_outside() -> None:
    from console.tools.fuzz_recordings import fuzz_recordings

    r = fuzz_recordings(examples=250, seed=0)
    assert r.examples == 250
    kinds = {part for outcome in r.outcomes for part in outcome.split(" / ")}
    assert kinds <= {"opened", "DatasetError", "UnsafeFile", "ModelCallError", "FreeGraspError",
                     "InvalidPose", *(f"{n} rows" for n in range(5))}, r.outcomes
    # it reaches both sides: recordings refused, and recordings read and exported
    assert sum(v for k, v in r.outcomes.items() if "DatasetError" in k) > 25, r.outcomes
    assert sum(v for k, v in r.outcomes.items() if k.startswith("opened")) > 25, r.outcomes
    assert sum(v for k, v in r.outcomes.items() if "1 rows" in k or "2 rows" in k) > 10
