"""Where a model lives and how it is asked: ``VlmSettings``.

The API key comes from ``api_key`` (a config file) or else the environment variable named
by ``api_key_env`` (``OPENAI_API_KEY``). A local server started without a key (vLLM without
``--api-key``, Ollama) accepts any bearer token: say so explicitly with ``api_key="none"``
(:data:`NO_KEY`). The key is never part of ``repr``, :meth:`VlmSettings.to_json`, a
:class:`~pipeline.vlm.record.ModelCall` or an error message.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from urllib.parse import urlsplit, urlunsplit

from pipeline.vlm.errors import ModelCallError

OPENAI_BASE_URL = "https://api.openai.com/v1"
VLLM_BASE_URL = "http://localhost:8000/v1"
"""vLLM's default ``vllm serve`` address."""
NO_KEY = "none"
"""The ``api_key`` to give for a local server that takes any key."""


def public_url(url: str) -> str:
    """``url`` without user info, query or fragment: safe to log and to record."""
    parts = urlsplit(url)
    host = parts.hostname or ""
    if parts.port is not None:
        host = f"{host}:{parts.port}"
    return urlunsplit((parts.scheme, host, parts.path, "", ""))


@dataclass(frozen=True)
class VlmSettings:
    """One OpenAI-compatible chat model.

    ``base_url`` the API root (ends in ``/v1`` for OpenAI and vLLM); ``model`` its name on
    that server; ``api_key`` (hidden from ``repr``) or the variable ``api_key_env``;
    ``timeout_s`` [s] per HTTP attempt; ``max_retries`` the SDK's retries, with exponential
    backoff, on 408 / 409 / 429 / 5xx, timeouts and dropped connections; sampling
    ``temperature``, ``seed`` (None: not sent) and ``max_tokens`` of the answer."""

    base_url: str = OPENAI_BASE_URL
    model: str = "gpt-4o"
    api_key_env: str = "OPENAI_API_KEY"
    api_key: str | None = field(default=None, repr=False)
    timeout_s: float = 60.0
    max_retries: int = 2
    temperature: float = 0.0
    seed: int | None = 0
    max_tokens: int = 713

    def __post_init__(self) -> None:
        problems = []
        if not isinstance(self.base_url, str) or urlsplit(self.base_url).scheme not in (
                "http", "https") or not urlsplit(self.base_url).hostname:
            problems.append(f"base_url must be an http(s) URL such as {OPENAI_BASE_URL!r} or "
                            f"{VLLM_BASE_URL!r}, got {public_url(str(self.base_url))!r}")
        if not isinstance(self.model, str) or not self.model.strip():
            problems.append("model must name the model on the server, e.g. 'gpt-4o'")
        if not self.timeout_s > 0:
            problems.append(f"timeout_s must be > 0 [s], got {self.timeout_s}")
        if not isinstance(self.max_retries, int) or self.max_retries < 0:
            problems.append(f"max_retries must be an integer >= 0, got {self.max_retries!r}")
        if not 0.0 <= self.temperature <= 2.0:
            problems.append(f"temperature must be in [0, 2], got {self.temperature}")
        if not isinstance(self.max_tokens, int) or self.max_tokens < 1:
            problems.append(f"max_tokens must be an integer >= 1, got {self.max_tokens!r}")
        if self.seed is not None and not isinstance(self.seed, int):
            problems.append(f"seed must be an integer or None, got {self.seed!r}")
        if problems:
            raise ModelCallError("invalid model settings: " + "; ".join(problems), "bad_settings")

    @property
    def public_base_url(self) -> str:
        return public_url(self.base_url)

    @property
    def key_source(self) -> str:
        """Where the key would come from: "config", "env <NAME>" or "missing"."""
        if self.api_key:
            return "config"
        if os.environ.get(self.api_key_env):
            return f"env {self.api_key_env}"
        return "missing"

    def resolve_key(self) -> str:
        """The API key, or a :class:`ModelCallError` that says how to give one."""
        if self.api_key:
            return self.api_key
        key = os.environ.get(self.api_key_env, "")
        if key:
            return key
        raise ModelCallError(
            f"no API key for {self.public_base_url}: set the environment variable "
            f"{self.api_key_env} (export {self.api_key_env}=sk-...) or give api_key in the "
            f"config; a local server that takes any key (vLLM without --api-key) needs "
            f"api_key={NO_KEY!r}", "missing_key")

    def problems(self) -> list[str]:
        """Why a call could not start, without touching the network (for ``doctor``):
        a missing ``openai`` package or a missing key. Empty when usable."""
        out = []
        try:
            import openai  # noqa: F401
        except ImportError:
            out.append("the openai package is missing: pip install 'freegrasp[models]'")
        if self.key_source == "missing":
            out.append(f"no API key: set {self.api_key_env} or api_key in the config "
                       f"(api_key={NO_KEY!r} for a local server that takes any key)")
        return out

    def to_json(self) -> dict[str, object]:
        """The settings for a record: everything but the key (its source instead)."""
        return {"base_url": self.public_base_url, "model": self.model,
                "api_key_env": self.api_key_env, "key_source": self.key_source,
                "timeout_s": self.timeout_s, "max_retries": self.max_retries,
                "temperature": self.temperature, "seed": self.seed,
                "max_tokens": self.max_tokens}


SETTINGS_FIELDS = tuple(f.name for f in fields(VlmSettings))


def split_options(options: Mapping[str, object], config_fields: Iterable[str], backend: str,
                  defaults: Mapping[str, object] | None = None,
                  ) -> tuple[VlmSettings, dict[str, object]]:
    """Keyword options of a backend (from the CLI or a config file) -> its ``VlmSettings``
    (``defaults`` first, then the options named like its fields) and the rest, which must
    be ``config_fields``; an unknown option is a :class:`ModelCallError` listing the valid
    ones."""
    config_fields = tuple(config_fields)
    unknown = sorted(k for k in options if k not in SETTINGS_FIELDS and k not in config_fields)
    if unknown:
        raise ModelCallError(f"unknown option(s) {', '.join(map(repr, unknown))} for the "
                             f"{backend} backend; valid: "
                             f"{', '.join(SETTINGS_FIELDS + config_fields)}", "bad_settings")
    chosen = {**(defaults or {}), **{k: v for k, v in options.items() if k in SETTINGS_FIELDS}}
    settings = VlmSettings(**chosen)  # type: ignore[arg-type]
    return settings, {k: v for k, v in options.items() if k in config_fields}
