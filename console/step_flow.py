"""The console's step flow over the episode engine (:class:`pipeline.episode.EpisodeStepper`):
propose, override, choose a grasp, approve, execute, report; the session record of each
step; run-to-target (approve each step, then execute and propose the next).

The rules of an episode (success, stop settings, failure attribution, records) are the
engine's; this module adds only what is the console's: the episode numbering, the
approval gate, the proposal kept on screen after it ran, the session lines, the operator
notifications.
"""

from __future__ import annotations

import threading
from dataclasses import replace
from typing import Any, Protocol

from console.playback import Playback
from console.state import ConsoleError, PlanShown
from pipeline.episode import EpisodeConfig, EpisodeError, EpisodeStepper, step_record
from pipeline.records import Outcome, StepRecord
from pipeline.step import Pipeline, Proposal
from scenes.views import Observation

MAX_STEPS = 8
"""Step limit of an episode in the console."""


class StepHost(Protocol):
    """What the step flow needs of the console (:class:`console.controller.Controller`)."""

    world: Any
    pipeline: Pipeline | None
    target: int | None
    recorder: Any
    obs: Observation | None
    playback: Playback
    stop_event: threading.Event
    state_lock: threading.RLock

    def require_world(self) -> Any: ...

    def require_pipeline(self) -> Pipeline: ...

    def observe(self) -> None: ...

    def notify(self, level: str, title: str, body: str) -> None: ...

    def changed(self, *what: str) -> None: ...

    def progress(self, text: str | None) -> None: ...

    def mark(self, event: str) -> None: ...

    def step_meta(self) -> dict[str, Any]: ...


class StepFlow:
    """Per-step state of the console and the actions on it (run in the job thread)."""

    def __init__(self, ctl: StepHost, config: EpisodeConfig | None = None) -> None:
        self.ctl = ctl
        self.config = config or EpisodeConfig(max_steps=MAX_STEPS)
        self.stepper: EpisodeStepper | None = None
        self.number = 0  # episodes started in this console
        self.instruction = ""
        self.proposal: Proposal | None = None
        self.approved = False
        self.executed = False
        self.auto = False
        self.step_id: int | None = None
        self.last_outcome: Outcome | None = None
        self.last_record: StepRecord | None = None
        self.last_pick: Any = None
        self.plan: PlanShown | None = None

    # ------------------------------------------------------------------ state

    @property
    def k(self) -> int:
        return self.stepper.k if self.stepper is not None else 0

    @property
    def grasp_index(self) -> int:
        return self.stepper.grasp_index if self.stepper is not None else 0

    @property
    def operator(self) -> str:
        if self.stepper is None or self.stepper.pending is None:
            return self.last_record.operator if self.executed and self.last_record else "pending"
        return self.stepper.operator

    @property
    def done(self) -> bool:
        return self.stepper is None or self.stepper.done

    def clear(self) -> None:
        """A new scene: no proposal, no episode until an instruction starts one."""
        self.stepper = None
        self.instruction = ""
        self.proposal, self.step_id = None, None
        self.approved = self.executed = self.auto = False
        self.last_outcome = self.last_record = None
        self.plan = None

    def _new_episode(self, instruction: str) -> None:
        ctl = self.ctl
        self.number += 1
        self.instruction = instruction
        self.stepper = EpisodeStepper(ctl.world, ctl.pipeline, instruction, ctl.target, self.config)

    # ------------------------------------------------------------------ actions

    def run(self, instruction: str, auto: bool) -> None:
        """Propose a step for ``instruction`` (a new episode when it changed or the last one
        ended); ``auto``: run to the target, approving each step first."""
        instruction = (instruction or "").strip()
        if not instruction:
            raise ConsoleError("type an instruction first, e.g. 'the red mug'")
        self.ctl.require_world()
        self.ctl.require_pipeline()
        self._supersede()
        if self.stepper is None or instruction != self.instruction or self.stepper.done:
            self._new_episode(instruction)
        self.auto = auto
        self._propose()

    def rerun(self, instruction: str) -> None:
        """The current step again with an edited instruction: same observation, same
        episode memory."""
        instruction = (instruction or "").strip()
        if not instruction:
            raise ConsoleError("type the edited instruction first")
        self.ctl.require_world()
        self.ctl.require_pipeline()
        self._supersede()
        if self.stepper is None or self.stepper.done:
            self._new_episode(instruction)
        assert self.stepper is not None
        self.instruction = self.stepper.instruction = instruction
        self._propose()

    def _propose(self) -> None:
        ctl, ep = self.ctl, self.stepper
        assert ep is not None
        ep.pipeline = ctl.require_pipeline()  # backends may have changed since it started
        if ctl.obs is None:
            ctl.observe()
        ctl.progress(f"Step {ep.k + 1}: localize, mark, recognise, reason, segment, grasp…")
        ctl.mark("propose")
        try:
            p = ep.propose(ctl.obs)
        except EpisodeError as err:
            raise ConsoleError(str(err)) from None
        self._show(p)
        d = p.decision
        if not d.ok:
            self.auto = False
            ctl.notify("warning", f"No object chosen ({d.status})", d.rationale)
        elif ep.making_way is not None:
            blocked, first = ep.making_way
            ctl.notify("info", f"Mark {blocked} has no grasp: mark {first} first",
                       f"Mark {first} is in the way of every grasp on mark {blocked}: Approve "
                       f"and Execute pick it, then the next step looks again")
        elif not p.grasps and p.pushes:
            ctl.notify("info", "No grasp candidate: push first",
                       f"{p.no_grasp_reason} ({d.class_name}). {p.pushes[0].why}: Approve and "
                       "Execute push it (the orange arrow), then the next step picks it")
        elif not p.grasps:
            no_push = f"; no push either: {p.push_why}" if p.push_why else ""
            ctl.notify("warning", "No grasp candidate",
                       f"{p.no_grasp_reason} ({d.class_name}){no_push}: choose another mark "
                       "or re-run with an edited instruction")

    def _show(self, p: Proposal) -> None:
        ctl = self.ctl
        ep = self.stepper
        assert ep is not None
        rec = step_record(ep.k, p, Outcome(False, reason="awaiting the operator"), None,
                          ep.operator, ctl.target, None)
        with ctl.state_lock:
            self.proposal, self.approved, self.executed = p, False, False
            self.plan = None
            self.last_record = rec
            if ctl.recorder is not None:
                self.step_id = ctl.recorder.add_step(p, rec, ctl.step_meta())
        ctl.changed("proposal")

    def _supersede(self) -> None:
        """A proposal replaced before execution stays in the session as superseded."""
        rec = self.ctl.recorder
        if self.proposal is not None and not self.executed and rec is not None \
                and self.step_id is not None:
            rec.update_step(self.step_id, status="superseded")

    def override(self, mark_id: int) -> None:
        p = self.require_pending()
        if mark_id not in {m.id for m in p.marks}:
            raise ConsoleError(f"no mark {mark_id}; marks: {[m.id for m in p.marks]}")
        self._supersede()
        self.ctl.progress(f"Segmenting and grasping mark {mark_id}…")
        assert self.stepper is not None
        self._show(self.stepper.override(mark_id))
        pending = self.stepper.pending
        if not pending or not pending.grasps:
            self.ctl.notify("warning", "No grasp candidate",
                            pending.no_grasp_reason if pending else f"no grasp on mark {mark_id}")

    def select_grasp(self, index: int) -> bool:
        """Choose grasp ``index``; True when an approved step must be planned again
        (:meth:`replan`)."""
        self.require_pending()
        assert self.stepper is not None
        try:
            self.stepper.select_grasp(index)
        except EpisodeError as err:
            raise ConsoleError(str(err)) from None
        return self.approved and (self.plan is None or self.plan.grasp_index != index)

    def replan(self) -> None:
        """Preview the approved step's motion again (its grasp changed)."""
        self.require_pending()
        if not self.approved:
            raise ConsoleError("approve the proposal first: Approve plans its motion")
        self._plan()
        self.ctl.changed("proposal")

    def _plan(self) -> None:
        """Preview the motion of the selected grasp, without moving (a world that cannot
        plan ahead, e.g. a real cell's driver, plans at Execute)."""
        ctl, p, ep = self.ctl, self.proposal, self.stepper
        assert p is not None and ep is not None
        with ctl.state_lock:
            self.plan = None
        w = ctl.require_world()
        planner = getattr(w, "plan_pick", None)
        if planner is None or not p.grasps:
            return
        from pipeline.episode import arm_width, expected_instance

        index = min(ep.grasp_index, len(p.grasps) - 1)
        g = p.grasps[index]
        ctl.progress(f"Step {ep.k + 1}: planning the motion of grasp {index + 1}…")
        ctl.mark("plan")
        preview = planner(g.T_world_tcp, arm_width(w, g), expected_instance(p))
        shown = PlanShown(preview, preview.samples(w.kin, w.config), index)
        with ctl.state_lock:
            self.plan = shown
        ctl.changed("plan")
        if not preview.ok:
            ctl.notify("warning", f"Grasp {index + 1} cannot be executed as planned",
                       f"{shown.summary} Choose another grasp or mark; Execute would record "
                       "this refusal (failure P) without moving.")

    def approve(self) -> None:
        p = self.require_pending()
        if self.approved:
            raise ConsoleError("already approved: press Execute")
        if not p.decision.ok:
            raise ConsoleError(f"nothing to approve: the reasoner answered "
                               f"{p.decision.status} ({p.decision.rationale}); choose a mark "
                               "(Override) or re-run with an edited instruction")
        ctl = self.ctl
        assert self.stepper is not None
        with ctl.state_lock:
            self.stepper.approve()
            self.approved = True
        self._plan()
        if ctl.recorder is not None and self.step_id is not None and self.last_record:
            ctl.recorder.update_step(self.step_id, status="approved",
                                     record=replace(self.last_record,
                                                    operator=self.stepper.operator),
                                     extra={"approved_by": getattr(ctl, "job_actor", None)})
        ctl.changed("proposal")
        if self.auto:
            self.execute()

    def execute(self) -> None:
        """Execute the approved proposal with its selected grasp (the engine picks, judges
        and remembers), then observe, record and report."""
        p = self.require_pending()
        if not self.approved:
            raise ConsoleError("approve the proposal first (or override it)")
        ctl, ep = self.ctl, self.stepper
        assert ep is not None
        w = ctl.require_world()
        ctl.stop_event.clear()
        if p.grasps:
            ctl.progress(f"Step {ep.k + 1}: executing grasp {ep.grasp_index + 1} (planning)…")
        elif p.pushes:
            ctl.progress(f"Step {ep.k + 1}: pushing the object into the open (planning)…")
        ctl.playback.begin(w.joint_state().q)
        ctl.mark("execute")
        shown = self.plan
        plan = shown.preview if shown is not None and shown.grasp_index == ep.grasp_index \
            else None
        rec = ep.execute(on_joint_state=ctl.playback.on_joint_state, stop=ctl.stop_event,
                         plan=plan)
        self.last_pick = ep.last_pick
        with ctl.state_lock:
            self.executed, self.last_outcome, self.last_record = True, rec.outcome, rec
            self.proposal = replace(p, times=rec.times)
            self.plan = None
        if ctl.recorder is not None and self.step_id is not None:
            from pipeline.episode import expected_instance

            extra: dict[str, Any] = {"expected_instance": expected_instance(p),
                                     "executed_by": getattr(ctl, "job_actor", None)}
            if shown is not None:
                extra["plan"] = {"grasp": shown.grasp_index, "ok": shown.ok,
                                 "summary": shown.summary,
                                 "executed": getattr(ep.last_pick, "plan_note", "")}
            ctl.recorder.update_step(self.step_id, record=rec, status="executed", extra=extra)
        if rec.outcome.executed or rec.outcome.stopped:
            ctl.playback.stream(w.joint_state(), force=True)
            ctl.observe()
        ctl.changed("scene", "proposal", "outcome", "episode", "plan")
        self._report(rec)

    def _report(self, rec: StepRecord) -> None:
        ctl, ep = self.ctl, self.stepper
        assert ep is not None
        o = rec.outcome
        name = rec.decision.class_name or "object"
        if o.stopped:
            ctl.notify("warning", "Emergency stop", "The arm holds where it stopped. Press "
                       "Home arm to park it, or Reset scene.")
        elif o.pushed and not rec.failure:
            ctl.notify("info", f"Pushed the {name} into the open",
                       f"{o.reason}." + ("" if self.auto else " Run step to pick it."))
        elif o.placed:
            fail = f" (failure {rec.failure})" if rec.failure else ""
            ctl.notify("info", f"Placed the {name} in the blue bin{fail}",
                       "Target reached." if ep.success else
                       f"Episode over: {ep.stop_reason}." if ep.done else
                       "Obstacle removed; next step.")
        else:
            retry = (f"; Run step to observe the bin again and try once more ({ep.config.pick_tries}"
                     " tries per object)" if rec.notes.get("retry") and not self.auto else "")
            ctl.notify("warning", f"Step {rec.index + 1} failed"
                       f"{' (' + rec.failure + ')' if rec.failure else ''}",
                       (o.reason or "see the step record") + retry)
        if ep.done and not ep.success and ep.stop_reason.startswith("step limit"):
            ctl.notify("warning", "Step limit", f"{self.config.max_steps} steps without "
                       "reaching the target")
        with ctl.state_lock:
            auto = self.auto and not ep.done
            if not auto:
                self.auto = False
        if auto:
            self._propose()

    # ------------------------------------------------------------------ checks

    def require_pending(self) -> Proposal:
        p = self.proposal
        if p is None:
            raise ConsoleError("no proposal yet: type an instruction and press Run step")
        if self.executed or self.stepper is None or self.stepper.pending is None:
            raise ConsoleError("this step was executed already: press Run step for the next one")
        return p
