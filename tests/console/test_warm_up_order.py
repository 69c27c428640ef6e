"""The console shows its first scene while torch is still being imported: the scene job
(generation, physics settle, drawing in viser) must not touch scipy's array-checked
functions, which fail on a half-imported torch (a module object without ``Tensor`` yet)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytestmark = pytest.mark.subprocess  # a subprocess: the fake torch must not leak into others

SCRIPT = textwrap.dedent("""
    import sys, types
    sys.modules["torch"] = types.ModuleType("torch")  # what another thread sees mid-import
    from pathlib import Path
    from console.app import ConsoleApp
    from console.controller import Controller
    from console.session import SessionRecorder
    from pipeline.backends import BackendChoice

    ctl = Controller(BackendChoice(), SessionRecorder(Path(sys.argv[1])), speed=0.0)
    app = ConsoleApp(ctl, "127.0.0.1", 0, seed=0)
    try:
        app.start(3, 4, None, None, None)
        assert ctl.wait(120)
        ctl.wait_backends(120)
        for _, level, title, body in app.notifications:
            print(f"NOTE {level} {title}: {body}")
        print("SCENE", ctl.obs is not None)
    finally:
        app.close()
""")


def test_the_scene_is_shown_while_torch_is_half_imported(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path / "session")],
                       capture_output=True, text=True, timeout=300)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-4000:]
    assert "SCENE True" in r.stdout, out[-4000:]
    assert "AttributeError" not in out, out[-4000:]
    notes = [ln for ln in r.stdout.splitlines() if ln.startswith("NOTE ")]
    assert any("Console ready" in n for n in notes), notes
    # the backends do fail here (the fake torch has no nn): that is the warm-up's own
    # report, after the scene; the scene job itself reported nothing
    assert [n for n in notes if n.startswith("NOTE error") or n.startswith("NOTE warning")
            if "Backends failed to start" not in n] == [], notes
