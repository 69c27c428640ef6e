"""Markdown of what a step's models said, shared by the live console's panels and the
review of recordings: the recognizer's reading per mark and the model calls (prompt and
raw answer)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from pipeline.vlm.record import ModelCall

__all__ = ["FENCE", "MAX_SHOWN_CHARS", "model_calls_markdown", "recognitions_line"]


MAX_SHOWN_CHARS = 600  # of a prompt or an answer in the decision panel
FENCE = "`" * 3


def model_calls_markdown(calls: Sequence[ModelCall]) -> str:
    """Per model call of a step: model, server, tokens, latency, the user prompt sent and
    the raw answer (each cut to :data:`MAX_SHOWN_CHARS`)."""

    def block(text: str) -> list[str]:
        text = text.replace(FENCE, "'''")
        if len(text) > MAX_SHOWN_CHARS:
            text = text[:MAX_SHOWN_CHARS] + " …"
        return [FENCE, text, FENCE]

    out: list[str] = []
    for k, c in enumerate(calls, 1):
        r = c.request
        tokens = (f"{c.prompt_tokens} + {c.completion_tokens} tokens"
                  if c.prompt_tokens is not None else "tokens not reported")
        failed = f" · **failed**: {c.error}" if c.error else ""
        out += [f"**Model call {k}**: {r.model} at {r.base_url} · {tokens} · "
                f"{c.latency_s:.2f} s{failed}", "", "Prompt:", *block(r.user),
                "Answer:", *block(c.text or c.refusal or "(none)")]
    return "\n".join(out)



def recognitions_line(recognitions: Sequence[Mapping[str, Any]]) -> str:
    """``*Recognizer, per mark:* 3: mug 0.97, red 0.88 · 4: not sure (...)`` ("" for none);
    each item a recorded recognition (``mark_id``, ``classes``, ``colours``, ``known``,
    ``reason``)."""
    seen = []
    for g in recognitions:
        if g.get("known", True) and g.get("classes"):
            c, p = g["classes"][0]
            col = f", {g['colours'][0][0]} {g['colours'][0][1]:.2f}" if g.get("colours") else ""
            seen.append(f"{g['mark_id']}: {c} {p:.2f}{col}")
        else:
            seen.append(f"{g['mark_id']}: not sure ({g.get('reason') or 'nothing to see'})")
    return "*Recognizer, per mark:* " + " · ".join(seen) if seen else ""
