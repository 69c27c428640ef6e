"""``molmo-api`` localizer: Molmo (v1 or Molmo2) behind an OpenAI-compatible server, e.g.
``vllm serve allenai/Molmo-7B-D-0924 --trust-remote-code``.

It sends the observation's RGB image with a pointing prompt in the paper's style ("Point
out all objects in the red bin."), parses the answer's point tags
(:func:`~pipeline.localize.molmo_points.parse_points`) and numbers the points 1..N in
output order. Each mark keeps Molmo's ``alt`` text as its ``label``: a hypothesis of the
model, not truth; generic words ("objects", "items") are dropped so they do not hide the
recognizer's guess. An answer without points gives no marks (not an error); a server that
cannot be reached, or refuses the key, raises :class:`~pipeline.vlm.ModelCallError`.
``obs.truth`` is never read.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields, replace

from pipeline.localize.molmo_points import MERGE_PX, PointParse, parse_points
from pipeline.records import Mark
from pipeline.vlm import ChatModel, ModelCall, ModelCallError, VlmClient, VlmSettings
from pipeline.vlm.settings import NO_KEY, SETTINGS_FIELDS, VLLM_BASE_URL, split_options
from scenes.views import Observation

POINT_PROMPT = "Point out all objects in the red bin."
"""The default pointing prompt (the released code says "... in the green tray" for its
synthetic scenes, "... in the red rectangle" for real ones)."""
MOLMO_MODEL = "allenai/Molmo-7B-D-0924"
MOLMO_TEMPERATURE = 0.2
"""FreeGrasp samples Molmo at 0.2 (with a fixed seed the server stays repeatable)."""
GENERIC_LABELS = frozenset({"object", "objects", "item", "items", "thing", "things",
                            "all objects", "all items", "objects in the bin", "bin"})


MOLMO_DEFAULTS: dict[str, object] = {"base_url": VLLM_BASE_URL, "model": MOLMO_MODEL,
                                     "temperature": MOLMO_TEMPERATURE, "max_tokens": 1024}
"""Molmo on a local vLLM: its default URL, the paper's model, temperature 0.2 (seed 0),
answers up to 1024 tokens (a point tag is about 15-30 tokens)."""


MOLMO_KEY_ENV = "MOLMO_API_KEY"


def molmo_settings(**kw: object) -> VlmSettings:
    """``VlmSettings`` with :data:`MOLMO_DEFAULTS` under the given fields. Without a key
    setting, the key is ``$MOLMO_API_KEY`` when set, else none (vLLM started without
    ``--api-key`` takes any): an OpenAI key is never sent to a Molmo server by default."""
    if "api_key" not in kw and "api_key_env" not in kw:
        kw = {**kw, "api_key_env": MOLMO_KEY_ENV}
        if not os.environ.get(MOLMO_KEY_ENV):
            kw["api_key"] = NO_KEY
    return VlmSettings(**{**MOLMO_DEFAULTS, **kw})  # type: ignore[arg-type]


@dataclass(frozen=True)
class MolmoApiConfig:
    """``prompt`` the pointing request; ``system`` prompt (None: none, as Molmo's chat
    template expects); ``merge_px`` [px] below which points are one; ``max_marks`` the most
    marks kept (the first ones; a looping answer cannot flood the image);
    ``generic_labels`` alt texts that name no class and are dropped from ``Mark.label``."""

    prompt: str = POINT_PROMPT
    system: str | None = None
    merge_px: float = MERGE_PX
    max_marks: int = 60
    generic_labels: frozenset[str] = field(default=GENERIC_LABELS)


class MolmoApiLocalizer:
    """Marks from Molmo behind an OpenAI-compatible server (see the module docstring).
    ``last_call`` is the record of the latest call (request, answer, tokens, latency),
    ``last_parse`` what the answer held; both for the step record."""

    name = "molmo-api"

    def __init__(self, settings: VlmSettings | None = None, config: MolmoApiConfig | None = None,
                 client: ChatModel | None = None, prompt: str | None = None) -> None:
        config = config or MolmoApiConfig()
        if prompt is not None:
            config = replace(config, prompt=prompt)
        self.config = config
        self.client: ChatModel = client or VlmClient(settings or molmo_settings())
        self.last_call: ModelCall | None = None
        self.last_parse: PointParse | None = None

    @classmethod
    def from_options(cls, **options: object) -> MolmoApiLocalizer:
        """The registry's factory: ``VlmSettings`` fields (``base_url``, ``model``,
        ``api_key``, ``api_key_env``, ``timeout_s``, ``max_retries``, ``temperature``,
        ``seed``, ``max_tokens``; Molmo's defaults from :func:`molmo_settings`) and
        ``MolmoApiConfig`` fields (``prompt``, ``system``, ``merge_px``, ``max_marks``) by
        keyword; an unknown one lists the valid ones."""
        split_options(options, [f.name for f in fields(MolmoApiConfig)], cls.name,
                      MOLMO_DEFAULTS)  # checks the names
        settings = molmo_settings(**{k: v for k, v in options.items() if k in SETTINGS_FIELDS})
        rest = {k: v for k, v in options.items() if k not in SETTINGS_FIELDS}
        return cls(settings, MolmoApiConfig(**rest))  # type: ignore[arg-type]

    @property
    def settings(self) -> VlmSettings:
        return self.client.settings

    def locate(self, obs: Observation) -> list[Mark]:
        self.last_call, self.last_parse = None, None
        H, W = obs.rgb.shape[:2]
        try:
            call = self.client.chat(self.config.prompt, obs.rgb, system=self.config.system)
        except ModelCallError as err:
            self.last_call = err.call
            raise
        self.last_call = call
        self.last_parse = parse_points(call.answer, int(W), int(H), self.config.merge_px)
        return marks_from_points(self.last_parse, self.config)


def marks_from_points(parsed: PointParse, config: MolmoApiConfig) -> list[Mark]:
    """Marks 1..N from Molmo's points in output order (at most ``config.max_marks``), each
    keeping its ``alt`` text as a label unless it is one of ``config.generic_labels``."""
    marks = []
    for p in parsed.points[:max(0, config.max_marks)]:
        label = "" if p.label.lower() in config.generic_labels else p.label
        marks.append(Mark(len(marks) + 1, (float(p.uv[0]), float(p.uv[1])), label))
    return marks
