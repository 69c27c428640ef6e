"""The "Motion plan" folder: what Approve planned, a slider that scrubs the ghost arm along
it, and Play. Approve plans (:meth:`console.step_flow.StepFlow.approve`); nothing here
moves the robot."""

from __future__ import annotations

import viser

from console.controller import Controller
from console.panels import guarded
from console.plan_view import PlanView
from console.state import ConsoleState

NO_PLAN = "*No plan yet: Approve plans the motion of the selected grasp; nothing moves until Execute.*"


def plan_markdown(state: ConsoleState) -> str:
    """The plan's summary, with its phases in their path colours."""
    shown = state.plan
    if shown is None:
        return NO_PLAN
    if not shown.ok:
        return f"**Refused.** {shown.summary}"
    return (f"**Planned.** {shown.summary}  \nPath: approach (blue), descend (green), "
            "lift (orange), transfer (purple). Execute runs this plan.")


class PlanPanel:
    def __init__(self, gui: viser.GuiApi, ctl: Controller, view: PlanView) -> None:
        self.ctl = ctl
        self.view = view
        with gui.add_folder("Motion plan", order=4.5):
            self.text = gui.add_markdown(NO_PLAN)
            self.show = gui.add_checkbox("Show plan", True,
                                         hint="the tcp path and the ghost arm in 3D")
            self.slider = gui.add_slider("Scrub (% of the motion)", min=0.0, max=100.0,
                                         step=0.5, initial_value=0.0, disabled=True)
            self.play = gui.add_button("Play plan", icon=viser.Icon.PLAYER_PLAY, disabled=True)
        self.slider.on_update(guarded(ctl, lambda _e: view.scrub(self.slider.value / 100.0)))
        self.show.on_update(guarded(ctl, lambda _e: self._visible()))
        self.play.on_click(guarded(ctl, lambda _e: self.on_play()))
        self._frames = 0
        self._seen = None  # the plan the slider was last set for

    def on_play(self) -> None:
        self._frames = 0
        self.view.play(self.ctl.speed, self._follow)

    def _follow(self, fraction: float) -> None:
        """The slider follows the playing ghost at a third of its frame rate."""
        self._frames += 1
        if self._frames % 3 == 0 or fraction >= 1.0:
            self.slider.value = round(fraction * 100.0, 1)

    def _visible(self) -> None:
        self.view.root.visible = bool(self.show.value) and self.view.shown is not None

    def refresh(self, state: ConsoleState, changed: frozenset[str]) -> None:
        if state.plan is not self._seen:  # the app has drawn it (ConsoleApp.update)
            self._seen = state.plan
            self._visible()
            self.slider.value = round(self.view.fraction * 100.0, 1)
        md = plan_markdown(state)
        if self.text.content != md:
            self.text.content = md
        has = state.plan is not None and len(state.plan.samples.t) > 0
        self.slider.disabled = self.play.disabled = not has
