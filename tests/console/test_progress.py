"""Progress output: a bar that redraws itself on a terminal, plain lines in a log; and no
PyBullet banner lines in a command's output."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import pytest

from console.progress import ProgressPrinter


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_gets_plain_lines_and_a_terminal_a_bar() -> None:
    log = io.StringIO()
    p = ProgressPrinter("rendering", log, log_every=0.0)
    for k in range(4):
        p(k, 3, "scenes\x1b[31m")
    text = log.getvalue()
    assert "\r" not in text and "\x1b" not in text and "scenes\\x1b[31m" in text
    assert text.count("\n") == 4 and text.splitlines()[-1].startswith("rendering: 3/3")
    tty = Tty()
    q = ProgressPrinter("training", tty)
    for k in range(3):
        q(k, 2, "")
    out = tty.getvalue()
    assert out.count("\r") == 3 and out.endswith("\n") and "[" + "#" * 28 + "]" in out


def test_a_log_is_rate_limited() -> None:
    log = io.StringIO()
    p = ProgressPrinter("building", log, log_every=3600.0)
    for k in range(1, 50):
        p.line(f"scene {k}")
    assert log.getvalue().count("\n") == 1


@pytest.mark.slow
def test_no_pybullet_banner_in_the_output(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("freegrasp")
    r = subprocess.run([str(exe), "scenes", "generate", "--seed", "1", "--objects", "4",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    both = r.stdout + r.stderr
    assert "pybullet build time" not in both and "argv[0]" not in both, both
    assert r.stdout.startswith("wrote ")
