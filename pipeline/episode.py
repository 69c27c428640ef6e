"""The episode loop: observe, propose, approve, execute, repeat until the target is in the
blue bin, a stop criterion fires, or the step limit is hit.

Stop settings (paper): ``("S", "P", "M")`` ends the episode at the first failure of any
kind, ``("P", "M")`` ignores segmentation failures, ``("P",)`` also lets an object lost in
motion pass. Failures are attributed per step against the simulator's truth (when the
world has it): S — the mask is not (IoU >= 0.5) an acceptable object's mask; P — no
grasp, or the gripper closed on nothing or on an object that is not acceptable; M — the
object was lost during the motion. "Acceptable" is the target's first picks in the
current ground-truth occlusion graph.

Target memory: once the reasoner names the target's mark, the target's world position
(centroid of its region's points) and class are remembered and given to the next step,
so an instruction relative to an object that has since been removed still resolves.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from pipeline.metrics import best_instance
from pipeline.records import EpisodeRecord, Outcome, StepRecord
from pipeline.stages import ReasonContext
from pipeline.step import Pipeline, Proposal
from scenes.views import Observation

STOP_SETTINGS: dict[str, tuple[str, ...]] = {"SPM": ("S", "P", "M"), "PM": ("P", "M"), "P": ("P",)}


class PickResult(Protocol):
    held: int | None
    placed: bool
    failure: str | None
    reason: str
    stopped: bool


class World(Protocol):
    """What an episode needs from a world (``robots.SimWorld``, or a real cell)."""

    def observe(self) -> Observation: ...

    def pick_and_place(self, T_world_tcp: np.ndarray, width: float | None = None,
                       expected: int | None = None) -> PickResult: ...


@dataclass(frozen=True)
class Approval:
    """The operator's answer to a proposal: ``"approve"`` (optionally another
    ``grasp_index``), ``"override"`` (another ``mark_id``), ``"reject"`` (end the episode)."""

    action: str = "approve"
    mark_id: int | None = None
    grasp_index: int = 0


def auto_approve(_: Proposal) -> Approval:
    return Approval()


@dataclass(frozen=True)
class EpisodeConfig:
    max_steps: int = 8
    stop_on: tuple[str, ...] = ("S", "P", "M")


@dataclass(frozen=True)
class StepAttribution:
    failure: str | None
    acceptable: tuple[int, ...]
    chosen_instance: int | None


def attribute(proposal: Proposal, outcome: Outcome, target: int | None) -> StepAttribution:
    """Failure kind of a step against the observation's truth (None without truth)."""
    truth = proposal.obs.truth
    if truth is None or target is None or target not in truth.graph.ids:
        return StepAttribution(outcome.failure, (), outcome.held)
    acceptable = tuple(truth.graph.first_picks(target))
    chosen = None
    if proposal.mask is not None and proposal.mask.area:
        inst, _ = best_instance(proposal.mask.mask, truth.instances)
        chosen = inst or None
        masks_ok = any(_iou(proposal.mask.mask, truth.instances == a) >= 0.5 for a in acceptable)
    else:
        masks_ok = False
    if not masks_ok:
        return StepAttribution("S", acceptable, chosen)
    if outcome.failure == "P" or not outcome.executed or outcome.held not in acceptable:
        return StepAttribution("P", acceptable, chosen)
    if outcome.failure == "M":
        return StepAttribution("M", acceptable, chosen)
    return StepAttribution(None, acceptable, chosen)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    u = int((a | b).sum())
    return float((a & b).sum()) / u if u else 0.0


def run_episode(world: World, pipeline: Pipeline, instruction: str, target: int | None = None,
                config: EpisodeConfig | None = None,
                approve: Callable[[Proposal], Approval] = auto_approve,
                on_step: Callable[[StepRecord, Proposal], None] | None = None) -> EpisodeRecord:
    """Run one episode. ``target`` is the simulator's instance id of the requested
    object, for success and failure attribution (None: judged by the executor only)."""
    config = config or EpisodeConfig()
    steps: list[StepRecord] = []
    # the target instance is truth: only the ``oracle`` reasoner may read it
    context = ReasonContext(extra={"target_instance": target} if target is not None else {})
    oracle = None
    stop_reason = f"step limit {config.max_steps} reached"
    success = False

    def emit(record: StepRecord, proposal: Proposal) -> StepRecord:
        steps.append(record)
        if on_step:
            on_step(record, proposal)
        return record

    for k in range(config.max_steps):
        obs = world.observe()
        if k == 0 and obs.truth is not None and target is not None and target in obs.truth.graph.ids:
            oracle = len(obs.truth.graph.grasp_sequence(target))
        context = replace(context, step=k)
        proposal = pipeline.propose(obs, instruction, context)
        answer = approve(proposal)
        operator = "auto" if approve is auto_approve else "approved"
        if answer.action == "reject":
            outcome = Outcome(False, reason="rejected by the operator")
            emit(step_record(k, proposal, outcome, None, "rejected", target, None), proposal)
            stop_reason = "rejected by the operator"
            break
        if answer.action == "override" and answer.mark_id is not None:
            proposal = pipeline.revise(proposal, answer.mark_id)
            operator = "overridden"
        if not proposal.decision.ok:
            outcome = Outcome(False, reason=f"no grasp: {proposal.decision.status}: "
                              f"{proposal.decision.rationale}")
            emit(step_record(k, proposal, outcome, None, operator, target, None), proposal)
            stop_reason = f"reasoner: {proposal.decision.status}"
            break
        grasp_index = min(answer.grasp_index, len(proposal.grasps) - 1)
        t0 = time.perf_counter()
        if not proposal.grasps:
            outcome = Outcome(False, failure="P", reason="no grasp candidate on the chosen object")
        else:
            g = proposal.grasps[grasp_index]
            expected = expected_instance(proposal)
            r = world.pick_and_place(g.T_world_tcp, g.width, expected)
            outcome = Outcome(True, r.held, r.placed, r.failure, r.reason, r.stopped)
        exec_s = time.perf_counter() - t0
        proposal = replace(proposal, times=replace(proposal.times, execute=exec_s))
        record = emit(step_record(k, proposal, outcome, grasp_index if proposal.grasps else None,
                              operator, target, attribute(proposal, outcome, target)), proposal)
        context = remember_target(context, proposal, outcome)
        if outcome.stopped:
            stop_reason = "emergency stop"
            break
        if target is not None and outcome.placed and outcome.held == target:
            success, stop_reason = True, "target placed in the blue bin"
            break
        if target is None and outcome.placed and proposal.decision.is_target:
            success, stop_reason = True, "object the reasoner named as target placed"
            break
        if record.failure in config.stop_on:
            stop_reason = f"failure {record.failure}: {outcome.reason or 'see step record'}"
            break
    return EpisodeRecord(instruction, tuple(steps), success, stop_reason, target, oracle,
                         backends=pipeline.backends)


def expected_instance(p: Proposal) -> int | None:
    """The simulator instance under the chosen mark (for the executor's P check)."""
    if p.obs.truth is None or p.mask is None or not p.mask.area:
        return None
    inst, _ = best_instance(p.mask.mask, p.obs.truth.instances)
    return inst or None


def step_record(k: int, p: Proposal, outcome: Outcome, grasp: int | None, operator: str,
            target: int | None, attr: StepAttribution | None) -> StepRecord:
    return StepRecord(
        index=k, instruction=p.instruction, marks=p.marks, decision=p.decision, mask=p.mask,
        grasps=p.grasps, chosen_grasp=grasp, outcome=outcome, times=p.times, operator=operator,
        target_instance=target,
        chosen_instance=attr.chosen_instance if attr else None,
        failure=attr.failure if attr else outcome.failure,
        notes={"acceptable": list(attr.acceptable)} if attr else {})


def remember_target(context: ReasonContext, p: Proposal, outcome: Outcome) -> ReasonContext:
    """Carry the target's world position and class to the next step."""
    d = p.decision
    removed = context.removed
    if outcome.placed and d.mark_id is not None:
        removed = (*removed, d.class_name)
    tid = d.target_id if d.target_id is not None else (d.mark_id if d.is_target else None)
    if tid is None or tid not in p.regions or not p.regions[tid].any():
        return replace(context, removed=removed)
    ys, xs = np.nonzero(p.regions[tid])
    z = p.obs.depth[ys, xs]
    ok = np.isfinite(z)
    if not ok.any():
        return replace(context, removed=removed)
    pts = p.obs.camera.deproject(np.stack([xs[ok], ys[ok]], axis=1), z[ok])
    label = next((m.label for m in p.marks if m.id == tid), "") or d.class_name
    return replace(context, removed=removed, remembered_target=tuple(pts.mean(axis=0).tolist()),
                   remembered_class=label)
