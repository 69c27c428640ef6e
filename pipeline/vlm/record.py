"""The record of one model call: what was asked (``ModelRequest``) and what came back
(``ModelCall``). Frozen, JSON round-trip (``to_json`` / ``from_json``), and free of the API
key: the image is kept by its PNG's SHA-256, the base URL without user info or query."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from typing import Any, Literal

Role = Literal["user", "assistant"]
Turn = tuple[Role, str]
"""A message after the first user turn (a retry: the model's answer, then a correction)."""


@dataclass(frozen=True)
class ModelRequest:
    """One chat request. ``system`` prompt (None: no system message), ``user`` the first
    user turn's text (the image goes with it), ``followups`` the turns after it,
    ``image_sha256`` of the PNG bytes sent and ``image_size`` (width, height) [px] (None
    when no image), ``schema_name`` of the strict ``json_schema`` response format asked for
    (None: free text)."""

    model: str
    base_url: str
    system: str | None
    user: str
    followups: tuple[Turn, ...] = ()
    image_sha256: str | None = None
    image_size: tuple[int, int] | None = None
    temperature: float = 0.0
    seed: int | None = 0
    max_tokens: int = 713
    schema_name: str | None = None

    @property
    def schema_asked(self) -> bool:
        return self.schema_name is not None

    def fingerprint(self) -> str:
        """SHA-256 of everything that shapes the answer (not the base URL): the key under
        which a stored answer can stand in for this request."""
        d = self.to_json()
        d.pop("base_url")
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["followups"] = [list(t) for t in self.followups]
        d["image_size"] = list(self.image_size) if self.image_size else None
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ModelRequest:
        """The request of :meth:`to_json`; a value of another type (a damaged or foreign
        record) is a TypeError naming it."""
        _typed(d, {"system": (str,), "image_sha256": (str,), "seed": (int,),
                   "schema_name": (str,)})
        size = d.get("image_size")
        return cls(str(d["model"]), str(d["base_url"]), d.get("system"), str(d["user"]),
                   tuple((str(r), str(t)) for r, t in d.get("followups", [])),  # type: ignore[misc]
                   d.get("image_sha256"), (int(size[0]), int(size[1])) if size else None,
                   float(d.get("temperature", 0.0)), d.get("seed"),
                   int(d.get("max_tokens", 713)), d.get("schema_name"))


def _typed(d: Any, kinds: dict[str, tuple[type, ...]]) -> None:
    """Check that ``d`` is an object whose keys in ``kinds`` hold None or one of the types
    given (a bool is not a number)."""
    if not isinstance(d, dict):
        raise TypeError(f"a {type(d).__name__}, not an object")
    for key, types in kinds.items():
        v = d.get(key)
        if v is not None and (not isinstance(v, types) or (isinstance(v, bool)
                                                            and bool not in types)):
            raise TypeError(f"{key} is {type(v).__name__}, not {types[0].__name__}")


@dataclass(frozen=True)
class ModelCall:
    """One call and its answer. ``text`` the answer's content (None when the model gave
    none), ``refusal`` the server's refusal text if any, ``finish_reason`` ("stop",
    "length", ...), token counts as the server reported them, ``latency_s`` [s] wall time
    including the SDK's retries, ``retries`` how many the SDK made, ``schema_dropped``
    whether the server refused the ``json_schema`` response format so the call was repeated
    without it, ``error`` / ``error_kind`` when the call failed (see
    :class:`~pipeline.vlm.errors.ModelCallError`), ``served_model`` the model the server
    says answered."""

    request: ModelRequest
    text: str | None = None
    refusal: str | None = None
    finish_reason: str | None = None
    prompt_tokens: int | None = None
    completion_tokens: int | None = None
    latency_s: float = 0.0
    retries: int = 0
    schema_dropped: bool = False
    error: str | None = None
    error_kind: str | None = None
    served_model: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None

    @property
    def answer(self) -> str:
        """The answer's text, "" when there was none (a refusal, an error)."""
        return self.text or ""

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["request"] = self.request.to_json()
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ModelCall:
        """The call of :meth:`to_json`; a value of another type is a TypeError naming it."""
        _typed(d, {"text": (str,), "refusal": (str,), "finish_reason": (str,),
                   "prompt_tokens": (int,), "completion_tokens": (int,),
                   "latency_s": (float, int), "retries": (int,), "schema_dropped": (bool,),
                   "error": (str,), "error_kind": (str,), "served_model": (str,)})
        fields = {k: d[k] for k in cls.__dataclass_fields__ if k != "request" and k in d}
        return cls(ModelRequest.from_json(d["request"]), **fields)


def model_calls(*backends: object) -> list[ModelCall]:
    """The calls the given backends made in their last use (``last_calls`` or
    ``last_call``; backends without either add nothing), for a step record."""
    out: list[ModelCall] = []
    for b in backends:
        calls = getattr(b, "last_calls", None)
        if isinstance(calls, list | tuple):
            out += [c for c in calls if isinstance(c, ModelCall)]
        call = getattr(b, "last_call", None)
        if isinstance(call, ModelCall):
            out.append(call)
    return out
