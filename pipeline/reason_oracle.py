"""``oracle`` reasoner: simulator truth. Picks the target if it is free, else a free
object on its occluder chain (the first of the ground-truth grasp sequence). For
ablations (the paper's upper bound on reasoning) and tests; needs ``obs.truth`` and the
target instance in ``context.target_instance``."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.records import Decision, Mark
from pipeline.stages import ReasonContext
from scenes.errors import FreeGraspError
from scenes.views import Observation


def mark_instances(obs: Observation, marks: Sequence[Mark]) -> dict[int, int]:
    """Mark id -> the visible instance under its point (0 for none)."""
    assert obs.truth is not None
    inst = obs.truth.instances
    return {m.id: int(inst[int(round(m.uv[1])), int(round(m.uv[0]))]) for m in marks}


@dataclass
class OracleReasoner:
    name: str = "oracle"

    def decide(self, obs: Observation, marked: np.ndarray, marks: Sequence[Mark], instruction: str,
               context: ReasonContext) -> Decision:
        target = context.target_instance
        if obs.truth is None or not isinstance(target, int):
            raise FreeGraspError("the oracle reasoner needs simulator truth and the target "
                                 "instance; use --reasoner geometric")
        g = obs.truth.graph
        if target not in g.ids:
            return Decision(None, "", False, f"target {target} is not in view", status="not_found")
        by_inst = {i: m for m, i in mark_instances(obs, marks).items() if i}
        names = obs.truth.scene.class_names
        for inst in g.grasp_sequence(target):
            if g.is_free(inst) and inst in by_inst:
                mid = by_inst[inst]
                is_t = inst == target
                why = (f"{mid} ({names[inst]}) is the target and free" if is_t else
                       f"target ({names[target]}) is under {g.occluders(target)}; "
                       f"{mid} ({names[inst]}) is free")
                return Decision(mid, names[inst], is_t, why, status="ok",
                                target_id=by_inst.get(target))
        return Decision(None, names.get(target, ""), False,
                        "no free object of the target's chain carries a mark", status="not_found")
