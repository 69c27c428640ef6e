"""One decision step: localize -> mark -> reason -> segment -> grasp, timed per stage.

``Pipeline.propose`` returns a ``Proposal`` for the operator (or the automatic approver)
to accept or change; ``Pipeline.revise`` re-segments and re-grasps for another mark.
Per-mark regions (a watershed seeded by all marks) are computed once per step and given
to the reasoner as ``context.extra["regions"]``: its colour and occlusion estimates need
them, whatever segmenter is chosen.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from pipeline.marks import draw_marks
from pipeline.records import Decision, GraspCandidate, Mark, Mask, StageTimes
from pipeline.segment.watershed import watershed_regions
from pipeline.stages import GraspEstimator, Localizer, ReasonContext, Reasoner, Segmenter
from scenes.views import Observation


@dataclass(frozen=True)
class Proposal:
    """What the pipeline proposes for one step; ``grasps`` best first (may be empty)."""

    obs: Observation
    instruction: str
    marks: tuple[Mark, ...]
    marked: np.ndarray
    regions: dict[int, np.ndarray]
    decision: Decision
    mask: Mask | None
    grasps: tuple[GraspCandidate, ...]
    times: StageTimes

    @property
    def executable(self) -> bool:
        return self.decision.ok and bool(self.grasps)


@dataclass
class Pipeline:
    localizer: Localizer
    reasoner: Reasoner
    segmenter: Segmenter
    grasper: GraspEstimator

    @property
    def backends(self) -> dict[str, str]:
        return {"localizer": self.localizer.name, "reasoner": self.reasoner.name,
                "segmenter": self.segmenter.name, "grasper": self.grasper.name}

    def propose(self, obs: Observation, instruction: str,
                context: ReasonContext | None = None) -> Proposal:
        context = context or ReasonContext()
        t0 = time.perf_counter()
        marks = tuple(self.localizer.locate(obs))
        t1 = time.perf_counter()
        marked = draw_marks(obs.rgb, marks)
        regions = watershed_regions(obs, marks) if marks else {}
        t2 = time.perf_counter()
        ctx = replace(context, extra={**context.extra, "regions": regions})
        decision = self.reasoner.decide(obs, marked, marks, instruction, ctx)
        t3 = time.perf_counter()
        times = StageTimes(localize=t1 - t0, mark=t2 - t1, reason=t3 - t2)
        proposal = Proposal(obs, instruction, marks, marked, regions, decision, None, (), times)
        return self._segment_and_grasp(proposal)

    def revise(self, proposal: Proposal, mark_id: int, rationale: str = "operator override") -> Proposal:
        """The same step with another mark chosen (by the operator)."""
        label = next((m.label for m in proposal.marks if m.id == mark_id), "")
        d = proposal.decision
        decision = Decision(mark_id, label or d.class_name, mark_id == d.target_id, rationale,
                            d.raw, "ok", d.target_id)
        return self._segment_and_grasp(replace(proposal, decision=decision))

    def _segment_and_grasp(self, p: Proposal) -> Proposal:
        if not p.decision.ok:
            return p
        t0 = time.perf_counter()
        mask = self.segmenter.segment(p.obs, p.decision, p.marks)
        t1 = time.perf_counter()
        grasps = tuple(self.grasper.estimate(p.obs, mask)) if mask.area else ()
        t2 = time.perf_counter()
        return replace(p, mask=mask, grasps=grasps,
                       times=replace(p.times, segment=t1 - t0, grasp=t2 - t1))
