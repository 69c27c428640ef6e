"""Record model calls, and replay them without the model.

A paid or slow model run is never needed twice: with ``--record-calls DIR`` every call a
model backend makes is appended to ``DIR/model_calls.jsonl`` (request with the image's
hash, answer, tokens, latency; never the key); with ``--replay DIR`` the backends answer
from that file instead of calling the model, so an evaluation reruns bit for bit on any
machine, with no key and no network. A replayed request is looked up by
:meth:`~pipeline.vlm.record.ModelRequest.fingerprint` (model, prompt, image hash,
sampling settings; not the server's address); a request that was never recorded (another
prompt, image or model) is a :class:`~pipeline.vlm.errors.ModelCallError` saying so.
"""

from __future__ import annotations

import json
import threading
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.vlm.client import ChatModel, ResponseSchema, make_request
from pipeline.vlm.errors import ModelCallError
from pipeline.vlm.record import ModelCall, Turn
from pipeline.vlm.settings import VlmSettings
from scenes.untrusted_files import read_json_lines

CALLS_FILE = "model_calls.jsonl"


class CallStore:
    """The calls recorded in ``folder/model_calls.jsonl``, by request fingerprint. The
    same request asked again (a rerun) gets the answers in the order they were recorded,
    then the last one again."""

    def __init__(self, folder: Path | str) -> None:
        self.folder = Path(folder)
        self.path = self.folder / CALLS_FILE
        self._lock = threading.Lock()
        self._calls: dict[str, list[ModelCall]] = defaultdict(list)
        self._served: dict[str, int] = defaultdict(int)
        if self.path.exists():
            self._load()

    def __len__(self) -> int:
        return sum(len(v) for v in self._calls.values())

    def _load(self) -> None:
        """Every line, or a :class:`ModelCallError` naming the first damaged one (a replay
        that skipped a call would answer a later request with another recorded answer)."""
        read = read_json_lines(self.path)
        first_bad = read.skipped_lines[0] if read.skipped_lines else None
        for n, line in read.objects:
            if first_bad is not None and first_bad < n:
                break
            try:
                call = ModelCall.from_json(line)
            except (ValueError, KeyError, TypeError, AttributeError, IndexError) as err:
                raise ModelCallError(f"{self.path}:{n}: not a recorded model call "
                                     f"({type(err).__name__}: {err}); record the run again "
                                     "with --record-calls", "replay") from None
            self._calls[call.request.fingerprint()].append(call)
        if read.warnings:
            raise ModelCallError(f"{read.warnings[0].removesuffix('; line skipped')}: not a "
                                 "recorded model call; record the run again with "
                                 "--record-calls", "replay")

    def add(self, call: ModelCall) -> None:
        """Store ``call`` (appended to the file at once, so an interrupted run keeps it)."""
        with self._lock:
            self.folder.mkdir(parents=True, exist_ok=True)
            with self.path.open("a", encoding="utf-8") as f:
                f.write(json.dumps(call.to_json(), sort_keys=True) + "\n")
            self._calls[call.request.fingerprint()].append(call)

    def answer(self, fingerprint: str) -> ModelCall | None:
        """The recorded call for a request, None when it was never recorded."""
        with self._lock:
            calls = self._calls.get(fingerprint)
            if not calls:
                return None
            k = self._served[fingerprint]
            self._served[fingerprint] = k + 1
            return calls[min(k, len(calls) - 1)]


class RecordingChatModel:
    """Calls ``inner`` and stores every successful call in ``store``."""

    def __init__(self, inner: ChatModel, store: CallStore) -> None:
        self.inner = inner
        self.store = store
        self.settings = inner.settings

    def chat(self, user: str, image: np.ndarray | None = None, *, system: str | None = None,
             followups: Sequence[Turn] = (), schema: ResponseSchema | None = None) -> ModelCall:
        call = self.inner.chat(user, image, system=system, followups=followups, schema=schema)
        self.store.add(call)
        return call


class ReplayChatModel:
    """Answers from ``store`` with the recorded calls; never calls a model, needs no key."""

    def __init__(self, settings: VlmSettings, store: CallStore) -> None:
        self.settings = settings
        self.store = store

    def chat(self, user: str, image: np.ndarray | None = None, *, system: str | None = None,
             followups: Sequence[Turn] = (), schema: ResponseSchema | None = None) -> ModelCall:
        request, _ = make_request(self.settings, user, image, system=system,
                                  followups=followups, schema=schema)
        call = self.store.answer(request.fingerprint())
        if call is None:
            raise ModelCallError(
                f"replay: {self.store.path} holds no answer of {self.settings.model} for this "
                f"request (image {request.image_sha256 and request.image_sha256[:12]}, prompt "
                f"{len(request.user)} characters): the prompt, image or model differ from the "
                "recorded run; rerun with the model (and --record-calls) to record it", "replay")
        return call


def attach_call_store(backends: Sequence[Any], folder: Path | str, replay: bool) -> int:
    """Make every model backend among ``backends`` (those with a ``client`` that is a
    :class:`ChatModel`) record its calls into ``folder`` (``replay`` False) or answer from
    it (True). Returns how many backends were switched (0: none calls a model, nothing
    is read); replaying a folder with no recorded calls is an error."""
    models = [b for b in backends if isinstance(getattr(b, "client", None), ChatModel)]
    if not models:
        return 0
    store = CallStore(folder)
    if replay and not len(store):
        raise ModelCallError(f"replay: {store.path} has no recorded model calls; record a run "
                             "with --record-calls first", "replay")
    for b in models:
        b.client = (ReplayChatModel(b.client.settings, store) if replay
                    else RecordingChatModel(b.client, store))
    return len(models)


def use_call_store(pipeline: Any, record: Path | None = None, replay: Path | None = None) -> None:
    """The ``--record-calls DIR`` / ``--replay DIR`` of a command, on a built pipeline."""
    if record is None and replay is None:
        return
    if record is not None and replay is not None:
        raise ModelCallError("give --record-calls or --replay, not both", "bad_settings")
    folder = replay if replay is not None else record
    assert folder is not None
    n = attach_call_store([pipeline.localizer, pipeline.reasoner], folder, replay is not None)
    if n == 0:
        raise ModelCallError(
            f"{'--replay' if replay is not None else '--record-calls'}: none of the chosen "
            "backends calls a model (choose --localizer molmo-api or --reasoner openai)",
            "bad_settings")
