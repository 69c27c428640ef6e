"""One decision step: localize -> mark -> recognize -> reason -> segment -> grasp, timed
per stage.

``Pipeline.propose`` returns a ``Proposal`` for the operator (or the automatic approver)
to accept or change; ``Pipeline.revise`` re-segments and re-grasps for another mark.
Per-mark regions (a watershed seeded by all marks, each with its depth segment: the one a
segmenting localizer found it in, or the one under a point alone in it; else a disc at the
point) are computed once per step; the
recognizer names the object in each, and the reasoner gets both
(``context.regions``, ``context.recognitions``): its colour and occlusion
estimates need the regions whatever segmenter is chosen.

The truth firewall (:mod:`pipeline.firewall`) is applied here: every backend whose name
does not start with ``oracle`` gets the observation without truth and a context without
the target instance.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.firewall import context_for, observation_for
from pipeline.grasping.funnel import GraspFunnel
from pipeline.grasping.push import PushCandidate, PushPlannerConfig, plan_pushes
from pipeline.marks import draw_marks
from pipeline.records import Decision, GraspCandidate, Mark, Mask, Recognition, StageTimes
from pipeline.segment.watershed import (
    WatershedConfig,
    WatershedSegmenter,
    point_seeds,
    watershed_regions,
)
from pipeline.stages import (
    GraspEstimator,
    Localizer,
    ReasonContext,
    Reasoner,
    Recognizer,
    RegionSegmenter,
    Segmenter,
    SegmentingLocalizer,
)
from pipeline.vlm.record import ModelCall, model_calls
from scenes.views import Observation


@dataclass(frozen=True)
class Perception:
    """What a step sees before reasoning: marks, the marked image, a region per mark and
    what the recognizer made of each; ``times`` holds the localize / mark / recognize
    seconds."""

    marks: tuple[Mark, ...]
    marked: np.ndarray
    regions: dict[int, np.ndarray]
    recognitions: dict[int, Recognition]
    times: StageTimes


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
    recognitions: dict[int, Recognition] = field(default_factory=dict)
    model_calls: tuple[ModelCall, ...] = ()  # the model backends' requests and answers
    grasp_funnel: GraspFunnel | None = None  # why the grasper kept what it kept
    refused_grasps: tuple[GraspCandidate, ...] = ()  # the best the collision check refused
    pushes: tuple[PushCandidate, ...] = ()  # without a grasp: drags into the open, best first
    push_why: str = ""  # without a grasp or a push: why no push either

    @property
    def no_grasp_why(self) -> str:
        """Why there is no grasp: ``"0 of 212: 180 fingers hit the bin wall, ..."``."""
        if self.grasp_funnel is not None:
            return self.grasp_funnel.line()
        return f"the {'' if self.mask is None or self.mask.area else 'empty '}mask gave no " \
            "candidate"

    @property
    def no_grasp_reason(self) -> str:
        """``"no grasp on mark 3: "`` and :attr:`no_grasp_why`."""
        return f"no grasp on mark {self.decision.mark_id}: {self.no_grasp_why}"

    @property
    def executable(self) -> bool:
        return self.decision.ok and bool(self.grasps)


@dataclass
class Pipeline:
    localizer: Localizer
    reasoner: Reasoner
    segmenter: Segmenter
    grasper: GraspEstimator
    recognizer: Recognizer | None = None
    push_planner: PushPlannerConfig | None = field(default_factory=PushPlannerConfig)
    """How an object without a grasp is dragged into the open (None: never)."""

    @property
    def region_config(self) -> WatershedConfig | None:
        """How perception grows each mark's region: the ``watershed`` segmenter's own
        settings, since its grasp mask is that region (None: the defaults)."""
        return self.segmenter.config if isinstance(self.segmenter, WatershedSegmenter) else None

    @property
    def backends(self) -> dict[str, str]:
        return {"localizer": self.localizer.name,
                "recognizer": self.recognizer.name if self.recognizer else "none",
                "reasoner": self.reasoner.name, "segmenter": self.segmenter.name,
                "grasper": self.grasper.name}

    def perceive(self, obs: Observation) -> Perception:
        """Localize, draw the marks, cut a region per mark, recognise each."""
        t0 = time.perf_counter()
        seen_by_localizer = observation_for(self.localizer, obs)
        blind = obs.without_truth()
        if isinstance(self.localizer, SegmentingLocalizer):
            found, seeds = self.localizer.locate_regions(seen_by_localizer)
            marks = tuple(found)
        else:
            marks = tuple(self.localizer.locate(seen_by_localizer))
            seeds = point_seeds(blind, marks) if marks else {}
        t1 = time.perf_counter()
        marked = draw_marks(obs.rgb, marks)
        regions = watershed_regions(blind, marks, self.region_config, seeds) if marks else {}
        t2 = time.perf_counter()
        recognitions: dict[int, Recognition] = {}
        if self.recognizer is not None and marks:
            recognitions = self.recognizer.recognize(observation_for(self.recognizer, obs),
                                                     marks, regions)
        t3 = time.perf_counter()
        return Perception(marks, marked, regions, recognitions,
                          StageTimes(localize=t1 - t0, mark=t2 - t1, recognize=t3 - t2))

    def decide(self, obs: Observation, seen: Perception, instruction: str,
               context: ReasonContext | None = None) -> Decision:
        """The reasoner's decision on a perceived step (behind the truth firewall)."""
        context = context or ReasonContext()
        ctx = replace(context, regions=seen.regions, recognitions=seen.recognitions)
        return self.reasoner.decide(observation_for(self.reasoner, obs), seen.marked,
                                    seen.marks, instruction, context_for(self.reasoner, ctx))

    def propose(self, obs: Observation, instruction: str,
                context: ReasonContext | None = None) -> Proposal:
        seen = self.perceive(obs)
        t0 = time.perf_counter()
        decision = self.decide(obs, seen, instruction, context)
        times = replace(seen.times, reason=time.perf_counter() - t0)
        calls = tuple(model_calls(self.localizer, self.reasoner))
        proposal = Proposal(obs, instruction, seen.marks, seen.marked, seen.regions, decision,
                            None, (), times, seen.recognitions, calls)
        return self._segment_and_grasp(proposal)

    def revise(self, proposal: Proposal, mark_id: int, rationale: str = "operator override") -> Proposal:
        """The same step with another mark chosen (by the operator)."""
        label = next((m.label for m in proposal.marks if m.id == mark_id), "")
        rec = proposal.recognitions.get(mark_id)
        if not label and rec is not None and rec.sure:
            label = rec.class_name or ""
        d = proposal.decision
        decision = Decision(mark_id, label or d.class_name, mark_id == d.target_id, rationale,
                            d.raw, "ok", d.target_id)
        return self._segment_and_grasp(replace(proposal, decision=decision))

    def segment(self, obs: Observation, decision: Decision, marks: Sequence[Mark],
                regions: Mapping[int, np.ndarray]) -> Mask:
        """The decided object's mask: the perception's own region of the mark for a
        segmenter that takes it (:class:`pipeline.stages.RegionSegmenter`, the default
        ``watershed``), else the segmenter's own (``oracle``, ``gdino-sam``)."""
        seen = observation_for(self.segmenter, obs)
        if isinstance(self.segmenter, RegionSegmenter):
            return self.segmenter.segment_in(seen, decision, marks, regions)
        return self.segmenter.segment(seen, decision, marks)

    def _segment_and_grasp(self, p: Proposal) -> Proposal:
        if not p.decision.ok:
            return p
        t0 = time.perf_counter()
        mask = self.segment(p.obs, p.decision, p.marks, p.regions)
        t1 = time.perf_counter()
        grasps = tuple(self.grasper.estimate(observation_for(self.grasper, p.obs), mask)) \
            if mask.area else ()
        funnel = getattr(self.grasper, "last_funnel", None) if mask.area else GraspFunnel()
        refused = tuple(getattr(self.grasper, "last_refused", ())) if mask.area else ()
        p = replace(p, mask=mask, grasps=grasps, grasp_funnel=funnel, refused_grasps=refused,
                    pushes=(), push_why="")
        if not grasps:
            p = self.with_pushes(p)
        return replace(p, times=replace(p.times, segment=t1 - t0,
                                        grasp=time.perf_counter() - t1))

    def with_pushes(self, p: Proposal) -> Proposal:
        """``p`` with the drags that would bring its object into the open
        (:func:`pipeline.grasping.push.plan_pushes`; none without a mask or a planner):
        for an object without a grasp, or whose grasps the world all refused."""
        if self.push_planner is None or p.mask is None or not p.mask.area:
            return p
        plan = plan_pushes(p.obs.depth, p.obs.camera, p.mask.mask, self.push_planner)
        return replace(p, pushes=plan.pushes, push_why=plan.reason)
