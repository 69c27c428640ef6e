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


@pytest.mark.slow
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


# ----------------------------------------------------------------------------- the token


def test_token_policy_accepts_the_query_or_the_cookie_only() -> None:
    p = AccessPolicy.for_bind("127.0.0.1", token="s3cret-token")
    assert p.token_refusal({}, "/") is not None
    assert p.token_refusal({}, "/?token=s3cret-token") is None
    assert p.token_refusal({}, "/?token=s3cret-tokeX") is not None
    assert p.token_refusal({"Cookie": "a=1; freegrasp_token=s3cret-token"}, "/assets/x.js") is None
    assert p.token_refusal({"Cookie": "freegrasp_token=nope"}, "/") is not None
    assert AccessPolicy.for_bind("127.0.0.1").token_refusal({}, "/") is None  # none needed
    for bad in ("short", "has space in it", "semi;colon=1"):
        with pytest.raises(AccessError, match="access token needs"):
            AccessPolicy.for_bind("127.0.0.1", token=bad)


def test_a_console_with_a_token_refuses_requests_without_it(tmp_path: Path) -> None:
    """No page, no asset and no WebSocket without the token; the page opened with it
    hands the browser a cookie that opens the rest."""
    from console.app import ConsoleApp
    from console.controller import Controller
    from console.session import SessionRecorder

    policy = AccessPolicy.for_bind("127.0.0.1", token="tok-1234567")
    app = ConsoleApp(Controller(recorder=SessionRecorder(tmp_path / "s")), port=0,
                     robot=False, policy=policy)
    try:
        assert app.url == f"http://127.0.0.1:{app.port}/?token=tok-1234567"

        def get(path: str, headers: dict[str, str] | None = None):
            c = http.client.HTTPConnection("127.0.0.1", app.port, timeout=10)
            c.request("GET", path, headers=headers or {})
            r = c.getresponse()
            return r.status, r.getheader("Set-Cookie"), r.read()

        status, cookie, body = get("/")
        assert status == 401 and cookie is None and b"needs its access token" in body
        status, cookie, body = get("/?token=tok-1234567")
        assert status == 200 and b"<html" in body.lower()
        assert cookie == "freegrasp_token=tok-1234567; HttpOnly; SameSite=Strict; Path=/"
        assert get("/", {"Cookie": "freegrasp_token=tok-1234567"})[0] == 200
        with pytest.raises(InvalidStatus) as err:
            _ws(app, f"http://127.0.0.1:{app.port}")
        assert err.value.response.status_code == 401 and not app.server.get_clients()
        with connect(f"ws://127.0.0.1:{app.port}/", subprotocols=[SUBPROTOCOL], open_timeout=10,
                     additional_headers={"Cookie": "freegrasp_token=tok-1234567"}):
            pass
    finally:
        app.close()


@pytest.mark.slow
def test_remote_mode_makes_and_prints_a_token(tmp_path: Path) -> None:
    """``--allow-remote`` without ``--token``: a fresh token in the printed address."""
    from console.app import free_port

    exe = str(Path(sys.executable).with_name("freegrasp"))
    session = tmp_path / "rec"
    (session).mkdir()
    (session / "steps.jsonl").write_text("")  # an (empty) recorded session: the review
    proc = subprocess.Popen([exe, "console", "--session", str(session), "--host", "0.0.0.0",
                             "--allow-remote", "--port", str(free_port())],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if "review ready" in line:
                break
        text = "".join(lines)
        assert "/?token=" in text, text
        token = text.split("/?token=")[1].split()[0]
        assert len(token) >= 20 and AccessPolicy.for_bind("0.0.0.0", token=token).token == token
    finally:
        proc.terminate()
        proc.wait(30)


def _raw(port: int, request: bytes) -> bytes:
    """The status line of the answer to a hand-written HTTP request."""
    import socket

    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(request)
        answer = b""
        while b"\r\n" not in answer:
            chunk = s.recv(4096)
            if not chunk:
                break
            answer += chunk
    return answer.split(b"\r\n", 1)[0]


@pytest.mark.parametrize(("extra", "why"), [
    (b"Host: evil.example\r\n", "2 Host headers"),
    (b"Cookie: freegrasp_token=\xe9t\xe9-1234\r\n", "Cookie header holds other than printable"),
    (b"Cookie: freegrasp_token=\xc3\xa9t\xc3\xa9\r\n", "Cookie header holds other than printable"),
    (b"Origin: http://127.0.0.1:PORT\r\nOrigin: http://evil.example\r\n", "2 Origin headers"),
])
def test_a_malformed_request_is_a_400_with_a_reason_in_the_log(
        tmp_path: Path, caplog: pytest.LogCaptureFixture, extra: bytes, why: str) -> None:
    """Two Host headers, or a non-ASCII cookie: 400 Bad Request and a log line saying why
    (they were HTTP 500s from an exception in the guard)."""
    from console.app import ConsoleApp
    from console.controller import Controller
    from console.session import SessionRecorder

    app = ConsoleApp(Controller(recorder=SessionRecorder(tmp_path / "s")), port=0, robot=False,
                     policy=AccessPolicy.for_bind("127.0.0.1", token="tok-1234567"))
    try:
        head = f"GET /?token=tok-1234567 HTTP/1.1\r\nHost: 127.0.0.1:{app.port}\r\n".encode()
        with caplog.at_level(logging.WARNING, logger="freegrasp.console.access"):
            status = _raw(app.port, head + extra.replace(b"PORT", str(app.port).encode())
                          + b"\r\n")
        assert status == b"HTTP/1.1 400 Bad Request", status
        assert any(why in r.getMessage() for r in caplog.records), caplog.text
        assert _raw(app.port, head + b"\r\n") == b"HTTP/1.1 200 OK"  # the good one still works
    finally:
        app.close()


def test_a_busy_port_is_refused_not_moved(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """viser moves on to the next free port without a word; the console refuses a busy
    ``--port`` at once (before anything heavy starts), and ``--port 0`` takes any."""
    import socket

    from console.access import check_port_free, guarded_viser_server
    from console.cli import main

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(AccessError, match=f"port {port} is in use on 127.0.0.1"):
            check_port_free("127.0.0.1", port)
        check_port_free("127.0.0.1", 0)
        assert main(["console", "--port", str(port), "--record", str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err
        assert f"port {port} is in use" in err and "--port 0" in err
        assert not (tmp_path / "r").exists()  # refused before a session folder was made
        with pytest.raises(AccessError, match=f"port {port} is in use"):
            guarded_viser_server("127.0.0.1", port, AccessPolicy.for_bind("127.0.0.1"))
