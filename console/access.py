"""Who may drive the console: the address it binds, the ``Origin`` and ``Host`` of every
request, and the folders its dataset panel may open.

The console moves a robot, and a browser runs scripts from every page the operator has
open. viser itself accepts a WebSocket from any ``Origin`` and serves its page for any
``Host``, so a script on ``http://evil.example`` (or a DNS-rebinding page whose name points
at 127.0.0.1) could connect and press Execute. :func:`guarded_viser_server` starts viser
with a request filter in front of its own: a request whose ``Host`` is not the console's
own address, or whose ``Origin`` (sent by browsers on every WebSocket and cross-site
request) is not the console's own page, gets ``403 Forbidden`` and a log line, and never
reaches viser. Programs that send no ``Origin`` (a local script, a test client) are let
through: they are not browsers, and could open the port directly anyway.

With an access ``token`` (``--allow-remote`` makes one, or ``--token`` gives it; viser
has no authentication of its own) every request must also carry it: the page is opened
as ``http://HOST:PORT/?token=...`` (the address the console prints), whose response sets
an HttpOnly, SameSite=Strict cookie that the page's own assets and its WebSocket then
carry. A request with neither gets ``401 Unauthorized`` and a page that says how to get
in, and never reaches viser: no scene, no controls.

This module imports nothing heavy at import time, so ``freegrasp console --host ...``
refuses a bad address at once.
"""

from __future__ import annotations

import contextlib
import http
import logging
import os
import socket
import threading
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import urlsplit

from scenes.errors import FreeGraspError

if TYPE_CHECKING:
    import viser

log = logging.getLogger("freegrasp.console.access")

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
WILDCARD_HOSTS = ("0.0.0.0", "::", "")


class AccessError(FreeGraspError):
    """A bind address, request or folder the console refuses; the message says what to do."""


def check_bind(host: str, allow_remote: bool) -> None:
    """Refuse to bind beyond loopback unless ``allow_remote``: the console moves a robot."""
    if host in LOOPBACK_HOSTS:
        return
    if not allow_remote:
        raise AccessError(f"refusing to listen on {host!r}: the console controls a robot. "
                          "Pass --allow-remote to bind beyond loopback.")
    warnings.warn(f"listening on {host}: anyone who can reach it can drive the robot",
                  stacklevel=2)


def check_port_free(host: str, port: int) -> None:
    """Refuse a ``port`` another program listens on at ``host`` (viser would move on to the
    next one without a word, and the operator would open the other program); 0 (any free
    port) always passes."""
    if port == 0:
        return
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host or None, port,
                                                             type=socket.SOCK_STREAM)[0]
        with socket.socket(family, kind, proto) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as asyncio binds
            probe.bind(address)
    except OSError as err:
        raise _port_in_use(host, port, err.strerror or str(err)) from None


def _port_in_use(host: str, port: int, why: str) -> AccessError:
    return AccessError(f"port {port} is in use on {host or 'every address'} ({why}; another "
                       "console?): give another --port, or --port 0 for any free one")


# ----------------------------------------------------------------------------- requests


def _bare(name: str) -> str:
    return name.strip().strip("[]").lower()


TOKEN_COOKIE = "freegrasp_token"
TOKEN_PARAM = "token"


def new_token() -> str:
    """A fresh secret access token (128 random bits, URL-safe)."""
    import secrets

    return secrets.token_urlsafe(16)


@dataclass(frozen=True)
class AccessPolicy:
    """The host names (lowercase, IPv6 without brackets) a request's ``Host`` and
    ``Origin`` may carry; the port must be the console's own. ``token``: the secret
    every request must carry (query ``?token=`` or the cookie it sets), None for none."""

    names: frozenset[str]
    token: str | None = None

    def __post_init__(self) -> None:
        if self.token is not None and (len(self.token) < 8 or not all(
                c.isalnum() or c in "-_" for c in self.token)):
            raise AccessError("an access token needs at least 8 characters, letters, digits, "
                              "'-' or '_' only (leave --token out to have one made)")

    @classmethod
    def for_bind(cls, host: str, public_names: Iterable[str] = (),
                 token: str | None = None) -> AccessPolicy:
        """Loopback names always; the bind address itself; for a wildcard bind, this
        machine's host name and addresses; and ``public_names`` (``--public-name``).
        ``token``: see the class."""
        names = {*LOOPBACK_HOSTS, *(_bare(n) for n in public_names)}
        if host not in WILDCARD_HOSTS:
            names.add(_bare(host))
        else:
            hostname = socket.gethostname()
            names |= {_bare(hostname), _bare(socket.getfqdn())}
            with contextlib.suppress(OSError):  # no resolver: the names above still hold
                names |= {_bare(str(info[4][0])) for info in socket.getaddrinfo(hostname, None)}
        names.discard("")
        return cls(frozenset(names), token)

    @staticmethod
    def malformation(headers: Mapping[str, str], path: str) -> str | None:
        """Why a request is malformed (answered ``400 Bad Request``): a ``Host``,
        ``Origin`` or ``Cookie`` header given twice, or one of them, or the path, holding
        other than printable ASCII (browsers send neither); None when it is well formed."""
        for name in GUARDED_HEADERS:
            values = _values(headers, name)
            if len(values) > 1 and name != "Cookie":
                return f"the request names {len(values)} {name} headers"
            if any(not _printable_ascii(v) for v in values):
                return f"its {name} header holds other than printable ASCII"
        if not _printable_ascii(path):
            return "its path holds other than printable ASCII"
        return None

    def token_refusal(self, headers: Mapping[str, str], path: str) -> str | None:
        """Why a request without the right token is refused; None when it carries it (or
        no token is needed)."""
        if self.token is None:
            return None
        import hmac

        given = [self.token_in_query(path)]
        for part in "; ".join(_values(headers, "Cookie")).split(";"):
            name, _, value = part.strip().partition("=")
            if name == TOKEN_COOKIE:
                given.append(value)
        if any(g is not None and hmac.compare_digest(g.encode("utf-8", "surrogateescape"),
                                                     self.token.encode()) for g in given):
            return None
        return ("this console needs its access token: open the address it printed when it "
                "started (http://HOST:PORT/?token=...), or ask its operator for it")

    @staticmethod
    def token_in_query(path: str) -> str | None:
        from urllib.parse import parse_qs

        values = parse_qs(urlsplit(path).query).get(TOKEN_PARAM)
        return values[0] if values else None

    def refusal(self, headers: Mapping[str, str], port: int) -> str | None:
        """Why a request with these headers, arriving on local ``port``, is refused; None
        when it may pass."""
        host = headers.get("Host")
        if host is None:
            return "the request names no Host"
        if not self._is_ours(host, "http", port):
            return f"Host {host!r} is not this console's address ({self._example(port)})"
        origin = headers.get("Origin")
        if origin is not None and not self._is_origin_ours(origin, port):
            return (f"Origin {origin!r} is not this console's page ({self._example(port)}); "
                    "another web page tried to drive the robot")
        return None

    def _is_origin_ours(self, origin: str, port: int) -> bool:
        parts = urlsplit(origin)
        if parts.scheme not in ("http", "https") or parts.path not in ("", "/"):
            return False
        return self._is_ours(parts.netloc, parts.scheme, port)

    def _is_ours(self, netloc: str, scheme: str, port: int) -> bool:
        try:
            parts = urlsplit(f"//{netloc}")
            given = parts.port
        except ValueError:
            return False
        if parts.hostname is None or parts.username is not None:
            return False
        default = 443 if scheme == "https" else 80
        return _bare(parts.hostname) in self.names and (given or default) == port

    def _example(self, port: int) -> str:
        return f"http://127.0.0.1:{port}"


GUARDED_HEADERS = ("Host", "Origin", "Cookie")
"""The headers the guard reads: each must be well formed (:meth:`AccessPolicy.malformation`)."""


def _values(headers: Mapping[str, str], name: str) -> list[str]:
    """Every value of header ``name`` (websockets' ``Headers`` may hold several; a plain
    mapping, as the tests use, one)."""
    get_all = getattr(headers, "get_all", None)
    if get_all is not None:
        return [str(v) for v in get_all(name)]
    value = headers.get(name)
    return [] if value is None else [str(value)]


def _printable_ascii(text: str) -> bool:
    return all(" " <= c <= "~" or c == "\t" for c in text)


def page_url(host: str, port: int, policy: AccessPolicy) -> str:
    """The address a browser opens the console at (with its token, if it has one)."""
    name = f"[{host}]" if ":" in host else host
    return f"http://{name}:{port}" + (f"/?{TOKEN_PARAM}={policy.token}" if policy.token else "")


def _chain(policy: AccessPolicy, inner: Any) -> Any:
    """A websockets ``process_request`` that applies ``policy`` and then ``inner``."""

    def process_request(connection: Any, request: Any) -> Any:
        port = int(connection.local_address[1])
        why = policy.malformation(request.headers, request.path)
        status = http.HTTPStatus.BAD_REQUEST
        if why is None:
            why = policy.refusal(request.headers, port)
            status = http.HTTPStatus.FORBIDDEN
        if why is None:
            why = policy.token_refusal(request.headers, request.path)
            status = http.HTTPStatus.UNAUTHORIZED
        if why is not None:
            kind = "WebSocket connection" if request.headers.get("Upgrade", "").lower() == \
                "websocket" else f"page request {urlsplit(request.path).path!r}"
            log.warning("refused a %s from %s: %s", kind, _peer(connection), why)
            return connection.respond(status, f"FreeGrasp console: request refused: {why}\n")
        return inner(connection, request) if inner is not None else None

    return process_request


def _set_token_cookie(policy: AccessPolicy, inner: Any) -> Any:
    """A websockets ``process_response`` that runs ``inner`` and then hands a page opened
    with the right ``?token=`` the cookie its assets and WebSocket then carry."""

    def process_response(connection: Any, request: Any, response: Any) -> Any:
        replaced = inner(connection, request, response) if inner is not None else None
        final = replaced if replaced is not None else response
        given = policy.token_in_query(request.path)
        if policy.token is not None and given == policy.token and final.status_code < 400:
            final.headers["Set-Cookie"] = (f"{TOKEN_COOKIE}={policy.token}; HttpOnly; "
                                           "SameSite=Strict; Path=/")
        return replaced

    return process_response


def _peer(connection: Any) -> str:
    try:
        return str(connection.remote_address[0])
    except (AttributeError, IndexError, TypeError):
        return "an unknown peer"


_SERVE_LOCK = threading.Lock()


def guarded_viser_server(host: str, port: int, policy: AccessPolicy) -> viser.ViserServer:
    """A started ``viser.ViserServer`` whose every HTTP and WebSocket request passes
    ``policy`` first.

    viser builds its websockets server inside its own thread and exposes no request hook,
    so the filter is put in by wrapping ``websockets.asyncio.server.serve`` while (and
    only while) this server starts; a lock keeps two starts from overlapping. If viser
    stops serving through that function, the console refuses to start rather than run
    without the guard.
    """
    import viser
    import websockets.asyncio.server as ws_server

    original = ws_server.serve
    installed: list[bool] = []

    def serve(*args: Any, **kwargs: Any) -> Any:
        installed.append(True)
        kwargs["process_request"] = _chain(policy, kwargs.get("process_request"))
        kwargs["process_response"] = _set_token_cookie(policy, kwargs.get("process_response"))
        return original(*args, **kwargs)

    with _SERVE_LOCK:
        ws_server.serve = serve  # type: ignore[assignment]
        try:
            server = viser.ViserServer(host=host, port=port, verbose=False)
        finally:
            ws_server.serve = original  # type: ignore[assignment]
    if not installed:
        server.stop()
        raise AccessError(f"viser {viser.__version__} did not start its server through "
                          "websockets.asyncio.server.serve, so the console's Origin/Host "
                          "guard could not be installed; refusing to serve the robot unguarded")
    moved_to = server.get_port()
    if moved_to != port:  # viser moves on to the next free port by itself
        server.stop()
        raise _port_in_use(host, port, f"viser would have moved to port {moved_to}")
    return server


# ----------------------------------------------------------------------------- folders


@dataclass(frozen=True)
class DataRoots:
    """The folders (and everything under them) the console may open datasets from."""

    roots: tuple[Path, ...]

    @classmethod
    def of(cls, folders: Iterable[Path | str]) -> DataRoots:
        return cls(tuple(Path(os.path.realpath(Path(f).expanduser())) for f in folders))

    def resolve(self, text: Path | str) -> Path:
        """``text`` as a real path (relative to the working directory), if it lies under
        one of the roots; else :class:`AccessError` naming the roots."""
        if not str(text).strip():
            raise AccessError("type a dataset folder first")
        path = Path(os.path.realpath(Path(text).expanduser()))
        if any(path == r or path.is_relative_to(r) for r in self.roots):
            return path
        allowed = ", ".join(str(r) for r in self.roots) or "none"
        raise AccessError(f"{text}: outside the folders this console may open ({allowed}); "
                          "restart it with --data-root DIR to allow another")

    def with_folder(self, folder: Path | str) -> DataRoots:
        return DataRoots((*self.roots, *DataRoots.of([folder]).roots))
