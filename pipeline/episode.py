"""The episode engine: observe, propose, approve or override, execute, judge, remember,
until the target is in the blue bin, a stop criterion fires, or the step limit is hit.

:class:`EpisodeStepper` runs an episode one step at a time; :func:`run_episode` (headless,
with an approval callback), the operator console and the evaluation all drive it, so an
episode has one success rule (:meth:`EpisodeStepper.execute`), one failure attribution
(:func:`attribute`) and one record format (:func:`step_record`).

Stop settings (paper): ``("S", "P", "M")`` ends the episode at the first failure of any
kind, ``("P", "M")`` ignores segmentation failures, ``("P",)`` also lets an object lost in
motion pass. Failures are attributed per step against the simulator's truth (when the
world has it): S — the mask is not (IoU >= 0.5) an acceptable object's mask; P — no
grasp, or the gripper closed on nothing or on an object that is not acceptable; M — the
object was lost during the motion. "Acceptable" is the target's first picks in the
current ground-truth occlusion graph.

Success: the target instance (when known) placed in the blue bin; without a known target,
the object the reasoner named as the target placed.

Target memory: once the reasoner names the target's mark, the target's world position
(centroid of its region's points) and class are remembered and given to the next step,
so an instruction relative to an object that has since been removed still resolves.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from pipeline.clearing import marks_in_the_way
from pipeline.grasping.push import PushCandidate, first_accepted_push
from pipeline.metrics import best_instance
from pipeline.records import EpisodeRecord, GraspCandidate, Outcome, StepRecord
from pipeline.stages import ReasonContext
from pipeline.step import Pipeline, Proposal
from scenes.errors import FreeGraspError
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


RETRY_DISTANCE = 0.01
"""How near [m] a grasp's origin lies to a failed one's to count as the same grasp."""
RETRY_ANGLE_DEG = 15.0
"""How near [deg] its approach and closing axes lie to the failed one's, likewise."""
PUSH_MOVED_NOTHING = 0.005
"""How near [m] an object's region centroid lies to a push's start to count as not moved."""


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
    """``max_steps`` per episode; ``stop_on`` the failure kinds that end it;
    ``grasp_tries``: in a step nobody approved (``auto``), how many of the best candidates
    are tried in turn while the world refuses them before any motion (unreachable, a
    finger on a wall), as a planner would; an operator's approved grasp is tried alone.
    ``pick_tries``: how many times one object is picked in a row while the gripper closes
    on nothing or loses it (the world's own P or M): before the last, such a failure does
    not end the episode, the next step observes the bin again and tries afresh (the
    paper's protocol counts the first: ``pick_tries=1``). ``push_tries``: how many times
    an object that no grasp reaches is dragged into the open (the proposal's ``pushes``,
    in a world that can push) before its step fails; a push is a step, not a failure, and
    the next step looks again (0: never push). ``clear_the_way``: an object with neither
    a grasp nor a push makes way for the neighbour whose absence would give it a grasp
    (:func:`pipeline.clearing.marks_in_the_way`); that neighbour is picked first, and the
    next step looks again."""

    max_steps: int = 8
    stop_on: tuple[str, ...] = ("S", "P", "M")
    grasp_tries: int = 3
    pick_tries: int = 2
    push_tries: int = 2
    clear_the_way: bool = True

    def __post_init__(self) -> None:
        if self.max_steps < 1 or self.grasp_tries < 1 or self.pick_tries < 1:
            raise FreeGraspError(f"max_steps, grasp_tries and pick_tries must be >= 1, got "
                                 f"{self.max_steps}, {self.grasp_tries}, {self.pick_tries}")
        if self.push_tries < 0:
            raise FreeGraspError(f"push_tries must be >= 0, got {self.push_tries}")


@dataclass(frozen=True)
class FailedPick:
    """An object a step could not pick: its ``mask`` (H, W) bool in that step's view and
    ``why`` (the grasp funnel's line, or the world's refusals)."""

    mask: np.ndarray
    why: str
    moved: bool = False  # the arm moved (a grasp that closed on nothing or slipped)

    def same_object(self, mask: np.ndarray | None, min_iou: float = 0.6) -> bool:
        """Whether ``mask`` (a later step's) covers the same pixels (IoU >= ``min_iou``)."""
        return mask is not None and mask.shape == self.mask.shape and \
            _iou(mask, self.mask) >= min_iou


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
    if outcome.pushed and outcome.failure is None:  # a push on the right object: no failure
        return StepAttribution(None, acceptable, chosen)
    if outcome.failure == "P" or not outcome.executed or outcome.held not in acceptable:
        return StepAttribution("P", acceptable, chosen)
    if outcome.failure == "M":
        return StepAttribution("M", acceptable, chosen)
    return StepAttribution(None, acceptable, chosen)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    u = int((a | b).sum())
    return float((a & b).sum()) / u if u else 0.0


class EpisodeError(FreeGraspError):
    """An episode action that cannot run now (nothing proposed, already finished...)."""


class EpisodeStepper:
    """One episode, one step at a time (see the module docstring).

    ``propose()`` observes the world and asks the pipeline; the caller then may
    ``override(mark_id)`` (re-segment and re-grasp another mark) or ``select_grasp(k)``,
    and ends the step with ``execute()`` (pick, judge, remember) or ``reject()``. After
    each, ``done`` says whether the episode is over (``success``, ``stop_reason``).
    ``target`` is the simulator's instance of the requested object, for judging only: the
    pipeline's firewall keeps it from every backend but the ``oracle`` ones.
    """

    def __init__(self, world: World, pipeline: Pipeline, instruction: str,
                 target: int | None = None, config: EpisodeConfig | None = None) -> None:
        self.world = world
        self.pipeline = pipeline
        self.instruction = instruction
        self.target = target
        self.config = config or EpisodeConfig()
        self.context = ReasonContext(target_instance=target)
        self.steps: list[StepRecord] = []
        self.pending: Proposal | None = None
        self.grasp_index = 0
        self.operator = "pending"
        self.oracle_steps: int | None = None
        self.last_pick: PickResult | None = None  # the world's answer to the last pick
        self.failed: list[FailedPick] = []  # objects not picked, that a step must not repeat
        self.pushed: list[tuple[np.ndarray, np.ndarray]] = []  # pushes: from, to (world xy [m])
        self.making_way: tuple[int, int] | None = None  # (mark without a grasp, its neighbour)
        self.retried = False  # the last step's failure was let pass for another try
        self.done = False
        self.success = False
        self.stop_reason = ""

    @property
    def k(self) -> int:
        """Index of the step in progress (the number of steps ended so far)."""
        return len(self.steps)

    # ------------------------------------------------------------------ a step

    def propose(self, obs: Observation | None = None) -> Proposal:
        """Observe (or take ``obs``) and propose the next step; replaces an unexecuted one."""
        self._require_running()
        if self.k >= self.config.max_steps:
            self._end(False, f"step limit {self.config.max_steps} reached")
            raise EpisodeError(self.stop_reason)
        obs = obs if obs is not None else self.world.observe()
        if self.k == 0 and self.oracle_steps is None and obs.truth is not None \
                and self.target is not None and self.target in obs.truth.graph.ids:
            self.oracle_steps = len(obs.truth.graph.grasp_sequence(self.target))
        self.context = replace(self.context, step=self.k)
        self.making_way = None
        self.pending = self._clear_the_way(self._another_grasp(self._not_again(
            self.pipeline.propose(obs, self.instruction, self.context))))
        self.grasp_index, self.operator = 0, "pending"
        return self.pending

    def _not_again(self, p: Proposal) -> Proposal:
        """``p``, unless it would repeat a step that could not pick its object (no
        candidate, or every candidate refused, with nothing moved since): then another free
        object on the target that has grasps, else the episode ends saying why
        (:class:`EpisodeError`)."""
        if not p.decision.ok or p.mask is None:
            return p
        before = next((f for f in self.failed if not f.moved and f.same_object(p.mask.mask)),
                      None)
        if before is None:
            return p
        tried = {p.decision.mark_id}
        for alt in _alternatives(p):
            if alt in tried:
                continue
            tried.add(alt)
            q = self.pipeline.revise(p, alt, f"{p.decision.rationale}; but mark "
                                     f"{p.decision.mark_id} could not be picked last step "
                                     f"({before.why}), so mark {alt}, another free object "
                                     "on the target, instead")
            if q.grasps and not any(f.same_object(q.mask.mask if q.mask else None)
                                    for f in self.failed):
                return q
        self.pending = None
        self._end(False, f"no grasp on mark {p.decision.mark_id}: {before.why}; nothing "
                  "else to try (override the mark, or move the object)")
        raise EpisodeError(self.stop_reason)

    def _another_grasp(self, p: Proposal) -> Proposal:
        """``p`` without the grasps that would repeat the last pick, when that pick closed
        on nothing or lost its object and the engine retries it: a grasp within
        ``RETRY_DISTANCE`` [m] of the failed one with its approach and closing axes within
        ``RETRY_ANGLE_DEG`` of it would meet the object as it did (the simulation, and
        mostly the world, repeats the outcome of the same grasp on the same object). When
        that leaves no grasp, the step has none (the way is then cleared or the object
        pushed, as for any object without a grasp)."""
        if not self.retried or not self.steps or not p.grasps:
            return p
        last = self.steps[-1]
        if last.chosen_grasp is None or not last.grasps:
            return p
        failed = last.grasps[last.chosen_grasp].T_world_grasp
        kept = tuple(g for g in p.grasps if not same_grasp(g.T_world_grasp, failed))
        if len(kept) == len(p.grasps):
            return p
        return replace(p, grasps=kept)

    def _clear_the_way(self, p: Proposal) -> Proposal:
        """``p``, or, when its object has no grasp and will not be pushed, the same step
        on the neighbour in the way of its grasps (one that has grasps itself and has not
        failed before)."""
        if not self.config.clear_the_way or not p.decision.ok or p.mask is None \
                or p.grasps or self._may_push(p):
            return p
        k = p.decision.mark_id
        for b in marks_in_the_way(self.pipeline, p):
            q = self.pipeline.revise(p, b.mark_id, f"{p.decision.rationale}; but mark {k} has "
                                     f"no grasp ({p.no_grasp_why}) and mark {b.mark_id} is in "
                                     f"the way of its grasps (without it: {b.grasps}), so "
                                     f"mark {b.mark_id} first")
            if q.grasps and not any(f.same_object(q.mask.mask if q.mask else None)
                                    for f in self.failed):
                self.making_way = (k, b.mark_id)
                return q
        return p

    def override(self, mark_id: int) -> Proposal:
        """The pending step with another mark chosen by the operator."""
        p = self._require_pending()
        if mark_id not in {m.id for m in p.marks}:
            raise EpisodeError(f"no mark {mark_id}; marks: {[m.id for m in p.marks]}")
        self.pending = self.pipeline.revise(p, mark_id)
        self.grasp_index, self.operator = 0, "overridden"
        self.making_way = None
        return self.pending

    def select_grasp(self, index: int) -> None:
        p = self._require_pending()
        if not 0 <= index < len(p.grasps):
            raise EpisodeError(f"grasp {index + 1} does not exist; this proposal has "
                               f"{len(p.grasps)} candidates")
        self.grasp_index = int(index)

    def approve(self) -> None:
        """Mark the pending proposal approved by the operator (its record says so)."""
        self._require_pending()
        if self.operator != "overridden":
            self.operator = "approved"

    def reject(self) -> StepRecord:
        """End the episode at the pending proposal, without motion."""
        p = self._require_pending()
        rec = step_record(self.k, p, Outcome(False, reason="rejected by the operator"), None,
                          "rejected", self.target, None)
        self._close_step(rec)
        self._end(False, "rejected by the operator")
        return rec

    def execute(self, on_joint_state: Callable[[object], None] | None = None,
                stop: object | None = None, plan: object | None = None) -> StepRecord:
        """Execute the pending proposal with its selected grasp, judge it, remember the
        target, and decide whether the episode goes on. A decision without an object (not
        found, ambiguous...) ends the episode without motion. ``plan``: the world's preview
        of the selected grasp (``SimWorld.plan_pick``), run as previewed."""
        p = self._require_pending()
        operator = "auto" if self.operator == "pending" else self.operator
        if not p.decision.ok:
            outcome = Outcome(False, reason=f"no grasp: {p.decision.status}: "
                              f"{p.decision.rationale}")
            rec = step_record(self.k, p, outcome, None, operator, self.target, None)
            self._close_step(rec)
            self._end(False, f"reasoner: {p.decision.status}")
            return rec
        index = min(self.grasp_index, len(p.grasps) - 1) if p.grasps else None
        t0 = time.perf_counter()
        kw: dict[str, object] = {} if on_joint_state is None and stop is None else \
            {"on_joint_state": on_joint_state, "stop": stop}
        push: PushCandidate | None = None
        if index is None and self._may_push(p):
            push, outcome = self._push(p, kw)
        elif index is None:
            why = f"; no push: {p.push_why}" if p.push_why else ""
            outcome = Outcome(False, failure="P", reason=p.no_grasp_reason + why)
        else:
            if plan is not None:
                kw["plan"] = plan
            tries = max(1, self.config.grasp_tries) if operator == "auto" else 1
            refusals = []
            while True:
                g = p.grasps[index]
                r = self.world.pick_and_place(g.T_world_tcp, arm_width(self.world, g),
                                             expected_instance(p), **kw)
                refused = bool(getattr(r, "refused", False))
                if not refused or len(refusals) + 1 >= tries or index + 1 >= len(p.grasps):
                    break
                refusals.append(f"grasp {index + 1}: {r.reason}")
                index += 1
            self.last_pick = r
            reason = r.reason if not refusals else f"{r.reason} (after {'; '.join(refusals)})"
            outcome = Outcome(not refused, r.held, r.placed, r.failure, reason, r.stopped)
            if refused and operator == "auto":  # no grasp the world takes: push instead?
                q = self.pipeline.with_pushes(p)
                if self._may_push(q):
                    kw.pop("plan", None)
                    push, pushed = self._push(q, kw)
                    if push is not None:
                        p, index = q, None
                        outcome = replace(pushed, reason=f"every grasp refused ({reason}); "
                                                         f"{pushed.reason}")
        if outcome.placed:  # the bin changed: what failed before may not fail now
            self.failed = []
        elif p.mask is not None and not outcome.pushed:
            self.failed.append(FailedPick(p.mask.mask, p.no_grasp_why if index is None
                                          else outcome.reason, moved=outcome.executed))
        p = replace(p, times=replace(p.times, execute=time.perf_counter() - t0))
        rec = step_record(self.k, p, outcome, index, operator, self.target,
                          attribute(p, outcome, self.target))
        if push is not None:
            rec = replace(rec, notes={**rec.notes, "push": push.to_json()})
        if self.making_way is not None:
            rec = replace(rec, notes={**rec.notes, "making_way_for": self.making_way[0]})
        self.context = remember_target(self.context, p, outcome)
        self._close_step(rec)
        self._judge(rec)
        if self.retried:  # the record says the engine let this failure pass for a retry
            rec = replace(rec, notes={**rec.notes, "retry": True})
            self.steps[-1] = rec
        return rec

    def _may_push(self, p: Proposal) -> bool:
        """Whether the object of ``p`` (no grasp) is to be pushed: the proposal has pushes,
        the world can push, this object was pushed fewer than ``push_tries`` times (an
        object counts as pushed when its region lies within 3 cm of where a push found or
        sent one), and no push left it where it was (within :data:`PUSH_MOVED_NOTHING` of a
        push's start: the same push would be planned and fail again)."""
        if not p.pushes or self.config.push_tries < 1 or not hasattr(self.world, "push"):
            return False
        xy = region_xy(p)
        if xy is None:
            return False
        before = sum(min(float(np.linalg.norm(xy - q)) for q in ends) < 0.03
                     for ends in self.pushed)
        still = any(float(np.linalg.norm(xy - start)) < PUSH_MOVED_NOTHING
                    for start, _ in self.pushed)
        return before < self.config.push_tries and not still

    def _push(self, p: Proposal, kw: dict[str, object]) -> tuple[PushCandidate | None, Outcome]:
        """Drag the object of ``p`` into the open: its pushes in turn while the world
        refuses them (at most ``grasp_tries``). Returns the push made and the outcome."""
        xy = region_xy(p)
        attempt = first_accepted_push(self.world, p.pushes, expected_instance(p),
                                      max(1, self.config.grasp_tries), **kw)
        c, r = attempt.made, attempt.result
        if c is None:
            return None, Outcome(False, failure="P", reason=f"{p.no_grasp_reason}; every push "
                                 f"refused ({'; '.join(attempt.refusals)})")
        self.last_pick = None
        if xy is not None:
            self.pushed.append((xy, xy + np.subtract(c.end[:2], c.start[:2])))
        if r.stopped:
            return c, Outcome(True, reason=r.reason, stopped=True, pushed=True)
        done = "pushed" if r.pushed else f"push stopped short ({r.reason})"
        return c, Outcome(True, reason=f"{done}: {c.why}; the next step looks again", pushed=True)

    def record(self) -> EpisodeRecord:
        return EpisodeRecord(self.instruction, tuple(self.steps), self.success,
                             self.stop_reason or "not finished", self.target, self.oracle_steps,
                             backends=self.pipeline.backends)

    # ------------------------------------------------------------------ rules

    def _judge(self, rec: StepRecord) -> None:
        """The one success rule and stop rule of an episode."""
        o = rec.outcome
        self.retried = False
        slips = 0  # picks of this object in a row that closed on nothing or lost it
        for f in reversed(self.failed):
            if not (f.moved and rec.mask is not None and f.same_object(rec.mask.mask)):
                break
            slips += 1
        if o.stopped:
            self._end(False, "emergency stop")
        elif o.placed and (o.held == self.target if self.target is not None
                           else rec.decision.is_target):
            self._end(True, "target placed in the blue bin" if self.target is not None
                      else "object the reasoner named as target placed")
        elif rec.failure in self.config.stop_on and o.executed and o.failure in ("P", "M") \
                and 0 < slips < self.config.pick_tries and self.k < self.config.max_steps:
            self.retried = True  # the gripper missed or lost it: observe again and retry
        elif rec.failure in self.config.stop_on:
            self._end(False, f"failure {rec.failure}: {o.reason or 'see step record'}")
        elif self.k >= self.config.max_steps:
            self._end(False, f"step limit {self.config.max_steps} reached")

    def _close_step(self, rec: StepRecord) -> None:
        self.steps.append(rec)
        self.pending = None
        self.grasp_index, self.operator = 0, "pending"

    def _end(self, success: bool, reason: str) -> None:
        self.done, self.success, self.stop_reason = True, success, reason

    def _require_running(self) -> None:
        if self.done:
            raise EpisodeError(f"the episode is over ({self.stop_reason}); start a new one")

    def _require_pending(self) -> Proposal:
        self._require_running()
        if self.pending is None:
            raise EpisodeError("no proposal yet: propose a step first")
        return self.pending


def same_grasp(T_a: np.ndarray, T_b: np.ndarray) -> bool:
    """Whether two grasp poses (4 x 4, graspnet axes, world [m]) are the same grasp:
    origins within ``RETRY_DISTANCE``, approaches and (unsigned) closing axes within
    ``RETRY_ANGLE_DEG``, as the grasper's own duplicate suppression judges."""
    cos_t = np.cos(np.radians(RETRY_ANGLE_DEG))
    return bool(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]) < RETRY_DISTANCE
                and T_a[:3, 0] @ T_b[:3, 0] > cos_t and abs(T_a[:3, 1] @ T_b[:3, 1]) > cos_t)


def run_episode(world: World, pipeline: Pipeline, instruction: str, target: int | None = None,
                config: EpisodeConfig | None = None,
                approve: Callable[[Proposal], Approval] = auto_approve,
                on_step: Callable[[StepRecord, Proposal], None] | None = None) -> EpisodeRecord:
    """Run one episode headless: an :class:`EpisodeStepper` driven by ``approve`` (the
    operator's answer per proposal; default: approve everything). ``target`` is the
    simulator's instance id of the requested object, for success and failure attribution
    (None: judged by the reasoner's own target)."""
    ep = EpisodeStepper(world, pipeline, instruction, target, config)
    while not ep.done:
        try:
            proposal = ep.propose()
        except EpisodeError:
            break
        answer = approve(proposal)
        if approve is not auto_approve:
            ep.approve()
        if answer.action == "reject":
            rec = ep.reject()
        else:
            if answer.action == "override" and answer.mark_id is not None:
                proposal = ep.override(answer.mark_id)
            if proposal.grasps:
                ep.select_grasp(min(answer.grasp_index, len(proposal.grasps) - 1))
            shown = ep.pending
            rec = ep.execute()
            proposal = replace(shown, times=rec.times) if shown is not None else proposal
        if on_step:
            on_step(rec, proposal)
    return ep.record()


def _alternatives(p: Proposal) -> list[int]:
    """The other free objects on the target the reasoner named (its plan's
    ``alternatives``, in its order), for a step that cannot pick its first choice."""
    try:
        plan = json.loads(p.decision.raw or "{}").get("plan") or {}
        return [int(a) for a in plan.get("alternatives", [])
                if int(a) in {m.id for m in p.marks}]
    except (ValueError, TypeError, AttributeError):
        return []


def arm_width(world: object, g: GraspCandidate) -> float:
    """The width [m] to hand ``world.pick_and_place`` (and its planner) for grasp ``g``.

    The executor (``robots.pick``) takes the object's width and opens the gripper to it
    plus its ``PickConfig.preshape_margin``; a grasper's ``width`` is already the opening
    whose fingers it checked for collisions, so the margin comes off here."""
    margin = getattr(getattr(world, "config", None), "preshape_margin", 0.0)
    return max(float(g.width) - float(margin), 0.0)


def region_xy(p: Proposal) -> np.ndarray | None:
    """World xy [m] of the centroid of the chosen mask's depth points (None: none)."""
    if p.mask is None:
        return None
    c = region_centroid(p.obs, p.mask.mask)
    return None if c is None else c[:2]


def region_centroid(obs: Observation, region: np.ndarray) -> np.ndarray | None:
    """World point (3,) [m]: the centroid of the depth points under ``region`` (H, W)
    bool (None: no valid depth there)."""
    ys, xs = np.nonzero(region)
    z = obs.depth[ys, xs]
    ok = np.isfinite(z) & (z > 0)
    if not ok.any():
        return None
    pts = obs.camera.deproject(np.stack([xs[ok], ys[ok]], axis=1), z[ok])
    return np.asarray(pts.mean(axis=0), dtype=float)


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
        notes={"acceptable": list(attr.acceptable)} if attr else {},
        recognitions=tuple(p.recognitions[i] for i in sorted(p.recognitions)),
        model_calls=tuple(c.to_json() for c in p.model_calls),
        grasp_funnel=p.grasp_funnel.to_json() if p.grasp_funnel is not None else None)


def remember_target(context: ReasonContext, p: Proposal, outcome: Outcome) -> ReasonContext:
    """Carry the target's world position and class to the next step."""
    d = p.decision
    removed = context.removed
    if outcome.placed and d.mark_id is not None:
        removed = (*removed, d.class_name)
    tid = d.target_id if d.target_id is not None else (d.mark_id if d.is_target else None)
    centre = region_centroid(p.obs, p.regions[tid]) if tid in p.regions else None
    if centre is None:
        return replace(context, removed=removed)
    label = next((m.label for m in p.marks if m.id == tid), "") or d.class_name
    return replace(context, removed=removed, remembered_target=tuple(centre.tolist()),
                   remembered_class=label)
