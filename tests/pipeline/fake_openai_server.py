"""A real local HTTP server that speaks enough of the OpenAI chat-completions protocol for
the model backends' tests: it records every request and answers from a scripted queue.

Start it as a context manager; ``base_url`` points the ``openai`` SDK at it::

    with FakeOpenAIServer() as server:
        server.script(chat_reply('{"mark_id": 2, ...}'), error_reply(429, "slow down"))
        ...
        server.requests[0].body["messages"]

Nothing is reached outside 127.0.0.1; the port is chosen by the OS (port 0).
"""

from __future__ import annotations

import base64
import json
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import cv2
import numpy as np


@dataclass(frozen=True)
class Reply:
    """One scripted answer: HTTP ``status``, ``body`` (bytes as they are, anything else as
    JSON), extra ``headers``, and ``delay_s`` [s] to wait before answering (a timeout)."""

    status: int = 200
    body: Any = None
    headers: tuple[tuple[str, str], ...] = ()
    delay_s: float = 0.0


@dataclass(frozen=True)
class Recorded:
    """One request the server received: path, headers (lower-case names) and JSON body."""

    path: str
    headers: dict[str, str]
    body: dict[str, Any]

    @property
    def messages(self) -> list[dict[str, Any]]:
        return list(self.body.get("messages", []))

    def texts(self) -> list[str]:
        """Every text part of every message, in order."""
        out = []
        for m in self.messages:
            content = m.get("content")
            if isinstance(content, str):
                out.append(content)
            elif isinstance(content, list):
                out += [p["text"] for p in content if p.get("type") == "text"]
        return out

    def image_urls(self) -> list[str]:
        return [p["image_url"]["url"] for m in self.messages
                if isinstance(m.get("content"), list)
                for p in m["content"] if p.get("type") == "image_url"]

    def images(self) -> list[np.ndarray]:
        """The images sent, decoded from their base64 PNG data URLs, as RGB (H, W, 3)."""
        out = []
        for url in self.image_urls():
            head, b64 = url.split(",", 1)
            assert head == "data:image/png;base64", head
            bgr = cv2.imdecode(np.frombuffer(base64.b64decode(b64), np.uint8), cv2.IMREAD_COLOR)
            out.append(bgr[..., ::-1].copy())
        return out


def chat_reply(content: str | None, *, finish_reason: str = "stop", refusal: str | None = None,
               prompt_tokens: int = 120, completion_tokens: int = 17,
               headers: tuple[tuple[str, str], ...] = (), delay_s: float = 0.0) -> Reply:
    """A 200 chat completion whose single choice says ``content``."""
    body = {
        "id": "chatcmpl-fake", "object": "chat.completion", "created": 1_700_000_000,
        "model": "fake-model",
        "choices": [{"index": 0, "finish_reason": finish_reason,
                     "message": {"role": "assistant", "content": content, "refusal": refusal}}],
        "usage": {"prompt_tokens": prompt_tokens, "completion_tokens": completion_tokens,
                  "total_tokens": prompt_tokens + completion_tokens},
    }
    return Reply(200, body, headers, delay_s)


def error_reply(status: int, message: str, *, headers: tuple[tuple[str, str], ...] = (),
                param: str | None = None) -> Reply:
    """An OpenAI-style error body with HTTP ``status``."""
    return Reply(status, {"error": {"message": message, "type": "invalid_request_error",
                                    "param": param, "code": None}}, headers)


# 429 and 5xx replies carry this so the SDK's backoff between retries is 10 ms, not 0.5 s
FAST_RETRY = (("retry-after-ms", "10"),)


@dataclass
class FakeOpenAIServer:
    """The fake server (see the module docstring). Unscripted requests get
    ``responder(request)`` when one is given, else a 500 that says so, so a test that sends
    more requests than it scripted fails loudly."""

    requests: list[Recorded] = field(default_factory=list)
    responder: Callable[[Recorded], Reply] | None = None

    def __post_init__(self) -> None:
        self._queue: deque[Reply] = deque()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ control

    def script(self, *replies: Reply) -> None:
        with self._lock:
            self._queue.extend(replies)

    @property
    def pending(self) -> int:
        with self._lock:
            return len(self._queue)

    @property
    def base_url(self) -> str:
        assert self._httpd is not None, "start the server first (use it as a context manager)"
        return f"http://127.0.0.1:{self._httpd.server_address[1]}/v1"

    def __enter__(self) -> FakeOpenAIServer:
        server = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                server._handle(self)

            def log_message(self, format: str, *args: Any) -> None:  # keep test output clean
                pass

        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._httpd.daemon_threads = True
        self._httpd.block_on_close = False
        self._thread = threading.Thread(target=self._httpd.serve_forever,
                                        kwargs={"poll_interval": 0.05}, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()  # wakes handlers sleeping in a delay
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    # ------------------------------------------------------------------ serving

    def _handle(self, h: BaseHTTPRequestHandler) -> None:
        n = int(h.headers.get("Content-Length") or 0)
        raw = h.rfile.read(n) if n else b""
        try:
            body = json.loads(raw) if raw else {}
        except json.JSONDecodeError:
            body = {"_unparsed": raw.decode("utf-8", "replace")}
        with self._lock:
            self.requests.append(Recorded(h.path, {k.lower(): v for k, v in h.headers.items()},
                                          body))
            if self._queue:
                reply = self._queue.popleft()
            elif self.responder is not None:
                reply = self.responder(self.requests[-1])
            else:
                reply = error_reply(500, "fake server: no scripted reply left for request "
                                    f"{len(self.requests)}")
        if reply.delay_s and self._stop.wait(reply.delay_s):
            return
        data = reply.body if isinstance(reply.body, bytes) else json.dumps(reply.body).encode()
        try:
            h.send_response(reply.status)
            h.send_header("Content-Type", "application/json")
            h.send_header("Content-Length", str(len(data)))
            for k, v in reply.headers:
                h.send_header(k, v)
            h.end_headers()
            h.wfile.write(data)
        except (BrokenPipeError, ConnectionResetError):  # the client gave up (a timeout test)
            pass
