"""The operator console in a real browser: headless Debian Chromium driven by Playwright
(``executable_path`` points at the system browser; nothing is downloaded).

One console (real simulation, embedded backends, four hand-placed objects) serves two tabs: type an instruction, run a step, approve (which shows the planned motion; the test scrubs
the ghost arm along it and checks nothing moved), execute (with a double click), and check
that the cup is in the blue bin, that both tabs show the decision and the outcome, and that
the session file holds the step; annotate it in the page; then an emergency stop halts a
second execution; last, the session opens read-only for review. Screenshots go to the
test's folder and to ``out/e2e/``.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.browser  # Chromium drives the console (make test-fast skips it)

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-quic",
        "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--disable-dev-shm-usage",
        # a tab in the background must keep processing the server's updates
        "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
        "--disable-backgrounding-occluded-windows"]
OUT = Path(__file__).resolve().parents[2] / "out" / "e2e"

if not CHROMIUM.exists():
    why = f"{CHROMIUM} is not installed (make install puts Debian's chromium there)"
    if os.environ.get("FREEGRASP_REQUIRE_BROWSER"):  # set by make test: CI must run these
        pytest.fail(why, pytrace=False)
    pytest.skip(why, allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed "
                               "(it is in the dev extra: make install)")


OBJECTS = [("rubik's cube", 0.055, (0.50, 0.0, 0.04)), ("cup", 0.09, (0.43, 0.11, 0.06)),
           ("sponge", 0.09, (0.57, -0.11, 0.03)), ("tennis ball", 0.065, (0.42, -0.12, 0.045))]


class HandWorlds:
    """A hand-placed scene (settled by the simulator), so the test does not depend on what
    the scene generator draws."""

    def generated(self, seed: int, n_objects: int | None, **kw: Any) -> Any:
        from scene_builders import box_scene

        from console.worlds import pick_config
        from robots.world import SimWorld

        return SimWorld(box_scene(OBJECTS, seed=seed), settle=1.0, config=pick_config())

    def from_folder(self, folder: Path, **kw: Any) -> Any:
        raise AssertionError(f"the browser test loads no dataset folder (asked for {folder})")


@pytest.fixture(scope="module")
def console(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    from console.app import ConsoleApp
    from console.controller import Controller
    from console.session import SessionRecorder
    from pipeline.backends import BackendChoice

    session = tmp_path_factory.mktemp("e2e") / "session"
    ctl = Controller(BackendChoice(), SessionRecorder(session), speed=0.0, worlds=HandWorlds())
    app = ConsoleApp(ctl, port=0)
    app.start(seed=0)
    assert ctl.wait(120) and ctl.wait_backends(120), list(app.notifications)
    assert ctl.obs is not None and ctl.pipeline is not None, list(app.notifications)
    yield app
    app.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=ARGS)
        yield b
        b.close()


def _open(browser: Any, url: str, size: tuple[int, int] = (1200, 760)) -> Any:
    """A new tab on the console (software WebGL costs CPU per pixel: keep tabs small)."""
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    page.goto(url, timeout=90_000)
    _wait_text(page, "Ready", 90)
    return page


def _row_input(page: Any, label: str) -> Any:
    """The input on the same row as a viser GUI label."""
    return page.locator(f"xpath=//label[normalize-space(text())='{label}']"
                        "/ancestor::div[contains(@class,'mantine-Flex-root')][1]//input").first


def _wait(cond: Any, timeout: float = 30.0) -> None:
    t0 = time.perf_counter()
    while not cond():
        if time.perf_counter() - t0 > timeout:
            raise AssertionError("condition not met in time")
        time.sleep(0.05)


def _wait_text(page: Any, text: str, timeout: float = 30.0) -> None:
    """Wait until the page's text contains ``text``."""
    t0 = time.perf_counter()
    while text not in (page.evaluate("document.body.textContent") or ""):
        if time.perf_counter() - t0 > timeout:
            raise AssertionError(f"{text!r} not on the page after {timeout:.0f} s")
        time.sleep(0.2)


def _button(page: Any, name: str, timeout: float = 120.0) -> Any:
    """The named button once the page shows it enabled (the console disables its buttons
    while an action runs; a loaded machine may take long), never a fixed wait."""
    button = page.get_by_role("button", name=name, exact=True)
    _wait(lambda: button.count() > 0 and button.first.is_enabled(), timeout)
    return button.first


def _click(page: Any, name: str, timeout: float = 120.0) -> None:
    _button(page, name, timeout).click(timeout=timeout * 1000)


def _shot(page: Any, tmp_path: Path, name: str, timeout: float = 10.0) -> Path:
    """A screenshot once the page has settled: two frames 0.2 s apart alike (labels,
    outlines and the robot drawn), not after a fixed wait."""
    path = tmp_path / name
    last, t0 = page.screenshot(), time.perf_counter()
    while True:
        time.sleep(0.2)
        frame = page.screenshot()
        if frame == last or time.perf_counter() - t0 > timeout:
            break
        last = frame
    path.write_bytes(frame)
    OUT.mkdir(parents=True, exist_ok=True)
    shutil.copy(path, OUT / name)
    return path


@pytest.fixture(scope="module")
def tabs(console: Any, browser: Any) -> Iterator[tuple[Any, Any]]:
    """Two tabs on the same console: the operator's, and a small second one."""
    page = _open(browser, console.url)
    other = _open(browser, console.url, (480, 320))
    yield page, other
    page.close()
    other.close()


def test_instruct_approve_execute_annotate(console: Any, tabs: Any, tmp_path: Path) -> None:
    ctl = console.ctl
    page, other = tabs
    box = _row_input(page, "Instruction")
    box.fill("the cup")
    box.press("Tab")
    _wait(lambda: console.instruction.text.value == "the cup")
    _click(page, "Run step")
    _wait_text(page, "awaiting approval", 120)
    d = ctl.proposal.decision
    assert d.ok and d.class_name == "cup", d
    assert console.decision.graph.visible  # the geometric reasoner's graph, as a picture
    assert "Recognizer, per mark:" in console.decision.text.content  # the learned one's reading
    _wait_text(page, f"Mark {d.mark_id} — cup — the target")  # the decision is shown
    _wait_text(page, d.rationale[:30])
    _wait_text(other, f"Mark {d.mark_id} — cup", 90)  # and in the other tab
    _shot(page, tmp_path, "console_decision.png")

    # Approve plans the motion and shows it; nothing moves until Execute
    q0, t0 = ctl.world.joint_state().q.copy(), ctl.world.sim_time
    _click(page, "Approve")
    _wait_text(page, "Planned.", 120)
    assert ctl.state.plan is not None and ctl.state.plan.ok
    assert (ctl.world.joint_state().q == q0).all() and ctl.world.sim_time == t0
    # scrub the ghost arm with the keyboard on the plan's slider
    ghost = console.plan_view.ghost
    n = ghost.updates
    thumb = page.get_by_role("slider").first
    thumb.focus()
    thumb.press("Home")
    _wait(lambda: console.plan.slider.value == 0.0 and ghost.updates > n)
    thumb.press("End")
    # viser sets the slider's value before its update callback runs, in another thread
    _wait(lambda: console.plan.slider.value == 100.0 and console.plan_view.fraction == 1.0)
    assert ctl.world.sim_time == t0
    _shot(page, tmp_path, "console_plan.png")
    _button(page, "Execute").dblclick(timeout=120_000)  # a double click executes once
    _wait_text(page, "placed in the blue bin", 180)
    _wait(lambda: not ctl.is_busy)
    held = ctl.last_outcome.held
    assert held is not None and ctl.world.in_blue_bin(held)  # the simulation changed
    assert ctl.world.model(held).class_name == "cup"
    assert [n for n, _ in ctl.timeline].count("execute") == 1
    assert ctl.last_pick.plan_note.startswith("as previewed"), ctl.last_pick.plan_note
    shot = _shot(page, tmp_path, "console_placed.png")
    assert shot.stat().st_size > 20_000

    # the History panel lists the step, with who did what
    page.get_by_text("History", exact=True).first.click()
    _wait_text(page, "#0 ep1 step 1: mark", 60)
    _wait_text(page, "Operator: approved", 60)

    steps = ctl.recorder.folder / "steps.jsonl"
    line = json.loads(steps.read_text().splitlines()[-1])
    assert line["status"] == "executed" and line["record"]["outcome"]["placed"]
    assert (ctl.recorder.folder / line["files"]["rgb"]).exists()

    # annotate the step in the page
    page.get_by_text("Annotate", exact=True).first.click()
    checkbox = _row_input(page, "Other")
    checkbox.wait_for(timeout=10_000)
    checkbox.check()
    note = page.locator("xpath=//label[normalize-space(text())='Note']"
                        "/ancestor::div[contains(@class,'mantine-Flex-root')][1]//textarea").first
    note.fill("grasp looked off-centre")
    note.press("Tab")
    _wait(lambda: console.annotate.note.value == "grasp looked off-centre")
    _click(page, "Save annotation")
    _wait(lambda: json.loads(steps.read_text().splitlines()[-1]).get("annotation") is not None)
    ann = json.loads(steps.read_text().splitlines()[-1])["annotation"]
    assert ann["failures"] == ["other"] and ann["note"] == "grasp looked off-centre"
    _wait_text(other, "placed in the blue bin", 90)  # the other tab followed


def test_emergency_stop_from_the_page(console: Any, tabs: Any, tmp_path: Path) -> None:
    ctl = console.ctl
    page, other = tabs
    _click(page, "Reset scene")
    _wait(lambda: "end:Reset scene" in [n for n, _ in ctl.timeline], 120.0)
    assert not any(ctl.world.in_blue_bin(i) for i in ctl.world.object_ids())  # cup is back
    _click(page, "Run step")  # the instruction is still there
    _wait(lambda: ctl.state.can_approve, 120.0)
    _click(page, "Approve")
    ctl.set_speed(0.2)  # a fifth of real time: the pick lasts about a minute, far longer than
    # a click takes to land on a loaded machine
    try:
        _click(page, "Execute")
        _wait(lambda: "first_motion" in [n for n, _ in list(ctl.timeline)[-50:]], 120.0)
        page.get_by_role("button", name="Emergency stop").click(timeout=30_000)  # never disabled
        _wait(lambda: not ctl.is_busy, 120.0)
    finally:
        ctl.set_speed(0.0)
    assert ctl.last_outcome.stopped and not ctl.last_outcome.placed
    _wait_text(page, "The arm holds where it stopped", 20)
    _shot(page, tmp_path, "console_stopped.png")
    _wait_text(other, "emergency stop", 90)


def test_a_recorded_session_opens_read_only_for_review(console: Any, browser: Any, tabs: Any,
                                                       tmp_path: Path) -> None:
    """``freegrasp console --session DIR`` of this session: the recorded steps, no control
    that acts, a verdict saved beside the recording."""
    from console.recording import REVIEW_FILE, open_recording
    from console.review import ReviewApp

    for tab in tabs:  # the console's tabs are done; software WebGL renders every open tab
        tab.close()

    folder = console.ctl.recorder.folder
    app = ReviewApp(open_recording(folder), port=0)
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    try:
        page.goto(app.url, timeout=90_000)
        _wait_text(page, "Review (read-only)", 90)
        _wait_text(page, "target placed in the blue bin", 60)  # the cup step, as recorded
        _wait_text(page, "grasp looked off-centre")  # with the operator's annotation
        for name in ("Run step", "Approve", "Execute", "Emergency stop", "Reset scene"):
            assert page.get_by_role("button", name=name, exact=True).count() == 0, name
        note = _row_input(page, "Note")
        note.fill("reviewed: the grasp was fine")
        note.press("Tab")
        _wait(lambda: app.note.value == "reviewed: the grasp was fine")
        _click(page, "Save verdict")
        _wait(lambda: (folder / REVIEW_FILE).exists())
        verdict = json.loads((folder / REVIEW_FILE).read_text().splitlines()[-1])
        assert verdict["step"] == "step0000" and verdict["failures"] == ["other"]
        assert verdict["note"] == "reviewed: the grasp was fine"
        assert verdict["by"].startswith("tab ")
        _wait_text(page, "Saved to")
        _shot(page, tmp_path, "review_session.png")
    finally:
        page.close()
        app.close()


def test_a_console_with_a_token_shows_a_stranger_nothing(console: Any, browser: Any) -> None:
    """Remote mode's token: a browser without it gets the refusal and no scene or control;
    with the printed address (``/?token=``) the page and its WebSocket work."""
    from console.access import AccessPolicy
    from console.recording import open_recording
    from console.review import ReviewApp

    policy = AccessPolicy.for_bind("127.0.0.1", token="e2e-token-123")
    app = ReviewApp(open_recording(console.ctl.recorder.folder), port=0, policy=policy)
    stranger = browser.new_page(viewport={"width": 640, "height": 400})
    page = browser.new_page(viewport={"width": 640, "height": 400})
    try:
        r = stranger.goto(f"http://127.0.0.1:{app.port}/", timeout=60_000)
        assert r is not None and r.status == 401
        _wait_text(stranger, "needs its access token", 10)
        assert stranger.locator("canvas").count() == 0 and not app.server.get_clients()
        page.goto(app.url, timeout=90_000)
        _wait_text(page, "Review (read-only)", 90)  # came over the WebSocket
        assert len(app.server.get_clients()) == 1
    finally:
        stranger.close()
        page.close()
        app.close()


def test_observer_tabs_watch_without_controls(console: Any, browser: Any) -> None:
    """``--observers``: the first tab holds the controls, a second one watches with no
    button to press; when the operator's tab closes, the watcher takes over. (A second
    app on the same controller: a controller serves any number of views.)"""
    from console.app import ConsoleApp

    ctl = console.ctl
    app = ConsoleApp(ctl, port=0, robot=False, observers=True)
    operator = observer = None
    try:
        operator = browser.new_page(viewport={"width": 640, "height": 420})
        operator.goto(app.url, timeout=90_000)
        _button(operator, "Run step", 90)
        _wait(lambda: app.operator is not None)
        observer = browser.new_page(viewport={"width": 640, "height": 420})
        observer.goto(app.url, timeout=90_000)
        _wait_text(observer, "Observing", 90)
        _wait_text(observer, f"tab {app.operator} holds control")
        for name in ("Run step", "Approve", "Execute", "Emergency stop", "Reset scene"):
            assert observer.get_by_role("button", name=name, exact=True).count() == 0, name
        assert operator.get_by_role("button", name="Execute", exact=True).count() == 1
        first = app.operator
        operator.close()
        operator = None
        _button(observer, "Run step", 90)  # promoted: the controls came to this tab
        assert app.operator != first and not app.watchers
        actions = [json.loads(line) for line in
                   (ctl.recorder.folder / "actions.jsonl").read_text().splitlines()]
        assert {"action": "control passed", "by": f"tab {app.operator}"}.items() <= \
            actions[-1].items()
        assert actions[-1]["detail"] == {"from": f"tab {first}"}
    finally:
        for page in (operator, observer):
            if page is not None:
                page.close()
        ctl.views.remove(app)
        app.plan_view.stop()
        app.server.stop()


def test_a_new_tab_is_timed_until_it_has_the_state(browser: Any) -> None:
    """``freegrasp bench console``'s new-tab figure, on a server of known state."""
    import numpy as np
    import viser

    from console.app import free_port
    from console.traffic import new_tab_seconds, state_bytes

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        pts = np.random.default_rng(1).uniform(-0.5, 0.5, (100_000, 3)).astype(np.float32)
        server.scene.add_point_cloud("/c", pts, np.full((len(pts), 3), 200, np.uint8))
        _, sent = state_bytes(server)
        r = new_tab_seconds(f"http://127.0.0.1:{server.get_port()}/", browser=browser)
        assert r["seconds"] is not None and 0 < r["seconds"] <= r["rendered_s"] < 120
        assert r["bytes_received"] >= 0.9 * sent  # the cloud arrived (900 kB)
    finally:
        server.stop()
