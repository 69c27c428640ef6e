"""Who may drive the console: a foreign Origin or Host is refused before viser sees it,
the console's own page still works, and the Dataset panel opens only allowed folders."""

from __future__ import annotations

import http.client
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest
import viser
from console_fakes import click
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from console.access import AccessError, AccessPolicy, DataRoots

SUBPROTOCOL = f"viser-v{viser.__version__}"


def _ws(app, origin: str | None):
    return connect(f"ws://127.0.0.1:{app.port}/", origin=origin, subprotocols=[SUBPROTOCOL],
                   open_timeout=10)


def test_a_websocket_from_another_origin_is_refused_and_presses_nothing(
        make_app, caplog: pytest.LogCaptureFixture) -> None:
    app = make_app()
    before = (app.ctl.proposal, app.ctl.step_id, len(app.ctl.timeline))
    with caplog.at_level(logging.WARNING, logger="freegrasp.console.access"), \
            pytest.raises(InvalidStatus) as err:
        _ws(app, "http://evil.example")
    assert err.value.response.status_code == 403
    assert b"Origin 'http://evil.example'" in err.value.response.body
    assert any("refused a WebSocket connection" in r.message and "evil.example" in r.message
               for r in caplog.records)
    assert not app.server.get_clients()
    assert (app.ctl.proposal, app.ctl.step_id, len(app.ctl.timeline)) == before


def test_the_console_s_own_origin_and_plain_programs_connect(make_app) -> None:
    app = make_app()
    for origin in (f"http://127.0.0.1:{app.port}", f"http://localhost:{app.port}", None):
        with _ws(app, origin) as ws:
            assert ws.recv(timeout=10)  # viser streams the scene to a connected client


def test_a_page_request_for_another_host_gets_no_page(make_app) -> None:
    app = make_app()

    def get(host: str) -> tuple[int, bytes]:
        c = http.client.HTTPConnection("127.0.0.1", app.port, timeout=10)
        c.putrequest("GET", "/", skip_host=True)
        c.putheader("Host", host)
        c.endheaders()
        r = c.getresponse()
        body = r.read()
        c.close()
        return r.status, body

    status, body = get(f"evil.example:{app.port}")  # a DNS-rebinding page
    assert status == 403 and b"<html" not in body.lower() and b"evil.example" in body
    assert get(f"127.0.0.1:{app.port + 1}")[0] == 403
    status, body = get(f"127.0.0.1:{app.port}")
    assert status == 200 and b"<html" in body.lower()
    assert get(f"localhost:{app.port}")[0] == 200


@pytest.mark.parametrize(("headers", "ok"), [
    ({"Host": "127.0.0.1:8080"}, True),
    ({"Host": "localhost:8080", "Origin": "http://localhost:8080"}, True),
    ({"Host": "[::1]:8080", "Origin": "http://[::1]:8080"}, True),
    ({"Host": "127.0.0.1:8080", "Origin": "http://evil.example"}, False),
    ({"Host": "127.0.0.1:8080", "Origin": "null"}, False),  # sandboxed frames, file://
    ({"Host": "127.0.0.1:8080", "Origin": "http://127.0.0.1:8080.evil.example"}, False),
    ({"Host": "127.0.0.1:8080", "Origin": "http://127.0.0.1:8080@evil.example"}, False),
    ({"Host": "127.0.0.1:8080", "Origin": "http://127.0.0.1:9999"}, False),
    ({"Host": "127.0.0.1:8080", "Origin": "ws://127.0.0.1:8080"}, False),
    ({"Host": "evil.example:8080"}, False),
    ({"Host": "127.0.0.1"}, False),  # port 80 implied
    ({"Host": "127.0.0.1:notaport"}, False),
    ({}, False),
])
def test_policy_on_loopback(headers: dict[str, str], ok: bool) -> None:
    why = AccessPolicy.for_bind("127.0.0.1").refusal(headers, 8080)
    assert (why is None) == ok, why


def test_remote_policy_names_its_public_addresses() -> None:
    p = AccessPolicy.for_bind("10.1.2.3", ["Robot.Lab"])
    assert p.refusal({"Host": "10.1.2.3:8080", "Origin": "http://robot.lab:8080"}, 8080) is None
    assert p.refusal({"Host": "robot.lab:8080"}, 8080) is None
    assert p.refusal({"Host": "other.lab:8080"}, 8080) is not None
    import socket

    wild = AccessPolicy.for_bind("0.0.0.0")
    assert socket.gethostname().lower() in wild.names and "127.0.0.1" in wild.names


# ----------------------------------------------------------------------------- folders


def test_data_roots_allow_only_what_lies_under_them(tmp_path: Path) -> None:
    (tmp_path / "data" / "fg").mkdir(parents=True)
    (tmp_path / "data" / "escape").symlink_to("/etc")
    roots = DataRoots.of([tmp_path / "data"])
    assert roots.resolve(tmp_path / "data" / "fg") == (tmp_path / "data" / "fg").resolve()
    for bad in ("/etc", tmp_path / "data" / "escape", tmp_path / "data" / ".." / "x", ""):
        with pytest.raises(AccessError):
            roots.resolve(bad)
    with pytest.raises(AccessError, match="--data-root"):
        roots.resolve("/etc")


def test_the_dataset_panel_refuses_a_folder_outside_the_roots(make_app) -> None:
    app = make_app()
    app.dataset.folder.value = "/etc"
    click(app.dataset.open)
    app.ctl.wait(30)
    assert app.ctl.dataset is None
    assert any("outside the folders this console may open" in body
               for _, _, _, body in app.notifications), list(app.notifications)


# ----------------------------------------------------------------------------- start-up


def test_a_refused_host_needs_no_heavy_imports() -> None:
    """The refusal comes before viser, torch or PyBullet are imported (it took 20-28 s)."""
    code = ("import sys; from console.cli import main; rc = main(['console', '--host', "
            "'10.9.8.7']); heavy = [m for m in ('viser', 'torch', 'pybullet', 'open3d') "
            "if m in sys.modules]; print(rc, heavy)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                       env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert r.stdout.strip() == "2 []", (r.stdout, r.stderr)
    assert "--allow-remote" in r.stderr


def test_console_needs_existing_data_roots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from console.cli import main

    assert main(["console", "--data-root", str(tmp_path / "missing")]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert main(["console", "--public-name", "robot.lab"]) == 2
    assert "--allow-remote" in capsys.readouterr().err
