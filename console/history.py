"""The live console's step history: every step of this session (newest first) with its
marked image, decision, outcome, failure kind and the operator's action, and, on request,
the step in 3D as it was (its point cloud, marks, mask and grasp candidates).

The steps are read back from the session folder (:func:`console.recording.open_recording`),
so what the history shows is what was recorded. :func:`draw_recorded_step` is shared with
the read-only review (:mod:`console.review`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import viser

from console.recording import RecordedStep, Recording, open_recording, step_markdown
from console.scene_draw import SceneDrawer
from console.state import ConsoleState
from scenes.errors import DatasetError

NO_STEP = "(no step yet)"
MASK_TINT = np.array([40, 200, 255], np.float32)


def with_mask(image: np.ndarray, mask: np.ndarray | None, alpha: float = 0.45) -> np.ndarray:
    """``image`` with ``mask`` (same H, W) tinted, for the chosen object."""
    if mask is None or mask.shape != image.shape[:2]:
        return image
    out = image.astype(np.float32)
    out[mask] = (1 - alpha) * out[mask] + alpha * MASK_TINT
    return out.astype(np.uint8)


def draw_recorded_step(draw: SceneDrawer, step: RecordedStep) -> Any:
    """Draw ``step`` in 3D as it was recorded (its cloud, marks, grasps, mask); returns its
    observation (None for a recording without depth: then only the marks are cleared)."""
    obs = step.observation()
    draw.draw_observation(obs)
    draw.draw_marks(obs, step.marks(), step.record["decision"]["mark_id"])
    chosen = step.record.get("chosen_grasp")
    draw.draw_grasps(step.grasps() if obs is not None else [],
                     chosen if chosen is not None else -1)
    draw.highlight(step.mask())
    return obs


def operator_line(step: RecordedStep) -> str:
    """Who did what to a recorded step: the operator's action and the tabs."""
    op = step.record.get("operator", "")
    tabs = [f"{what} by {step.tabs[key]}" for what, key in
            (("proposed", "by"), ("approved", "approved_by"), ("executed", "executed_by"))
            if step.tabs.get(key)]
    return f"Operator: **{op or 'none'}**" + (f" ({', '.join(tabs)})" if tabs else "")


class HistoryPanel:
    """The "History" folder. ``show_3d(step | None)`` is the app's: draw a recorded step in
    place of the live scene, or go back to live (None)."""

    def __init__(self, gui: viser.GuiApi, ctl: Any, show_3d: Any) -> None:
        self.ctl = ctl
        self._show_3d = show_3d
        self.recording: Recording | None = None
        self._seen: tuple[tuple[int, str], ...] | None = None
        with gui.add_folder("History", order=7, expand_by_default=False):
            self.step = gui.add_dropdown("Step", (NO_STEP,),
                                         hint="this session's steps, newest first")
            self.image = gui.add_image(np.zeros((48, 64, 3), np.uint8),
                                       label="what the reasoner saw (chosen mask tinted)")
            self.in_3d = gui.add_checkbox("Show in 3D", False, hint=(
                "the step's cloud, marks and grasps as they were, in place of the live "
                "scene (untick, or any new step, to go back)"))
            self.text = gui.add_markdown("*No step recorded yet.*")
        from console.panels import guarded

        self.step.on_update(guarded(ctl, lambda _e: self.select()))
        self.in_3d.on_update(guarded(ctl, lambda _e: self._toggle_3d()))

    def selected(self) -> RecordedStep | None:
        if self.recording is None:
            return None
        for s in self.recording.steps:
            if s.title() == self.step.value:
                return s
        return None

    def select(self) -> None:
        """Show the chosen step's image and text (and in 3D when ticked)."""
        step = self.selected()
        if step is None:
            self.image.image = np.zeros((48, 64, 3), np.uint8)
            self.text.content = "*No step recorded yet.*"
            return
        marked = step.image("marked")
        if marked is not None:
            self.image.image = with_mask(marked, step.mask())
        self.text.content = operator_line(step) + "  \n" + step_markdown(step)
        if self.in_3d.value:
            self._show_3d(step)

    def _toggle_3d(self) -> None:
        self._show_3d(self.selected() if self.in_3d.value else None)

    def leave_3d(self) -> None:
        """The live scene changed: the 3D view goes back to it."""
        if self.in_3d.value:
            self.in_3d.value = False

    def refresh(self, state: ConsoleState, changed: frozenset[str]) -> None:
        if state.session_steps == self._seen or state.session is None:
            return
        self._seen = state.session_steps
        try:
            self.recording = open_recording(state.session)
        except DatasetError:  # a session with no step yet
            self.recording = None
        steps = list(reversed(self.recording.steps)) if self.recording is not None else []
        options = tuple(s.title() for s in steps) or (NO_STEP,)
        keep = self.step.value if self.step.value in options else options[0]
        self.step.options = options
        self.step.value = keep
        self.select()
