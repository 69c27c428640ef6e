"""``openai`` reasoner: GPT-4o, or any OpenAI-compatible VLM, chooses the next object to
grasp from the marked image, as in the paper.

One decision:

1. an empty or over-long instruction -> "invalid_instruction", no marks -> "not_found"
   (no call is made);
2. one call: our system prompt (:mod:`pipeline.reasoning.vlm_prompt`), the user turn
   "Grasp <instruction>" with the episode's context, the MARKED image as a PNG data URL,
   temperature 0 and seed 0 by default, a strict ``json_schema`` answer format where the
   server takes one (a server that refuses it is asked without it, then never again);
3. the answer is read (:func:`~pipeline.reasoning.vlm_answer.parse_answer`: JSON, the
   paper's ``[id, colour class]``, prose) and checked: its ID must be a drawn mark. If not,
   ONE retry tells the model what was wrong ("7 is not a drawn mark; the marks are 1..5");
   a second failure -> ``status="unparseable"`` with a rationale saying why. A refusal or
   an empty answer -> "unparseable" at once.

Every Decision keeps the model's raw answer in ``raw`` (both answers, when retried).
``last_calls`` holds every call of the last decision (retries and failed calls included:
request, answer, tokens, latency) for the step record. A call that fails (no key, server
down, timeout ...) raises :class:`~pipeline.vlm.ModelCallError`.

``occlusion_hint=True`` adds an estimated occlusion graph to the prompt as text: the one
in ``context.occlusion_graph``
when given, else one estimated from the RGB-D view and the per-mark regions in
``context.regions`` by the estimator ``config.occlusion`` names, the geometric reasoner's
(:func:`~pipeline.reasoning.obstruction.perceived_occlusion`: the learned one by default).
``obs.truth`` and ``context.target_instance`` are never read.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace

import numpy as np

from pipeline.reasoning.obstruction import OcclusionConfig, check_estimator, perceived_occlusion
from pipeline.reasoning.vlm_answer import DECISION_SCHEMA, ParsedAnswer, check_answer, parse_answer
from pipeline.reasoning.vlm_prompt import (
    AnswerFormat,
    ReasonerPrompt,
    context_lines,
    correction_text,
    user_text,
)
from pipeline.records import Decision, Mark
from pipeline.stages import ReasonContext
from pipeline.vlm import (
    ChatModel,
    ModelCall,
    ModelCallError,
    ResponseSchema,
    Turn,
    VlmClient,
    VlmSettings,
    split_options,
)
from scenes.views import Observation

log = logging.getLogger(__name__)

MAX_INSTRUCTION_CHARS = 300
RETRY_SEPARATOR = "\n--- retry ---\n"


@dataclass(frozen=True)
class OpenAIReasonerConfig:
    """``answer_format`` asked for ("json" or the paper's "bracket"); ``structured`` sends
    the strict ``json_schema`` with "json"; ``occlusion_hint`` adds the estimated occlusion
    graph as text, estimated as ``occlusion`` says (``[reasoner.occlusion]``, as for the
    geometric reasoner); ``correction_retries`` calls allowed after an unusable answer (0
    or 1: the retry is bounded); ``max_chars`` the longest instruction sent; ``prompt``
    the system prompt's sections."""

    answer_format: AnswerFormat = "json"
    structured: bool = True
    occlusion_hint: bool = False
    correction_retries: int = 1
    max_chars: int = MAX_INSTRUCTION_CHARS
    prompt: ReasonerPrompt = field(default_factory=ReasonerPrompt)
    occlusion: OcclusionConfig = field(default_factory=OcclusionConfig)


class OpenAIReasoner:
    """Chooses the next object with an OpenAI-compatible VLM (see the module docstring)."""

    name = "openai"

    def __init__(self, settings: VlmSettings | None = None,
                 config: OpenAIReasonerConfig | None = None, client: ChatModel | None = None,
                 *, occlusion_hint: bool | None = None) -> None:
        config = config or OpenAIReasonerConfig()
        if occlusion_hint is not None:
            config = replace(config, occlusion_hint=occlusion_hint)
        if config.answer_format not in ("json", "bracket"):
            raise ModelCallError(f"unknown answer_format {config.answer_format!r}; valid: "
                                 f"json, bracket", "bad_settings")
        check_estimator(config.occlusion)
        self.config = config
        self.client: ChatModel = client or VlmClient(settings or VlmSettings())
        self.last_calls: list[ModelCall] = []
        self._schema_ok = True  # False once the server refused the json_schema format

    @classmethod
    def from_options(cls, **options: object) -> OpenAIReasoner:
        """The registry's factory: ``VlmSettings`` fields (``base_url``, ``model``,
        ``api_key``, ``api_key_env``, ``timeout_s``, ``max_retries``, ``temperature``,
        ``seed``, ``max_tokens``) and ``OpenAIReasonerConfig`` fields (``answer_format``,
        ``structured``, ``occlusion_hint``, ``correction_retries``, ``max_chars``,
        ``prompt``, and ``occlusion``, a table of ``OcclusionConfig`` fields) by keyword; an
        unknown one lists the valid ones."""
        settings, rest = split_options(options, [f.name for f in fields(OpenAIReasonerConfig)],
                                       cls.name)
        if isinstance(rest.get("occlusion"), Mapping):
            from pipeline.settings import settings_from_options

            rest["occlusion"] = settings_from_options(
                OcclusionConfig, rest["occlusion"], "reasoner.occlusion",  # type: ignore[arg-type]
                "the openai reasoner")
        return cls(settings, OpenAIReasonerConfig(**rest))  # type: ignore[arg-type]

    @property
    def settings(self) -> VlmSettings:
        return self.client.settings

    # ------------------------------------------------------------------ decide

    def decide(self, obs: Observation, marked: np.ndarray, marks: Sequence[Mark],
               instruction: str, context: ReasonContext) -> Decision:
        self.last_calls = []
        cfg = self.config
        text = " ".join(instruction.split()) if isinstance(instruction, str) else ""
        if not text:
            return Decision(None, "", False, "invalid instruction: it is empty; nothing is "
                            "grasped", status="invalid_instruction")
        if len(text) > cfg.max_chars:
            return Decision(None, "", False, f"invalid instruction: {len(text)} characters, "
                            f"more than {cfg.max_chars}; say it shorter",
                            status="invalid_instruction")
        if not marks:
            return Decision(None, "", False, "no marks: the localizer found no objects",
                            status="not_found")
        ids = [m.id for m in marks]
        occlusion = self._occlusion(obs, marks, context) if cfg.occlusion_hint else None
        system = cfg.prompt.system(cfg.answer_format)
        user = user_text(text, ids, context_lines(context, occlusion, ids))
        schema = DECISION_SCHEMA if (cfg.answer_format == "json" and cfg.structured
                                     and self._schema_ok) else None

        answers: list[str] = []
        problems: list[str] = []
        followups: list[Turn] = []
        for attempt in range(1 + max(0, min(1, cfg.correction_retries))):
            call = self._call(user, marked, system, followups, schema)
            answer = call.answer
            answers.append(answer or (call.refusal or ""))
            raw = RETRY_SEPARATOR.join(answers)
            if call.refusal or not answer.strip():
                why = (f"the model refused: {call.refusal}" if call.refusal else
                       f"the model gave an empty answer (finish_reason {call.finish_reason})")
                return Decision(None, "", False, why + "; nothing is grasped", raw,
                                status="unparseable")
            parsed = parse_answer(answer)
            problem = check_answer(parsed, ids)
            if not problem:
                return self._decision(parsed, marks, raw, problems)
            problems.append(problem)
            log.info("reasoner answer %d unusable: %s", attempt + 1, problem)
            followups = [*followups, ("assistant", answer),
                         ("user", correction_text(problem, ids, cfg.answer_format))]
        tries = "after one retry" if len(problems) > 1 else "and no retry was allowed"
        return Decision(None, "", False, f"unparseable {tries}: " + "; then ".join(problems),
                        RETRY_SEPARATOR.join(answers), status="unparseable")

    # ------------------------------------------------------------------ pieces

    def _call(self, user: str, marked: np.ndarray, system: str,
              followups: Sequence[Turn], schema: ResponseSchema | None) -> ModelCall:
        try:
            call = self.client.chat(user, marked, system=system, followups=tuple(followups),
                                    schema=schema if self._schema_ok else None)
        except ModelCallError as err:
            if err.call is not None:
                self.last_calls.append(err.call)
            raise
        self.last_calls.append(call)
        if call.schema_dropped:
            self._schema_ok = False
        return call

    def _decision(self, p: ParsedAnswer, marks: Sequence[Mark], raw: str,
                  problems: Sequence[str]) -> Decision:
        by_id = {m.id: m for m in marks}
        note = f" (after a retry: {problems[0]})" if problems else ""
        said = f": {p.rationale}" if p.rationale else ""
        if p.status in ("not_found", "ambiguous"):
            return Decision(None, p.class_name, False, f"{p.status.replace('_', ' ')}{said}{note}",
                            raw, status=p.status)
        assert p.mark_id is not None
        target_id = p.target_id if p.target_id in by_id else None
        notes = []
        if p.target_id is not None and target_id is None:
            notes.append(f"its target_id {p.target_id} is not a drawn mark; ignored")
        is_target = p.is_target
        if is_target is None:
            is_target = target_id is None or target_id == p.mark_id
            notes.append("the answer did not say whether it is the target; taken as "
                         + ("the target" if is_target else "an obstacle on it"))
        if is_target:
            if target_id not in (None, p.mark_id):
                notes.append(f"it called {p.mark_id} the target but named {target_id} as "
                             f"target_id; {p.mark_id} taken")
            target_id = p.mark_id
        class_name = p.class_name or by_id[p.mark_id].label
        action = "pick object" if is_target else "remove obstacle"
        extra = f" [{'; '.join(notes)}]" if notes else ""
        return Decision(p.mark_id, class_name, is_target,
                        f"{action} {p.mark_id}{said}{note}{extra}", raw, "ok", target_id)

    def _occlusion(self, obs: Observation, marks: Sequence[Mark],
                   context: ReasonContext) -> list[tuple[int, int]] | None:
        """The estimated occlusion graph over the marks (see the module docstring)."""
        ids = {m.id for m in marks}
        given = context.occlusion_graph
        if given is not None:
            edges = getattr(given, "edges", None)
            pairs = list(edges()) if callable(edges) else given
            return _valid_edges(pairs, ids)
        regions = context.regions
        if not isinstance(regions, Mapping) or obs.depth is None:
            log.debug("occlusion hint asked, but the context has neither an occlusion graph "
                      "nor regions")
            return None
        shape = obs.depth.shape
        masks = {}
        for mid in sorted(ids):
            r = regions.get(mid)
            if r is not None and np.shape(r) == shape:
                masks[mid] = np.asarray(r, dtype=bool)
        if len(masks) < 2:
            return []
        g = perceived_occlusion(obs, masks, self.config.occlusion)
        return _valid_edges(g.edges(), ids)


def _valid_edges(pairs: object, ids: set[int]) -> list[tuple[int, int]]:
    """Pairs (a, b) of distinct drawn marks, in order, once each; anything else skipped."""
    out: list[tuple[int, int]] = []
    if not isinstance(pairs, Iterable) or isinstance(pairs, str | bytes):
        return out
    for p in pairs:
        try:
            a, b = (int(x) for x in p)
        except (TypeError, ValueError):
            continue
        if a != b and a in ids and b in ids and (a, b) not in out:
            out.append((a, b))
    return out
