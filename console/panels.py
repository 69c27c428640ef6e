"""The console's GUI panels: one class per folder, each built on ``server.gui`` (shared by
every browser tab) and refreshed from a :class:`console.controller.ConsoleState`.

Every callback goes through :func:`guarded`, so an exception in one handler becomes a
notification and a log line, never a dead server. Action buttons are disabled while an
action runs (the controller also refuses a second action, so a double click never runs
twice); the emergency stop is never disabled.
"""

from __future__ import annotations

import functools
import logging
import threading
from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from console.controller import Controller
from console.state import FAILURE_KINDS, Annotation, ConsoleState
from console.step_text import model_calls_markdown, recognitions_line
from console.suggest import DIFFICULTIES
from console.terminal import printable

log = logging.getLogger("freegrasp.console")
NONE = "—"
SPEEDS = {"real time": 1.0, "2x": 2.0, "4x": 4.0, "as fast as possible": 0.0}


def guarded(ctl: Controller, fn: Callable[..., Any]) -> Callable[..., None]:
    """``fn`` with exceptions turned into an error notification and a log line, run as the
    tab whose event called it (:meth:`Controller.acting`)."""

    @functools.wraps(fn)
    def run(*args: Any) -> None:
        try:
            with ctl.acting(getattr(args[0], "client_id", None) if args else None):
                fn(*args)
        except Exception as err:
            log.exception("GUI handler %s failed", getattr(fn, "__name__", fn))
            ctl.notify("error", "Console error", f"{type(err).__name__}: {err}")

    return run


def _from_user(event: Any) -> bool:
    """Whether a GUI update came from a browser (not from the server setting a value)."""
    return getattr(event, "client_id", None) is not None


def _set_options(dd: viser.GuiDropdownHandle, options: list[str], value: str | None = None) -> None:
    opts = tuple(options) or (NONE,)
    if tuple(dd.options) != opts:
        dd.options = opts
    want = value if value in opts else opts[0]
    if dd.value != want:
        dd.value = want


def _mark_id(text: str) -> int | None:
    head = str(text).split(":")[0].strip()
    return int(head) if head.isdigit() else None


def _tilt_deg(g: Any) -> float:
    return float(np.degrees(np.arccos(np.clip(-g.approach_world[2], -1.0, 1.0))))


def grasp_option(k: int, g: Any) -> str:
    return (f"{k + 1}: score {g.score:.2f}, {g.width * 1000:.0f} mm, "
            f"tilt {_tilt_deg(g):.0f}°")


def decision_markdown(state: ConsoleState) -> str:
    """The reasoner's decision, its rationale and the stage timings."""
    p = state.proposal
    if state.image_only is not None and p is None:
        return "*A real FreeGraspData image: no simulation, so no step to run.*"
    if p is None:
        return "*No decision yet: type an instruction and press **Run step**.*"
    d, t = p.decision, p.times
    if d.ok:
        kind = "the **target**" if d.is_target else "an **obstacle** on the target"
        head = f"**Mark {d.mark_id}** — {d.class_name or 'object'} — {kind}"
    else:
        tied = f" (tied: {', '.join(map(str, d.tied))})" if d.tied else ""
        head = f"**No object chosen**: {d.status}{tied}"
    who = {"pending": "awaiting approval", "approved": "approved",
           "overridden": "overridden by the operator"}.get(state.operator, state.operator)
    if state.executed:
        who = "executed"
    step = state.episode_step + (0 if state.executed else 1)
    lines = [f"{head}  \n*step {step} of episode {state.episode} · {who}*", "", f"> {d.rationale or '(no rationale)'}", "",
             f"Times [s]: localize {t.localize:.2f} · mark {t.mark:.2f} · reason {t.reason:.2f} · "
             f"segment {t.segment:.2f} · grasp {t.grasp:.2f} · **decision {t.decision:.2f}**"
             + (f" · execute {t.execute:.1f}" if t.execute else "")]
    if p.recognitions:
        lines += ["", recognitions_line([
            {"mark_id": g.mark_id, "classes": g.classes, "colours": g.colours,
             "known": g.known, "reason": g.reason}
            for _, g in sorted(p.recognitions.items())])]
    if p.model_calls:
        lines += ["", model_calls_markdown(p.model_calls)]
    return "\n".join(lines)


def outcome_markdown(state: ConsoleState) -> str:
    r = state.last_record
    if r is None or not state.executed:
        return "*Nothing executed in this step yet.*"
    o = r.outcome
    res = "**placed in the blue bin**" if o.placed else "**not placed**"
    held = f"held object {o.held}" if o.held is not None else "held nothing"
    fail = f" · failure **{r.failure}**" if r.failure else ""
    why = f"  \n{o.reason}" if o.reason and o.reason != "ok" else ""
    return f"**Step {r.index + 1}**: {res} · {held}{fail}{why}"


# ----------------------------------------------------------------------------- panels


class StatusPanel:
    """Top of the panel: what the console is doing, with an animated bar while busy."""

    def __init__(self, gui: viser.GuiApi, ctl: Controller) -> None:
        self.ctl = ctl
        self.text = gui.add_markdown("**Starting…**", order=0)
        self.bar = gui.add_progress_bar(100.0, animated=True, visible=False, order=0.1)
        self._progress: str | None = None

    def progress(self, text: str | None) -> None:
        self._progress = text
        if text and self.ctl.busy:
            self.text.content = f"Busy: **{self.ctl.busy}** — {text}"

    def refresh(self, state: ConsoleState, changed: frozenset[str]) -> None:
        self.bar.visible = state.busy is not None
        if state.busy is not None:
            extra = f" — {self._progress}" if self._progress else ""
            self.text.content = f"Busy: **{state.busy}**{extra}"
            return
        where = state.source.label if state.source else "no scene"
        ep = f" · episode {state.episode}, {state.episode_step} step(s) done" \
            if state.instruction else ""
        warm = "" if state.backends else " · *backends warming up…*"
        self.text.content = f"**Ready** · {where}{ep}{warm}"


class InstructionPanel:
    def __init__(self, gui: viser.GuiApi, ctl: Controller) -> None:
        self.ctl = ctl
        with gui.add_folder("Instruction", order=1):
            self.text = gui.add_text("Instruction", "", hint="e.g. 'the mug behind the book'")
            self.hint = gui.add_markdown("", visible=False)
            self.run_step = gui.add_button("Run step", icon=viser.Icon.PLAYER_PLAY,
                                           hint="localize, mark, reason, segment, grasp; "
                                           "then wait for approval")
            self.run_target = gui.add_button("Run to target", icon=viser.Icon.PLAYER_TRACK_NEXT,
                                             hint="steps until the target is in the blue bin, "
                                             "with your approval each time")
        self.run_step.on_click(guarded(ctl, lambda _e: self.on_run_step()))
        self.run_target.on_click(guarded(ctl, lambda _e: self.on_run_to_target()))
        self._hint: str | None = None

    def on_run_step(self) -> None:
        self.ctl.run_step(self.text.value)

    def on_run_to_target(self) -> None:
        self.ctl.run_to_target(self.text.value)

    def refresh(self, state: ConsoleState, changed: frozenset[str]) -> None:
        can = state.can_run and state.image_only is None
        self.run_step.disabled = self.run_target.disabled = not can
        if "scenario" in changed and state.instruction_hint != self._hint:
            self._hint = state.instruction_hint
            if state.instruction_hint:
                self.text.value = state.instruction_hint
                self.hint.content = f"Scenario instruction: *{state.instruction_hint}*"
            self.hint.visible = bool(state.instruction_hint)


class DecisionPanel:
    """The marked image as the reasoner saw it, its decision and the override controls."""

    def __init__(self, gui: viser.GuiApi, ctl: Controller, instruction: InstructionPanel) -> None:
        self.ctl = ctl
        self.instruction = instruction
        with gui.add_folder("Decision", order=2):
            self.image = gui.add_image(np.zeros((48, 64, 3), np.uint8), label="what the reasoner saw",
                                       format="png")
            self.text = gui.add_markdown(decision_markdown_empty())
            self.graph = gui.add_image(np.zeros((8, 8, 3), np.uint8), visible=False,
                                       label="the occlusion graph it estimated", format="png")
            self.marks = gui.add_dropdown("Override mark", (NONE,),
                                          hint="pick another mark, or click its sphere in 3D")
            self.override = gui.add_button("Override with this mark", icon=viser.Icon.HAND_FINGER)
            self.rerun = gui.add_button("Re-run with edited instruction", icon=viser.Icon.REFRESH)
        self.override.on_click(guarded(ctl, lambda _e: self.on_override()))
        self.rerun.on_click(guarded(ctl, lambda _e: self.on_rerun()))
        self._shown: int | None = None

    def on_override(self) -> None:
        mid = _mark_id(self.marks.value)
        if mid is None:
            self.ctl.notify("warning", "Override", "choose a mark in the list first")
            return
        self.ctl.override_mark(mid)

    def on_rerun(self) -> None:
        self.ctl.rerun(self.instruction.text.value)

    def refresh(self, state: ConsoleState, changed: frozenset[str]) -> None:
        p = state.proposal
        busy = state.busy is not None
        self.override.disabled = busy or not state.pending
        self.rerun.disabled = busy or state.obs is None or state.image_only is not None
        if not changed & {"proposal", "scenario", "scene"}:
            return
        self.text.content = decision_markdown(state)
        if p is not None:
            if self._shown != id(p.marked):
                self.image.image = p.marked
                self._shown = id(p.marked)
                from console.recording import belief_picture, beliefs  # recording: no GUI

                pic = belief_picture(beliefs({"decision": {"raw": p.decision.raw}}), p.marks)
                if pic is not None:
                    self.graph.image = pic
                self.graph.visible = pic is not None
            opts = [f"{m.id}: {m.label}" if m.label else f"{m.id}" for m in p.marks]
            chosen = next((o for o in opts if _mark_id(o) == p.decision.mark_id), None)
            _set_options(self.marks, opts, chosen)
        else:
            img = state.image_only.rgb if state.image_only is not None else \
                state.obs.rgb if state.obs is not None else None
            if img is not None and self._shown != id(img):
                self.image.image = img
                self._shown = id(img)
            self.graph.visible = False
            _set_options(self.marks, [])


def decision_markdown_empty() -> str:
    return "*No decision yet: type an instruction and press **Run step**.*"


class GraspPanel:
    def __init__(self, gui: viser.GuiApi, ctl: Controller) -> None:
        self.ctl = ctl
        with gui.add_folder("Grasps", order=3):
            self.choice = gui.add_dropdown("Grasp", (NONE,),
                                           hint="candidates best first; or click a knob in 3D")
            self.text = gui.add_markdown("*No grasp candidates.*")
        self.choice.on_update(guarded(ctl, self.on_choice))

    def on_choice(self, event: Any) -> None:
        if not _from_user(event):
            return
        head = str(self.choice.value).split(":")[0]
        if head.isdigit():
            self.ctl.select_grasp(int(head) - 1)

    def refresh(self, state: ConsoleState, changed: frozenset[str]) -> None:
        self.choice.disabled = state.busy is not None or not state.pending
        if not changed & {"proposal", "grasp", "scene", "scenario"}:
            return
        p = state.proposal
        grasps = p.grasps if p is not None else ()
        opts = [grasp_option(k, g) for k, g in enumerate(grasps)]
        _set_options(self.choice, opts, opts[state.grasp_index] if opts else None)
        if grasps:
            g = grasps[state.grasp_index]
            x, y, z = g.T_world_grasp[:3, 3]
            self.text.content = (f"{len(grasps)} candidates; selected **{state.grasp_index + 1}** "
                                 f"at ({x:.3f}, {y:.3f}, {z:.3f}) m, width {g.width * 1000:.0f} mm")
        else:
            why = printable(p.grasp_funnel.line()) if p is not None and p.grasp_funnel \
                else "no reason given"
            if p is None or not p.decision.ok:
                self.text.content = "*No grasp candidates.*"
            elif p.pushes:
                self.text.content = (f"**No grasp candidate on the chosen object** ({why}). "
                                     f"**Push first** (orange arrow): "
                                     f"{printable(p.pushes[0].why)}; Approve and Execute to "
                                     "push, then Run step to pick it.")
            else:
                no_push = f" No push either: {printable(p.push_why)}." if p.push_why else ""
                self.text.content = (f"**No grasp candidate on the chosen object** ({why})."
                                     f"{no_push} Override or re-run.")


class ExecutePanel:
    def __init__(self, gui: viser.GuiApi, ctl: Controller) -> None:
        self.ctl = ctl
        with gui.add_folder("Execute", order=4):
            self.approve = gui.add_button("Approve", color="green", icon=viser.Icon.CHECK)
            self.execute = gui.add_button("Execute", color="blue", icon=viser.Icon.ROBOT)
            self.stop = gui.add_button("Emergency stop", color="red", icon=viser.Icon.HAND_STOP)
            self.home = gui.add_button("Home arm", icon=viser.Icon.HOME)
            self.speed = gui.add_dropdown("Playback", tuple(SPEEDS),
                                          initial_value=_speed_name(ctl.speed))
            self.text = gui.add_markdown(outcome_markdown_empty())
        self.approve.on_click(guarded(ctl, lambda _e: ctl.approve()))
        self.execute.on_click(guarded(ctl, lambda _e: ctl.execute()))
        self.stop.on_click(guarded(ctl, lambda _e: ctl.stop()))
        self.home.on_click(guarded(ctl, lambda _e: ctl.home()))
        self.speed.on_update(guarded(ctl, lambda _e: ctl.set_speed(SPEEDS[self.speed.value])))

    def refresh(self, state: ConsoleState, changed: frozenset[str]) -> None:
        self.approve.disabled = not state.can_approve
        self.execute.disabled = not state.can_execute
        self.home.disabled = state.busy is not None or state.obs is None \
            or state.image_only is not None
        self.stop.disabled = False
        if changed & {"outcome", "proposal", "scene", "scenario"}:
            self.text.content = outcome_markdown(state)


def outcome_markdown_empty() -> str:
    return "*Nothing executed yet.*"


def _speed_name(speed: float) -> str:
    return min(SPEEDS, key=lambda k: abs(SPEEDS[k] - speed))


class ScenePanel:
    def __init__(self, gui: viser.GuiApi, ctl: Controller, seed: int = 0) -> None:
        self.ctl = ctl
        with gui.add_folder("Scene", order=5):
            self.seed = gui.add_number("Seed", initial_value=int(seed), step=1, min=0)
            self.objects = gui.add_number("Objects (0 = random 4-20)", initial_value=0,
                                          step=1, min=0, max=20)
            self.difficulty = gui.add_dropdown(
                "Target difficulty", ("any", *DIFFICULTIES), initial_value="any",
                hint="a scene with a target this deep in the pile, and an instruction to try")
            self.new = gui.add_button("New scene", icon=viser.Icon.DICE)
            self.reset = gui.add_button("Reset scene", icon=viser.Icon.REFRESH)
            self.truth = gui.add_checkbox("Show ground truth", False,
                                          hint="acceptable first picks and the occlusion graph")
            self.truth_text = gui.add_markdown("", visible=False)
            self.truth_image = gui.add_image(np.zeros((8, 8, 3), np.uint8), visible=False,
                                             label="ground truth: outlines | occlusion graph")
        self.new.on_click(guarded(ctl, lambda _e: self.on_new()))
        self.reset.on_click(guarded(ctl, lambda _e: ctl.reset_scene()))

    def on_new(self) -> None:
        n = int(self.objects.value)
        wish = str(self.difficulty.value)
        self.ctl.new_scene(int(self.seed.value), n if n > 0 else None,
                           None if wish == "any" else wish)

    def refresh(self, state: ConsoleState, changed: frozenset[str]) -> None:
        busy = state.busy is not None
        self.new.disabled = busy
        self.reset.disabled = busy or state.obs is None or state.image_only is not None


class DatasetPanel:
    def __init__(self, gui: viser.GuiApi, ctl: Controller, root: str = "") -> None:
        self.ctl = ctl
        with gui.add_folder("Dataset", order=6, expand_by_default=False):
            self.folder = gui.add_text("Folder", root, hint="our build, or the real FreeGraspData")
            self.open = gui.add_button("Open", icon=viser.Icon.FOLDER_OPEN)
            self.category = gui.add_dropdown("Category", ("all",),
                                             hint="the rows of one of the paper's categories")
            self.scenario = gui.add_dropdown("Scenario", (NONE,),
                                             hint="a row and its instruction; sets Row")
            self.row = gui.add_number("Row", initial_value=0, step=1, min=0)
            self.preview = gui.add_markdown("*No dataset open.*")
            self.load = gui.add_button("Load scenario", icon=viser.Icon.DOWNLOAD)
        self.open.on_click(guarded(ctl, lambda _e: self.on_open()))
        self.load.on_click(guarded(ctl, lambda _e: ctl.load_scenario(int(self.row.value))))
        self.row.on_update(guarded(ctl, lambda _e: self._preview()))
        self.category.on_update(guarded(ctl, lambda _e: self._fill_scenarios()))
        self.scenario.on_update(guarded(ctl, lambda _e: self._pick_scenario()))

    def _fill_scenarios(self) -> None:
        """The Scenario list: the open dataset's rows of the chosen category."""
        ds = self.ctl.dataset
        cat = str(self.category.value)
        rows = [] if ds is None else [scenario_option(k, r) for k, r in enumerate(ds)
                                      if cat == "all" or r.category == cat]
        _set_options(self.scenario, rows)

    def _pick_scenario(self) -> None:
        text = str(self.scenario.value)
        if text != NONE and int(text.split(":", 1)[0]) != int(self.row.value):
            self.row.value = int(text.split(":", 1)[0])

    def on_open(self) -> None:
        self.ctl.open_dataset(str(self.folder.value).strip())

    def _preview(self) -> None:
        ds = self.ctl.dataset
        if ds is None:
            self.preview.content = "*No dataset open.*"
            return
        k = int(self.row.value)
        if not 0 <= k < len(ds):
            self.preview.content = f"*Row {k} out of range (0..{len(ds) - 1}).*"
            return
        s = ds[k]
        others = [r.annotation for r in ds if r.scene_id == s.scene_id and r.target == s.target
                  and r.split != s.split]
        sim = "simulated" if self.ctl.scene_folder(k) is not None else "image only (real)"
        lines = [f"**Row {k}** of {len(ds)} · scene {s.scene_id} · {s.category} · {sim}",
                 f"target object {s.target_instance}, first picks "
                 f"{list(s.first_pick_instances)}", "", f"> {s.annotation}"]
        lines += [f"> *also:* {a}" for a in others]
        self.preview.content = "\n".join(lines)

    def refresh(self, state: ConsoleState, changed: frozenset[str]) -> None:
        busy = state.busy is not None
        self.open.disabled = busy
        self.load.disabled = busy or state.dataset_root is None
        if "dataset" in changed:
            if state.dataset_root is not None:
                if str(self.folder.value).strip() != str(state.dataset_root):
                    self.folder.value = str(state.dataset_root)
                self.row.max = max(0, state.dataset_rows - 1)
            ds = self.ctl.dataset
            present = {r.category for r in ds} if ds is not None else set()
            _set_options(self.category, ["all", *(c for c in CATEGORY_ORDER if c in present),
                                         *sorted(present - set(CATEGORY_ORDER))], "all")
            self._fill_scenarios()
            self._preview()


CATEGORY_ORDER = tuple(f"{d} {w} ambiguity" for d in ("Easy", "Medium", "Hard")
                       for w in ("without", "with"))
"""The paper's categories, in its tables' order."""


def scenario_option(k: int, row: Any, width: int = 60) -> str:
    """``"12: Medium with ambiguity · the mug under the book"`` (the instruction cut to
    ``width`` characters): one Scenario entry, its row number first."""
    text = " ".join(str(row.annotation).split())
    if len(text) > width:
        text = text[:width - 1] + "…"
    return f"{k}: {row.category} · {text}"


class BackendPanel:
    """The backends in use; dropdowns offer the usable ones (``freegrasp doctor``'s view)
    plus the one in use, and a switch keeps the config's options of unchanged stages.

    Which backends are usable is checked in a thread of its own once the backends in use
    are warm (the check imports the model libraries: seconds that would otherwise hold the
    interpreter lock while the first scene is built): until ``checked`` is set the
    dropdowns offer only the backends in use and the panel says it is checking."""

    def __init__(self, gui: viser.GuiApi, ctl: Controller) -> None:
        from pipeline.backends import REGISTRY

        self.ctl = ctl
        self.stages: dict[str, viser.GuiDropdownHandle] = {}
        with gui.add_folder("Backends", order=7, expand_by_default=False):
            for stage in REGISTRY:
                current = getattr(ctl.choice, stage)
                self.stages[stage] = gui.add_dropdown(stage.capitalize(), (current,),
                                                      initial_value=current)
            self.apply = gui.add_button("Apply backends", icon=viser.Icon.PLUG)
            self.checking = gui.add_markdown("*Checking which other backends are usable "
                                             "here ...*")
            self.text = gui.add_markdown("")
        self.apply.on_click(guarded(ctl, lambda _e: self.on_apply()))
        self.checked = threading.Event()
        threading.Thread(target=self._offer_usable, name="backend-check", daemon=True).start()

    def _offer_usable(self) -> None:
        """Offer every usable backend beside the one in use (``freegrasp doctor``)."""
        from pipeline.backends import REGISTRY
        from pipeline.tools.doctor import diagnose, usable_names

        try:
            self.ctl.warm_up_ended.wait(300.0)
            usable = usable_names(diagnose(self.ctl.choice))
            for stage, options in REGISTRY.items():
                current = str(self.stages[stage].value)
                offered = [n for n in options if n in usable.get(stage, ()) or n == current]
                self.stages[stage].options = tuple(offered or [current])
            self.checking.content = ""
        except Exception as err:  # the panel keeps the backends in use; say why no others
            self.checking.content = (f"Could not check the other backends ({err}); "
                                     "`freegrasp doctor` says more.")
        finally:
            self.checked.set()

    def on_apply(self) -> None:
        from pipeline.backend_config import with_flags

        self.ctl.set_backends(with_flags(self.ctl.choice,
                                         **{s: str(d.value) for s, d in self.stages.items()}))

    def refresh(self, state: ConsoleState, changed: frozenset[str]) -> None:
        self.apply.disabled = state.busy is not None
        if "backends" in changed:
            self.text.content = "In use: " + (", ".join(f"{k} **{v}**" for k, v in
                                                        state.backends.items()) or "none") \
                + f"  \nMark labels: {state.choice.labels}"


class AnnotatePanel:
    """Per step: failure kinds, a note, the correct answer; saved with the step record."""

    def __init__(self, gui: viser.GuiApi, ctl: Controller) -> None:
        self.ctl = ctl
        with gui.add_folder("Annotate", order=8, expand_by_default=False):
            self.step = gui.add_dropdown("Step", (NONE,))
            self.kinds = {k: gui.add_checkbox(_kind_label(k), False) for k in FAILURE_KINDS}
            self.note = gui.add_text("Note", "", multiline=True)
            self.correct_mark = gui.add_dropdown("Correct mark", (NONE,),
                                                 hint="the object that should have been picked")
            self.correct_grasp = gui.add_dropdown("Correct grasp", (NONE,))
            self.target_mark = gui.add_dropdown("Target mark", (NONE,),
                                                hint="the object the instruction means")
            self.save = gui.add_button("Save annotation", icon=viser.Icon.DEVICE_FLOPPY)
            self.text = gui.add_markdown("")
        self.save.on_click(guarded(ctl, lambda _e: self.on_save()))
        self.step.on_update(guarded(ctl, lambda _e: self._load_step()))
        self._latest: int | None = None

    def selected_step(self) -> int | None:
        head = str(self.step.value).lstrip("#").split(" ")[0]
        return int(head) if head.isdigit() else None

    def on_save(self) -> None:
        sid = self.selected_step()
        if sid is None:
            self.ctl.notify("warning", "Annotate", "no step to annotate yet")
            return
        cg = str(self.correct_grasp.value).split(":")[0]
        ann = Annotation(tuple(k for k, c in self.kinds.items() if c.value), str(self.note.value),
                         _mark_id(self.correct_mark.value),
                         int(cg) - 1 if cg.isdigit() else None, _mark_id(self.target_mark.value))
        self.ctl.annotate(sid, ann)
        folder = self.ctl.recorder.folder if self.ctl.recorder else ""
        self.text.content = f"Saved step #{sid} to `{folder}/steps.jsonl`."
        self.ctl.notify("info", "Annotation saved", f"step #{sid}")

    def _load_step(self) -> None:
        """Fill the fields from the chosen step's line (marks, grasps, saved annotation)."""
        sid, rec = self.selected_step(), self.ctl.recorder
        if sid is None or rec is None:
            return
        line = rec.line(sid)
        marks = [f"{m['id']}: {m['label']}" if m.get("label") else f"{m['id']}"
                 for m in line["record"]["marks"]]
        grasps = [f"{k + 1}: score {g['score']:.2f}, {g['width'] * 1000:.0f} mm"
                  for k, g in enumerate(line["record"]["grasps"])]
        ann = line.get("annotation") or {}
        for k, c in self.kinds.items():
            c.value = k in (ann.get("failures") or [])
        self.note.value = ann.get("note") or ""
        _set_options(self.correct_mark, [NONE, *marks],
                     next((m for m in marks if _mark_id(m) == ann.get("correct_mark")), NONE))
        _set_options(self.correct_grasp, [NONE, *grasps],
                     grasps[ann["correct_grasp"]] if ann.get("correct_grasp") is not None
                     and ann["correct_grasp"] < len(grasps) else NONE)
        _set_options(self.target_mark, [NONE, *marks],
                     next((m for m in marks if _mark_id(m) == ann.get("target_mark")), NONE))
        failure = line["record"].get("failure")
        self.text.content = (f"Simulator attribution: **{failure}**" if failure else
                             "Simulator attribution: none") + f" · status {line['status']}"

    def refresh(self, state: ConsoleState, changed: frozenset[str]) -> None:
        self.save.disabled = state.session is None or not state.session_steps
        if not changed & {"proposal", "annotation", "outcome"}:
            return
        opts = [text for _, text in state.session_steps]
        latest = state.session_steps[0][0] if state.session_steps else None
        current = self.selected_step()
        keep = current if latest == self._latest else latest  # follow new steps
        self._latest = latest
        want = next((t for i, t in state.session_steps if i == keep), None)
        before = self.step.value
        _set_options(self.step, opts, want)
        if self.step.value != before or "outcome" in changed or keep == latest:
            self._load_step()


def _kind_label(kind: str) -> str:
    return {"S": "S: wrong segmentation", "P": "P: bad grasp pose",
            "M": "M: lost in motion", "wrong target": "Wrong target",
            "other": "Other"}[kind]
