"""What the console sends its browsers, in bytes: per action, and the whole state a new
tab receives on connecting.

Both use viser's own message serializer (the one it writes ``.viser`` recordings with):
:class:`ByteMeter` registers one on the server's websocket layer for the duration of a
``with`` block and counts every message queued for the browsers (scene and GUI), and
:func:`state_bytes` replays the server's persistent message buffer (what a tab that
connects now is sent) through one. A message counts as its msgpack metadata plus its
binary arrays, before the websocket's own compression. These read two private members of
viser (``_websock_server`` and the serializer's message lists): viser has no public byte
count.
"""

from __future__ import annotations

from typing import Any


def _size(serializer: Any) -> tuple[int, int]:
    """(messages, bytes) recorded by a viser StateSerializer."""
    import msgspec

    meta = sum(len(msgspec.msgpack.encode(d)) for _, d in serializer._messages)
    binary = sum(b.nbytes for b in serializer._binary_buffers)
    return len(serializer._messages), meta + binary


class ByteMeter:
    """``with ByteMeter(server) as m: ...`` then ``m.messages``, ``m.bytes``."""

    def __init__(self, server: Any) -> None:
        self.server = server
        self.messages = 0
        self.bytes = 0
        self._ser: Any = None

    def __enter__(self) -> ByteMeter:
        ws = self.server._websock_server
        self._ser = ws.get_message_serializer(filter=lambda _message: True)
        return self

    def __exit__(self, *exc: object) -> None:
        ws = self.server._websock_server
        with ws._record_lock:
            if self._ser in ws._record_handles:
                ws._record_handles.remove(self._ser)
        self.messages, self.bytes = _size(self._ser)


def state_bytes(server: Any) -> tuple[int, int]:
    """(messages, bytes) a browser tab connecting now is sent: the server's persistent
    scene and GUI state."""
    ws = server._websock_server
    buffer = ws._broadcast_buffer
    ser = ws.get_message_serializer(filter=lambda _message: True)
    with ws._record_lock:
        ws._record_handles.remove(ser)
    with buffer.buffer_lock:
        messages = list(buffer.message_from_id.values())
    for message in messages:
        ser._insert_message(message)
    return _size(ser)


def new_tab_seconds(url: str, timeout: float = 180.0, browser: Any = None) -> dict[str, Any]:
    """Open ``url`` in headless Chromium (Debian's, driven by Playwright, when both are
    installed; or in ``browser``, a Playwright browser already running) and time how long
    the page takes to receive the console's state over its WebSocket (``seconds``: until
    the last frame of it, once a second passes with nothing new) and then render two frames
    (``rendered_s``, software WebGL). ``{"seconds": None, "why": ...}`` when no browser is
    available."""
    if browser is not None:
        return _time_tab(browser, url, timeout)
    from pathlib import Path

    chromium = Path("/usr/bin/chromium")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return {"seconds": None, "why": "playwright is not installed (the dev extra)"}
    if not chromium.exists():
        return {"seconds": None, "why": f"{chromium} is not installed"}
    args = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
            "--disable-dev-shm-usage"]
    with sync_playwright() as p:
        launched = p.chromium.launch(executable_path=str(chromium), headless=True, args=args)
        try:
            return _time_tab(launched, url, timeout)
        finally:
            launched.close()


def _time_tab(browser: Any, url: str, timeout: float) -> dict[str, Any]:
    import time

    received = {"bytes": 0, "last": 0.0}

    def on_ws(ws: Any) -> None:
        def frame(payload: Any) -> None:
            received["bytes"] += len(payload)
            received["last"] = time.perf_counter()
        ws.on("framereceived", frame)

    page = browser.new_page(viewport={"width": 1200, "height": 760})
    try:
        page.on("websocket", on_ws)
        t0 = time.perf_counter()
        page.goto(url, timeout=timeout * 1000)
        while time.perf_counter() - t0 < timeout:
            last = received["last"]
            if last and time.perf_counter() - last > 1.0:
                break
            page.wait_for_timeout(50)  # Playwright delivers events only inside its calls
        shown = (received["last"] or time.perf_counter()) - t0
        t_frames = time.perf_counter()
        page.evaluate("new Promise(r => requestAnimationFrame(() => "
                      "requestAnimationFrame(r)))")
        frames = time.perf_counter() - t_frames
        return {"seconds": round(shown, 2), "rendered_s": round(shown + frames, 2),
                "bytes_received": received["bytes"], "software_webgl": True}
    finally:
        page.close()
