"""The one error of model calls. Its message says what went wrong and what to do, and
never carries the API key (:func:`redact`)."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Literal

from scenes.errors import FreeGraspError

if TYPE_CHECKING:
    from pipeline.vlm.record import ModelCall

ErrorKind = Literal[
    "missing_package",  # the openai SDK is not installed
    "missing_key",  # no API key in the settings or the environment
    "bad_settings",  # a setting out of range (timeout, retries, URL ...)
    "bad_input",  # an image that is not (H, W, 3) uint8
    "auth",  # HTTP 401: the key was refused
    "permission",  # HTTP 403
    "not_found",  # HTTP 404: wrong base URL or model name
    "bad_request",  # HTTP 400 / 422 (after dropping the schema, when one was asked)
    "rate_limited",  # HTTP 429 after the SDK's retries
    "server_error",  # HTTP 5xx (or 408 / 409) after the SDK's retries
    "timeout",  # no answer within timeout_s (after the SDK's retries)
    "connection",  # refused, unresolvable, reset
    "not_json",  # HTTP 200 whose body is not JSON
    "bad_response",  # JSON, but not a chat completion
    "replay",  # --replay: no recorded answer for the request, or a damaged record file
    "other",
]

# what an OpenAI-style secret key looks like, for keys echoed back by a server
_KEY_LIKE = re.compile(r"\bsk-[A-Za-z0-9_\-]{8,}")
MIN_SECRET_CHARS = 8
"""Keys shorter than this (``"none"``, ``"EMPTY"``: local servers) are not secrets and are
not redacted, so ordinary words in answers stay intact."""


def redact(text: str, secret: str | None = None) -> str:
    """``text`` with ``secret`` (when it is at least ``MIN_SECRET_CHARS`` long) and anything
    shaped like an OpenAI key replaced by ``[redacted]``."""
    if secret and len(secret) >= MIN_SECRET_CHARS:
        text = text.replace(secret, "[redacted]")
    return _KEY_LIKE.sub("[redacted]", text)


class ModelCallError(FreeGraspError):
    """A model call that could not be made or answered. ``kind`` says which failure
    (:data:`ErrorKind`); ``call`` is the record of the failed call when one was attempted
    (request, latency, error text), so a step record can keep it."""

    def __init__(self, message: str, kind: ErrorKind = "other", call: ModelCall | None = None):
        super().__init__(message)
        self.kind: ErrorKind = kind
        self.call = call

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""
