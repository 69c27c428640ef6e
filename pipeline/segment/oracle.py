"""``oracle`` segmenter: the simulator's visible mask of the object under the mark."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.records import Decision, Mark, Mask
from scenes.errors import FreeGraspError
from scenes.views import Observation


def mark_by_id(marks: Sequence[Mark], mark_id: int | None) -> Mark:
    for m in marks:
        if m.id == mark_id:
            return m
    raise FreeGraspError(f"mark {mark_id} is not among the marks {[m.id for m in marks]}")


@dataclass
class OracleSegmenter:
    name: str = "oracle"

    def segment(self, obs: Observation, decision: Decision, marks: Sequence[Mark]) -> Mask:
        if obs.truth is None:
            raise FreeGraspError("the oracle segmenter needs simulator truth; use --segmenter watershed")
        m = mark_by_id(marks, decision.mark_id)
        u, v = int(round(m.uv[0])), int(round(m.uv[1]))
        inst = int(obs.truth.instances[v, u])
        if inst == 0:
            return Mask(np.zeros(obs.truth.instances.shape, bool), m.id, 0.0)
        return Mask(obs.truth.instances == inst, m.id, 1.0)
