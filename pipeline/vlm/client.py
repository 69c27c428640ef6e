"""A thin client for OpenAI-compatible chat models (OpenAI, vLLM, Ollama's ``/v1``).

``VlmClient(settings).chat(user, image, system=..., schema=...)`` sends one chat
completion, the RGB image as a base64 PNG data URL in the first user turn, and returns a
:class:`~pipeline.vlm.record.ModelCall`. The ``openai`` SDK is imported on the first call
(``import pipeline`` works without it) and does the retrying: exponential backoff on
429 / 5xx, timeouts and dropped connections, ``settings.max_retries`` times. Every failure
becomes a :class:`~pipeline.vlm.errors.ModelCallError` whose ``kind`` names it and whose
``call`` records it:

=================================  =====================================================
401                                "auth": the key was refused
429, 5xx (after the retries)       "rate_limited", "server_error"
no answer within ``timeout_s``     "timeout"
refused / unreachable              "connection" (names the base URL)
HTTP 200, body not JSON            "not_json"
400 when a ``json_schema`` was     repeated once without it (``ModelCall.schema_dropped``);
asked                              a second 400 is "bad_request"
=================================  =====================================================

No message, log line or record holds the API key (:func:`~pipeline.vlm.errors.redact`
also masks a key that a server echoes back); SDK exceptions are not chained, since their
text is the server's.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np

from pipeline.vlm.errors import ErrorKind, ModelCallError, redact
from pipeline.vlm.image import encode_png, png_data_url, sha256_hex
from pipeline.vlm.record import ModelCall, ModelRequest, Turn
from pipeline.vlm.settings import VlmSettings

log = logging.getLogger(__name__)

MAX_SERVER_TEXT = 300
"""Characters of a server's error message quoted in ours."""


@dataclass(frozen=True)
class ResponseSchema:
    """A strict ``json_schema`` response format: ``name`` ([a-zA-Z0-9_-], as OpenAI
    requires) and a JSON Schema ``schema`` whose objects list every property as required
    and set ``additionalProperties: false`` (strict mode's rules)."""

    name: str
    schema: Mapping[str, Any] = field(default_factory=dict)

    def response_format(self) -> dict[str, Any]:
        return {"type": "json_schema",
                "json_schema": {"name": self.name, "schema": dict(self.schema), "strict": True}}


@runtime_checkable
class ChatModel(Protocol):
    """What the model backends call: :class:`VlmClient`, or a stand-in that answers from
    stored calls (replay)."""

    settings: VlmSettings

    def chat(self, user: str, image: np.ndarray | None = None, *, system: str | None = None,
             followups: Sequence[Turn] = (), schema: ResponseSchema | None = None) -> ModelCall: ...


def make_request(settings: VlmSettings, user: str, image: np.ndarray | None = None, *,
                 system: str | None = None, followups: Sequence[Turn] = (),
                 schema: ResponseSchema | None = None) -> tuple[ModelRequest, bytes | None]:
    """The record of a chat request (and the PNG bytes of ``image``) before it is sent:
    what :class:`VlmClient` sends and what a replay looks answers up by."""
    s = settings
    png = encode_png(image) if image is not None else None
    shape = np.shape(image)
    request = ModelRequest(
        s.model, s.public_base_url, system or None, str(user),
        tuple((r, str(t)) for r, t in followups),
        sha256_hex(png) if png is not None else None,
        (int(shape[1]), int(shape[0])) if png is not None else None,
        s.temperature, s.seed, s.max_tokens, schema.name if schema else None)
    return request, png


def _openai() -> Any:
    try:
        import openai
    except ImportError as err:
        raise ModelCallError("the openai package is missing, so no OpenAI-compatible model can "
                             "be called: pip install 'freegrasp[models]'",
                             "missing_package") from err
    return openai


class VlmClient:
    """One OpenAI-compatible model (see the module docstring). The SDK client is made on
    the first call and reused; :meth:`close` (or ``with``) releases its connections."""

    def __init__(self, settings: VlmSettings | None = None) -> None:
        self.settings = settings or VlmSettings()
        self._sdk: Any = None
        self._key: str | None = None

    def __repr__(self) -> str:
        return f"VlmClient({self.settings!r})"

    def __enter__(self) -> VlmClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._sdk is not None:
            self._sdk.close()
            self._sdk = None

    # ------------------------------------------------------------------ the call

    def chat(self, user: str, image: np.ndarray | None = None, *, system: str | None = None,
             followups: Sequence[Turn] = (), schema: ResponseSchema | None = None) -> ModelCall:
        """One chat completion: ``system`` prompt (None or "": none), the first user turn
        ``user`` with ``image`` (RGB (H, W, 3) uint8) attached, then ``followups``. Returns
        the call's record; raises :class:`ModelCallError` (with ``.call``) on failure."""
        s = self.settings
        request, png = make_request(s, user, image, system=system, followups=followups,
                                    schema=schema)
        t0 = time.perf_counter()
        sdk = self._client(request, t0)
        messages = _messages(request, png)
        request = self._redact_request(request)  # what is recorded, never what is sent
        kwargs: dict[str, Any] = {"model": s.model, "messages": messages,
                                  "temperature": s.temperature, "max_tokens": s.max_tokens}
        if s.seed is not None:
            kwargs["seed"] = s.seed
        dropped = False
        raw: Any = None
        openai = _openai()
        try:
            try:
                if schema is not None:
                    kwargs["response_format"] = schema.response_format()
                raw = sdk.chat.completions.with_raw_response.create(**kwargs)
            except openai.BadRequestError as err:
                if schema is None:
                    raise
                # a server without structured output (or with another schema dialect)
                log.info("%s refused the json_schema response format (HTTP 400: %s); "
                         "asking again without it", s.public_base_url,
                         self._redact(_server_message(err)))
                kwargs.pop("response_format")
                dropped = True
                raw = sdk.chat.completions.with_raw_response.create(**kwargs)
        except (openai.OpenAIError, json.JSONDecodeError) as err:
            kind, message = self._explain(err, openai)
            raise self._fail(request, t0, kind, message, dropped) from None
        call = self._read(request, raw, t0, dropped)
        log.debug("model call to %s (%s): %s tokens in, %s out, %.2f s, %d retries",
                  s.public_base_url, s.model, call.prompt_tokens, call.completion_tokens,
                  call.latency_s, call.retries)
        return call

    # ------------------------------------------------------------------ pieces

    def _client(self, request: ModelRequest, t0: float) -> Any:
        if self._sdk is None:
            openai = _openai()
            s = self.settings
            try:
                key = s.resolve_key()
            except ModelCallError as err:
                raise self._fail(request, t0, err.kind, str(err), False) from None
            self._key = key
            self._sdk = openai.OpenAI(api_key=key, base_url=s.base_url, timeout=s.timeout_s,
                                      max_retries=s.max_retries)
        return self._sdk

    def _redact(self, text: str) -> str:
        return redact(text, self._key)

    def _redact_request(self, r: ModelRequest) -> ModelRequest:
        texts = [r.system or "", r.user, *(t for _, t in r.followups)]
        if all(self._redact(t) == t for t in texts):
            return r
        return replace(r, system=self._redact(r.system) if r.system else r.system,
                       user=self._redact(r.user),
                       followups=tuple((role, self._redact(t)) for role, t in r.followups))

    def _fail(self, request: ModelRequest, t0: float, kind: ErrorKind, message: str,
              dropped: bool) -> ModelCallError:
        message = self._redact(message)
        call = ModelCall(request, latency_s=time.perf_counter() - t0, schema_dropped=dropped,
                         error=message, error_kind=kind)
        log.warning("model call to %s failed (%s): %s", request.base_url, kind, message)
        return ModelCallError(message, kind, call)

    def _read(self, request: ModelRequest, raw: Any, t0: float, dropped: bool) -> ModelCall:
        s = self.settings
        retries = int(getattr(raw, "retries_taken", 0) or 0)
        text = raw.text
        try:
            body = json.loads(text)
        except (json.JSONDecodeError, TypeError):
            snippet = self._redact(str(text)[:80])
            raise self._fail(
                request, t0, "not_json",
                f"the server's answer at {s.public_base_url} was not JSON (HTTP 200 with the "
                f"body {snippet!r}); is base_url an OpenAI-compatible API root (usually ending "
                f"in /v1)?", dropped) from None
        try:
            choice = body["choices"][0]
            message = choice.get("message") or {}
            content = message.get("content")
            if content is not None and not isinstance(content, str):
                content = json.dumps(content)
            refusal = message.get("refusal")
            usage = body.get("usage") or {}
            return ModelCall(
                request, self._redact(content) if content is not None else None,
                self._redact(str(refusal)) if refusal else None, choice.get("finish_reason"),
                _int_or_none(usage.get("prompt_tokens")),
                _int_or_none(usage.get("completion_tokens")),
                time.perf_counter() - t0, retries, dropped,
                served_model=str(body["model"]) if body.get("model") else None)
        except (KeyError, IndexError, TypeError, AttributeError):
            snippet = self._redact(str(text)[:80])
            raise self._fail(request, t0, "bad_response",
                             f"the server at {s.public_base_url} answered JSON that is not a chat "
                             f"completion (no choices[0].message): {snippet!r}", dropped) from None

    def _explain(self, err: BaseException, openai: Any) -> tuple[ErrorKind, str]:
        """The kind and message for an SDK failure (after the SDK's own retries)."""
        s = self.settings
        url, model, n = s.public_base_url, s.model, s.max_retries
        server = self._redact(_server_message(err))
        if isinstance(err, json.JSONDecodeError):
            return "not_json", (f"the server's answer at {url} was not JSON ({err.msg}); is "
                                f"base_url an OpenAI-compatible API root (usually ending in /v1)?")
        if isinstance(err, openai.AuthenticationError):
            return "auth", (f"the server at {url} refused the API key (HTTP 401: {server}); "
                            f"check {s.api_key_env} or api_key in the config")
        if isinstance(err, openai.PermissionDeniedError):
            return "permission", (f"the key may not use model {model!r} at {url} (HTTP 403: "
                                  f"{server})")
        if isinstance(err, openai.NotFoundError):
            return "not_found", (f"not found at {url} (HTTP 404: {server}); check that base_url "
                                 f"is the API root (usually ending in /v1) and the model name "
                                 f"{model!r}")
        if isinstance(err, openai.RateLimitError):
            return "rate_limited", (f"rate-limited by {url} (HTTP 429: {server}) after {n} "
                                    f"retries with backoff; wait, slow down or raise max_retries")
        if isinstance(err, openai.BadRequestError | openai.UnprocessableEntityError):
            return "bad_request", (f"the server at {url} rejected the request (HTTP "
                                   f"{err.status_code}: {server}); check that model {model!r} "
                                   f"exists there and takes images")
        if isinstance(err, openai.APIStatusError):
            return "server_error", (f"server error from {url} (HTTP {err.status_code}: {server}) "
                                    f"after {n} retries; try again later or raise max_retries")
        if isinstance(err, openai.APITimeoutError):
            return "timeout", (f"no answer from {url} within timeout_s={s.timeout_s} s (model "
                               f"{model!r}, {n} retries); raise timeout_s or check the server")
        if isinstance(err, openai.APIConnectionError):
            cause = err.__cause__
            why = f" ({type(cause).__name__}: {self._redact(str(cause))})" if cause else ""
            return "connection", (f"cannot reach the model server at {url}{why}; is it running "
                                  f"and is base_url right?")
        return "other", f"the model call to {url} failed: {type(err).__name__}: {server}"


def _messages(request: ModelRequest, png: bytes | None) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    if request.system:
        out.append({"role": "system", "content": request.system})
    content: list[dict[str, Any]] = [{"type": "text", "text": request.user}]
    if png is not None:
        content.append({"type": "image_url", "image_url": {"url": png_data_url(png)}})
    out.append({"role": "user", "content": content})
    out += [{"role": role, "content": text} for role, text in request.followups]
    return out


def _server_message(err: BaseException) -> str:
    """The server's own error message (its JSON ``error.message``) or the exception text."""
    body = getattr(err, "body", None)
    if isinstance(body, Mapping):  # the SDK unwraps {"error": {...}}; some servers do not nest
        inner = body.get("error")
        msg = inner.get("message") if isinstance(inner, Mapping) else body.get("message")
        if msg:
            return str(msg)[:MAX_SERVER_TEXT]
    return str(err)[:MAX_SERVER_TEXT]


def _int_or_none(x: Any) -> int | None:
    try:
        return int(x) if x is not None else None
    except (TypeError, ValueError):
        return None

