"""Observer mode (``freegrasp console --observers``): one tab holds the controls, the others
watch.

The control panels are built on the operator tab's own GUI (viser's per-client
``client.gui``) instead of the server's shared one, so a watching tab has no button to
press; it gets an :class:`ObserverPanel` (what the console is doing, the decision, the
plan, the last outcome) and the shared 3D scene. When the operator's tab closes, the tab
that has watched longest takes over (:class:`console.app.ConsoleApp`). Tabs are named
``tab N`` by their viser client id, in the session's action log and in notifications.
"""

from __future__ import annotations

from typing import Any

from console.state import ConsoleState

ALL_CHANGES = frozenset({"busy", "backends", "scene", "scenario", "proposal", "grasp",
                         "outcome", "episode", "plan", "annotation", "dataset"})
"""Every change a view is told of: what a newly built set of panels is refreshed with."""


def tab_name(client_id: int | None) -> str:
    """How the logs and notifications name a browser tab."""
    return "the console" if client_id is None else f"tab {client_id}"


def observer_markdown(state: ConsoleState, me: int, operator: int | None) -> str:
    """What a watching tab reads: who has control, then the step as the operator sees it."""
    who = (f"{tab_name(operator)} holds control" if operator is not None
           else "no tab holds control")
    lines = [f"**Observing** ({tab_name(me)}): {who}. This tab shows the scene, the marks, "
             "the plan and the robot; it has no controls."]
    if state.busy:
        lines.append(f"Busy: **{state.busy}**")
    if state.instruction:
        lines.append(f"Instruction: *{state.instruction}*")
    p = state.proposal
    if p is not None:
        d = p.decision
        what = f"mark {d.mark_id} ({d.class_name})" if d.ok else d.status
        status = "executed" if state.executed else "approved" if state.approved else \
            "awaiting approval"
        lines.append(f"Step {state.episode_step + (0 if state.executed else 1)}: {what}, "
                     f"{status}")
    if state.plan is not None and not state.executed:
        lines.append(state.plan.summary)
    r = state.last_record
    if r is not None and state.executed:
        o = r.outcome
        lines.append("Outcome: " + ("placed in the blue bin" if o.placed else
                                    f"not placed ({r.failure or o.reason})"))
    return "  \n".join(lines)


class ObserverPanel:
    """The one markdown a watching tab gets (on that tab's own GUI)."""

    def __init__(self, gui: Any, client_id: int) -> None:
        self.client_id = client_id
        self.text = gui.add_markdown("**Observing**", order=0)

    def refresh(self, state: ConsoleState, operator: int | None) -> None:
        md = observer_markdown(state, self.client_id, operator)
        if self.text.content != md:
            self.text.content = md

    def remove(self) -> None:
        self.text.remove()
