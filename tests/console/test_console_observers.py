"""Which tab did what: the session's action log and step lines name the tab, the GUI and 3D
click handlers act as the tab of their event, and observer tabs read what happens."""

from __future__ import annotations

import json
from dataclasses import dataclass

from console.observers import observer_markdown, tab_name
from console.panels import guarded
from console.scene_draw import SceneDrawer
from console.session import ACTIONS_FILE, read_steps


@dataclass
class Event:
    client_id: int | None


def _actions(ctl) -> list[dict]:
    path = ctl.recorder.folder / ACTIONS_FILE
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_every_action_names_its_tab(make_controller) -> None:
    ctl, _ = make_controller()
    with ctl.acting(7):
        assert ctl.run_step("the mug")
    assert ctl.wait(30)
    with ctl.acting(9):
        assert ctl.approve() and ctl.wait(30)
        assert ctl.select_grasp(1) and ctl.wait(30)  # replans, as tab 9
        assert ctl.execute() and ctl.wait(30)
    ctl.stop()  # not in a tab's callback: the console's own
    got = [(a["action"], a["by"], a["accepted"]) for a in _actions(ctl)]
    assert got[0] == ("Start", "the console", True)
    assert got[-6:] == [("Run step", "tab 7", True), ("Approve", "tab 9", True),
                        ("Select grasp", "tab 9", True), ("Plan", "tab 9", True),
                        ("Execute", "tab 9", True), ("Emergency stop", "the console", True)]
    line = read_steps(ctl.recorder.folder)[-1]
    assert (line["by"], line["approved_by"], line["executed_by"]) == ("tab 7", "tab 9", "tab 9")


def test_a_refused_action_is_logged_as_refused(make_controller) -> None:
    import threading

    gate = threading.Event()
    ctl, _ = make_controller(gate=gate, steps=2)
    ctl.run_step("the mug")
    ctl.wait(30)
    ctl.approve()
    ctl.wait(30)
    with ctl.acting(3):
        assert ctl.execute()
        assert not ctl.execute()  # a double click while the first runs
    gate.set()
    assert ctl.wait(30)
    assert [(a["action"], a["by"], a["accepted"]) for a in _actions(ctl)][-2:] == [
        ("Execute", "tab 3", True), ("Execute", "tab 3", False)]


def test_guarded_handlers_act_as_the_tab_of_their_event(make_controller) -> None:
    ctl, _ = make_controller(start=False)
    seen = []
    handler = guarded(ctl, lambda _e: seen.append(ctl.actor))
    handler(Event(4))
    handler(Event(None))
    assert seen == ["tab 4", "the console"]
    with ctl.acting(2):  # a 3D click: the drawer names the tab, the handler keeps it
        guarded(ctl, lambda _mark: seen.append(ctl.actor))(5)
    assert seen[-1] == "tab 2" and ctl.actor == "the console"


def test_a_click_from_a_tab_that_may_not_act_does_nothing(make_controller) -> None:
    ctl, _ = make_controller(start=False)

    class Scene:  # SceneDrawer only stores its server here
        pass

    drawer = SceneDrawer(Scene())  # type: ignore[arg-type]
    clicked = []
    drawer.may_click = lambda e: e.client_id == 1
    drawer.acting = lambda e: ctl.acting(e.client_id)
    handle = drawer._clicked(lambda mid: clicked.append((mid, ctl.actor)), 5)
    handle(Event(2))
    handle(Event(1))
    assert clicked == [(5, "tab 1")]


def test_what_an_observer_reads(make_controller) -> None:
    ctl, _ = make_controller()
    text = observer_markdown(ctl.state, 3, 1)
    assert "**Observing** (tab 3): tab 1 holds control" in text and "no controls" in text
    assert "no tab holds control" in observer_markdown(ctl.state, 3, None)
    ctl.run_step("the mug")
    ctl.wait(30)
    assert "mark 4 (mug), awaiting approval" in observer_markdown(ctl.state, 3, 1)
    ctl.approve()
    ctl.wait(30)
    assert "Planned" not in observer_markdown(ctl.state, 3, 1)  # the summary, not the panel's
    assert "Grasp 1: planned" in observer_markdown(ctl.state, 3, 1)
    ctl.execute()
    ctl.wait(30)
    assert "Outcome: placed in the blue bin" in observer_markdown(ctl.state, 3, 1)
    assert tab_name(None) == "the console" and tab_name(12) == "tab 12"
