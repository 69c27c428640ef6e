"""The ``freegrasp`` CLI: every subcommand explains itself; errors exit cleanly."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from console.cli import build_parser, main

COMMANDS = [["scenes", "build"], ["scenes", "show"], ["scenes", "generate"], ["bench", "scenes"],
            ["bench", "ik"], ["bench", "step"], ["bench", "pick"], ["bench", "console"], ["bench", "fuzz"], ["bench", "grounding"], ["bench", "clutter"], ["robot", "urdf"], ["train", "recognizer"], ["eval"], ["eval", "static"],
            ["run"], ["console"], ["annotations", "export"]]


@pytest.mark.parametrize("cmd", COMMANDS, ids=" ".join)
def test_help_explains_each_subcommand(cmd: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args([*cmd, "--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert f"usage: freegrasp {' '.join(cmd)}" in text and len(text) > 150


def test_entry_point_is_installed() -> None:
    exe = Path(sys.executable).with_name("freegrasp")
    r = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "scenes" in r.stdout and "console" in r.stdout


def test_dataset_errors_exit_2_with_a_message(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenes", "show", str(tmp_path / "missing"), "3", "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("freegrasp: error:") and "does not exist" in err


def test_generate_then_show(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenes", "generate", "--seed", "2", "--objects", "5", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "scene2" / "0_order.json").exists()
    assert main(["scenes", "show", str(tmp_path), "2", "--out", str(tmp_path / "s.png")]) == 0
    assert (tmp_path / "s.png").stat().st_size > 10_000


def test_console_refuses_remote_bind_without_flag() -> None:
    from console.access import AccessError, check_bind

    with pytest.raises(AccessError, match="--allow-remote"):
        check_bind("0.0.0.0", allow_remote=False)
    with pytest.warns(UserWarning, match="anyone who can reach it"):
        check_bind("0.0.0.0", allow_remote=True)
    check_bind("127.0.0.1", allow_remote=False)


def test_a_bad_fine_tuning_start_fails_before_any_rendering(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``train recognizer --init`` checks the file first: no crop cache is written."""
    data = tmp_path / "data"
    args = ["train", "recognizer", "--out", str(tmp_path / "w"), "--scenes", "4",
            "--data", str(data), "--init", str(tmp_path / "missing.safetensors")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "missing.safetensors: no weights file to fine-tune from (--init)" in err
    assert not list(data.glob("crops-*"))
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "recognizer", "--out", "w", "--lr", "0"])
    assert "must be a number > 0" in capsys.readouterr().err
    # a seed given twice (its scenes counted twice over) is refused before anything is written
    assert main(["train", "recognizer", "--out", str(tmp_path / "w"), "--scenes", "4",
                 "--data", str(data), "--seed", "1", "--add-seed", "2", "--add-seed", "1"]) == 2
    assert "seeds [1, 2, 1]: each seed once" in capsys.readouterr().err
    assert not list(data.glob("crops-*"))
