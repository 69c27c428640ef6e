"""Bad command lines and OS errors end in ``freegrasp: error: ...`` (or argparse's own
message) with exit status 2, before any work starts and with nothing half-written; text
from users is printed escaped; files follow the umask; sessions never share a folder."""

from __future__ import annotations

import datetime as dt
import json
import multiprocessing as mp
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from console.cli import main
from pipeline.records import Decision, Mark, Outcome, StageTimes, StepRecord
from scenes.freegraspdata import Scenario, write_parquet
from scenes.metagraspnet import encode_png


def _exit_code(argv: list[str]) -> int:
    """main()'s status, or argparse's (it exits 2 on a bad argument)."""
    try:
        return main(argv)
    except SystemExit as e:
        return int(e.code or 0)


@pytest.fixture(scope="module")
def scene_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("gen")
    assert main(["scenes", "generate", "--seed", "2", "--objects", "5", "--out", str(out)]) == 0
    return out


def _unwritable(tmp_path: Path) -> Path:
    """A folder this process cannot write in (root ignores modes: then sysfs)."""
    if os.geteuid() == 0:
        return Path("/sys")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    return ro


# ----------------------------------------------------------------------------- --out


def test_build_out_that_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("keep me")
    assert main(["scenes", "build", "--out", str(f), "--scenarios", "6"]) == 2
    assert f"{f}: exists and is not a folder" in capsys.readouterr().err
    assert f.read_text() == "keep me"
    assert main(["scenes", "build", "--out", str(f / "sub"), "--scenarios", "6"]) == 2
    assert f"{f} is a file, not a folder" in capsys.readouterr().err


def test_build_out_in_a_read_only_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ro = _unwritable(tmp_path)
    assert main(["scenes", "build", "--out", str(ro / "fg"), "--scenarios", "6"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"freegrasp: error: {ro / 'fg'}: cannot write there"), err
    assert not (ro / "fg").exists()


def test_build_on_a_corrupt_dataset_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "dataset.json").write_text('{"seed": 0, "scen')
    assert main(["scenes", "build", "--out", str(tmp_path), "--scenarios", "6"]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'dataset.json'}: not valid JSON" in err


def test_a_negative_seed_is_refused_and_writes_nothing(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fg"
    assert _exit_code(["scenes", "build", "--out", str(out), "--seed", "-1"]) == 2
    assert "a seed must be in 0.." in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("argv", [
    ["scenes", "build", "--out", "x", "--workers", "100000"],
    ["scenes", "build", "--out", "x", "--workers", "-4"],
    ["scenes", "build", "--out", "x", "--workers", "0"],
    ["scenes", "build", "--out", "x", "--scenarios", "0"],
    ["eval", "static", "--dataset", "x", "--out", "x", "--limit", "-1"],
    ["eval", "static", "--dataset", "x", "--out", "x", "--limit", "0"],
    ["eval", "static", "--dataset", "x", "--out", "x", "--workers", "0"],
    ["run", "--scene", "x", "--instruction", "y", "--max-steps", "-1"],
    ["run", "--dataset", "x", "--row", "-3"],
    ["scenes", "generate", "--out", "x", "--objects", "500"],
    ["console", "--port", "70000"],
    ["console", "--speed", "nan"],
    ["eval", "static", "--dataset", "x", "--out", "x", "--localizer", "molmo-v1"],
])
def test_out_of_range_arguments_exit_2(argv: list[str], tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err
    assert "error: argument" in err, err
    assert not (tmp_path / "x").exists()


def test_workers_name_the_cpu_count(capsys: pytest.CaptureFixture[str]) -> None:
    assert _exit_code(["scenes", "build", "--out", "x", "--workers", "100000"]) == 2
    assert f"this machine has {os.cpu_count()} CPUs" in capsys.readouterr().err


def test_show_out_that_is_a_folder(scene_root: Path, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenes", "show", str(scene_root), "2", "--out", str(tmp_path)]) == 2
    assert f"{tmp_path}: is a folder" in capsys.readouterr().err


def test_show_target_that_is_not_in_the_scene(scene_root: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.png"
    assert main(["scenes", "show", str(scene_root), "2", "--out", str(out), "--target", "999"]) == 2
    assert "scene 2 has no object 999; its objects are [1, 2, 3, 4, 5]" in capsys.readouterr().err
    assert not out.exists()


def test_an_os_error_mid_command_is_one_line(scene_root: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "ds"
    shutil.copytree(scene_root, root)
    (root / "scene2" / "0_rgb.png").unlink()
    (root / "scene2" / "0_rgb.png").mkdir()  # a folder where a file should be
    assert main(["scenes", "show", str(root), "2", "--out", str(tmp_path / "s.png")]) == 2
    err = capsys.readouterr().err
    assert err == f"freegrasp: error: {root / 'scene2' / '0_rgb.png'}: Is a directory\n", err


def _tiny_dataset(root: Path, rows: int = 3) -> Path:
    png = encode_png(np.zeros((8, 8, 3), np.uint8))
    write_parquet(root / "freegraspdata.parquet",
                  [Scenario(png, 0, 0, f"the cup {k}", (0,), "Easy", False, str(k))
                   for k in range(rows)])
    return root


def test_run_row_out_of_range(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ds = _tiny_dataset(tmp_path)
    assert main(["run", "--dataset", str(ds), "--row", "999"]) == 2
    assert "row 999 out of range; the dataset has 3 rows (0..2)" in capsys.readouterr().err


def test_run_target_that_is_not_in_the_scene(scene_root: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--scene", str(scene_root / "scene2"), "--instruction", "the cup",
                 "--target", "999"]) == 2
    assert "--target 999 is not an object of the scene" in capsys.readouterr().err


# ----------------------------------------------------------------------------- smaller ones


def test_control_characters_in_an_instruction_print_escaped() -> None:
    from console.run_episode import describe_step

    evil = "\x1b]0;owned\x07\x1b[2J the cup\r\u202e\nstep 1: forged"
    rec = StepRecord(0, evil, (Mark(1, (10.0, 20.0), "cup\x1b[31m"),),
                     Decision(None, "", False, f"invalid instruction: {evil!r} {evil}",
                              status="invalid_instruction"),
                     None, (), None, Outcome(False, reason="nothing \x1b[5m"), StageTimes())
    text = describe_step(rec)
    assert not any(ord(c) < 32 and c != "\n" for c in text) and "\u202e" not in text
    assert "\\x1b]0;owned\\x07" in text and "\\x1b[2J the cup\\r\\u202e\\nstep 1" in text
    assert "1=cup\\x1b[31m" in text
    assert len(text.splitlines()) == 6  # the step's own lines, none injected


def test_printable_leaves_ordinary_text_alone() -> None:
    from console.terminal import printable

    for s in ("the Rubik's cube on the top right", "la tazza blu", "c:\\data", "🙂 über"):
        assert printable(s) == s
    assert printable("a\nb") == "a\\nb" and printable("a\nb", keep_newlines=True) == "a\nb"
    assert printable("c:\\x\x1b") == "c:\\\\x\\x1b"  # unambiguous once something is escaped


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_written_files_follow_the_umask(umask: int, tmp_path: Path) -> None:
    code = ("import os, sys; os.umask(int(sys.argv[1], 8)); "
            "from scenes.files import atomic_write_json; atomic_write_json(sys.argv[2], {'a': 1})")
    path = tmp_path / "f.json"
    subprocess.run([sys.executable, "-c", code, oct(umask), str(path)], check=True, timeout=60)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    assert json.loads(path.read_text()) == {"a": 1}


@pytest.mark.slow
def test_a_generated_scene_is_readable_by_others_under_umask_022(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("freegrasp")
    subprocess.run([str(exe), "scenes", "generate", "--seed", "1", "--objects", "4", "--out",
                    str(tmp_path)], check=True, timeout=120, capture_output=True,
                   preexec_fn=lambda: os.umask(0o022))
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in (tmp_path / "scene1").iterdir()}
    assert modes and set(modes.values()) == {0o644}, modes


def _make_session(args: tuple[str, str]) -> str:
    from console.session import new_session_folder

    root, when = args
    return str(new_session_folder(root, dt.datetime.fromisoformat(when)))


@pytest.mark.slow
def test_two_consoles_in_the_same_second_get_two_session_folders(tmp_path: Path) -> None:
    when = "2026-12-16T10:20:30"
    with mp.get_context("spawn").Pool(2) as pool:
        folders = pool.map(_make_session, [(str(tmp_path), when)] * 4)
    assert len(set(folders)) == 4
    assert sorted(Path(f).name for f in folders) == ["20261216-102030", "20261216-102030-2",
                                                     "20261216-102030-3", "20261216-102030-4"]


def test_the_old_eval_command_line_names_its_new_spelling(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", "--dataset", "data/eval", "--limit", "5"]) == 2
    assert "`freegrasp eval --dataset D` is now `freegrasp eval static --dataset D --out " \
        "RUN_FOLDER`" in capsys.readouterr().err
