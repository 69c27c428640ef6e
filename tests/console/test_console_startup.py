"""``freegrasp console`` from the command line: URL printed, ready within 20 s, loopback
only unless asked, a clean stop on Ctrl+C or SIGTERM (also when started as a background
job); ``freegrasp bench console`` meets its targets."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from console.app import free_port

pytestmark = pytest.mark.subprocess  # starts consoles in subprocesses (make test-fast skips it)

EXE = str(Path(sys.executable).with_name("freegrasp"))


def _as_a_background_job() -> None:
    """What a shell does to ``cmd &`` without job control: SIGINT ignored, inherited."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM], ids=["ctrl_c", "term"])
def test_console_starts_serves_and_stops_on_ctrl_c_or_term(tmp_path: Path,
                                                           stop_signal: int) -> None:
    port = free_port()
    t0 = time.perf_counter()
    # faulthandler: a console that does not stop is aborted and dumps every thread's stack
    env = {**os.environ, "PYTHONFAULTHANDLER": "1"}
    proc = subprocess.Popen([EXE, "console", "--port", str(port), "--record", str(tmp_path / "s")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            preexec_fn=_as_a_background_job)
    lines: list[str] = []
    ready = None
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            if "console ready" in line or "started with errors" in line:
                ready = time.perf_counter() - t0
                break
        assert ready is not None, "".join(lines)
        text = "".join(lines)
        assert f"FreeGrasp console: http://127.0.0.1:{port}" in text
        assert "console ready" in text, text
        # the 20 s target is measured by `freegrasp bench console`; this only bounds a hang
        assert ready < 120.0, f"ready after {ready:.1f} s"
        with urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=10) as r:
            assert r.status == 200
        assert (tmp_path / "s" / "session.json").exists()
    finally:
        proc.send_signal(stop_signal)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGABRT)
            rest, _ = proc.communicate(timeout=30)
            pytest.fail(f"the console did not stop within 30 s of {stop_signal!r}; its output "
                        f"after 'ready', with the stacks at the abort:\n{rest[-20000:]}")
    assert proc.returncode in (0, 130), proc.returncode
    print(f"console ready after {ready:.1f} s")


def test_console_refuses_a_public_address_without_the_flag() -> None:
    r = subprocess.run([EXE, "console", "--host", "0.0.0.0", "--port", str(free_port())],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "--allow-remote" in r.stderr


@pytest.mark.slow
def test_bench_console_reports_its_figures() -> None:
    # a small scene and no browser timing here (tests/e2e times a new tab); in seed 4's
    # 5-object scene no free object is both named surely and graspable (its padlock reads as
    # a stapler), so the bench would time no pick: 6 objects
    r = subprocess.run([EXE, "bench", "console", "--repeats", "2", "--objects", "6",
                        "--no-browser", "--speed", "4"], capture_output=True, text=True,
                       timeout=300,
                       env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    # figures, not targets: the targets are judged from the benchmark's output
    assert out["decision"]["status"] == "ok" and out["speed"] == 4.0
    assert "placed" in out["pick"]
    for key in ("decision_shown_s", "animation_hz", "peak_rss_mb", "approve_to_motion_s",
                "bytes_run_step", "bytes_approve_execute", "new_tab_bytes"):
        assert out[key] > 0, key
    # the pick streams many small robot poses; a new tab gets the scene, not the history
    assert out["messages_approve_execute"] > 100
    assert out["new_tab_bytes"] < 4_000_000 and out["new_tab_why"] == "--no-browser"
    assert "a new tab" in r.stdout and "sent per step" in r.stdout
    print(r.stdout)


def test_console_row_needs_a_dataset(capsys: pytest.CaptureFixture[str]) -> None:
    from console.cli import main

    assert main(["console", "--row", "3", "--port", str(free_port())]) == 2
    assert "--row needs --dataset" in capsys.readouterr().err
