"""The console controller without a browser: one action at a time, steps, approval,
override, execution, run to target, emergency stop, errors as notifications."""

from __future__ import annotations

import threading
import time

import pytest
from console_fakes import FakeWorlds, Recorder, fake_pipeline, fake_scene

from console.controller import CLOSE_WARM_UP_WAIT, Controller
from console.session import SessionRecorder, read_steps
from console.state import Annotation, ConsoleError


def test_start_builds_scene_and_backends(make_controller) -> None:
    ctl, rec = make_controller()
    s = ctl.state
    assert s.obs is not None and s.busy is None and s.backends["reasoner"] == "names"
    assert s.source.kind == "generated" and s.source.seed == 0
    assert "Console ready" in rec.titles("info")
    assert {"scene", "busy"} <= set().union(*rec.changes)


def test_step_approve_execute_places_the_object(make_controller) -> None:
    ctl, rec = make_controller()
    assert ctl.run_step("the mug") and ctl.wait(30)
    p = ctl.proposal
    assert p is not None and p.decision.mark_id == 4 and len(p.grasps) == 3
    assert ctl.state.can_approve and not ctl.state.can_execute
    assert ctl.approve() and ctl.wait(30)
    assert ctl.state.can_execute and ctl.operator == "approved"
    assert ctl.execute() and ctl.wait(30)
    assert ctl.world.in_blue_bin(4) and ctl.last_outcome.placed
    assert ctl.executed and not ctl.state.can_execute
    assert ctl.last_record.operator == "approved" and ctl.last_record.chosen_grasp == 0
    assert len(rec.joint_states) >= 2  # streamed during the motion
    assert any("Placed the mug" in t for t in rec.titles("info"))
    lines = read_steps(ctl.recorder.folder)
    assert [ln["status"] for ln in lines] == ["executed"]
    assert lines[0]["record"]["outcome"]["placed"] is True


def test_a_second_action_while_busy_is_refused(make_controller) -> None:
    gate = threading.Event()
    ctl, rec = make_controller(gate=gate, steps=3)
    ctl.run_step("the mug")
    ctl.wait(30)
    ctl.approve()
    ctl.wait(30)
    assert ctl.execute()  # blocks in the fake pick until the gate opens
    assert ctl.is_busy
    assert not ctl.execute()  # a double click
    assert not ctl.run_step("the sponge")
    assert not ctl.select_grasp(1)
    assert rec.titles("warning").count("Busy") == 3
    gate.set()
    assert ctl.wait(30)
    assert ctl.world.picks == [4]  # executed once
    assert not ctl.execute() or (ctl.wait(30) and ctl.world.picks == [4])
    assert any("executed already" in b for _, _, b in rec.notes)


def test_override_and_grasp_choice(make_controller) -> None:
    ctl, _ = make_controller()
    ctl.run_step("the mug")
    ctl.wait(30)
    first = ctl.step_id
    assert ctl.override_mark(2) and ctl.wait(30)
    assert ctl.proposal.decision.mark_id == 2 and ctl.operator == "overridden"
    assert ctl.select_grasp(2) and ctl.grasp_index == 2
    assert not ctl.select_grasp(7)
    ctl.approve()
    ctl.wait(30)
    assert ctl.operator == "overridden"
    ctl.execute()
    ctl.wait(30)
    assert ctl.last_record.chosen_grasp == 2 and ctl.last_record.operator == "overridden"
    statuses = {ln["id"]: ln["status"] for ln in read_steps(ctl.recorder.folder)}
    assert statuses[first] == "superseded" and statuses[ctl.step_id] == "executed"


def test_rerun_keeps_the_step_with_an_edited_instruction(make_controller) -> None:
    ctl, _ = make_controller()
    ctl.run_step("the thing")
    ctl.wait(30)
    assert not ctl.proposal.decision.ok and not ctl.state.can_approve
    episode = ctl.state.episode
    assert ctl.rerun("the sponge") and ctl.wait(30)
    assert ctl.proposal.decision.mark_id == 2 and ctl.state.episode == episode
    assert ctl.proposal.instruction == "the sponge"


def test_errors_become_notifications(make_controller) -> None:
    ctl, rec = make_controller()
    ctl.run_step("   ")
    ctl.wait(30)
    assert any("type an instruction" in b for _, _, b in rec.notes)
    ctl.run_step("explode now")
    ctl.wait(30)
    err = [n for n in rec.notes if n[0] == "error"]
    assert err and "RuntimeError: the reasoner exploded" in err[-1][2]
    assert not ctl.is_busy  # the lock was released
    ctl.approve()
    ctl.wait(30)
    assert any("no proposal yet" in b for _, _, b in rec.notes)
    ctl.run_step("the mug")
    ctl.wait(30)
    ctl.execute()  # not approved
    ctl.wait(30)
    assert any("approve the proposal first" in b for _, _, b in rec.notes)
    ctl.world.refuse = True
    ctl.approve()
    ctl.wait(30)
    ctl.execute()
    ctl.wait(30)
    assert ctl.last_record.failure == "P" and "unreachable" in ctl.last_outcome.reason
    assert any("failed" in t for t in rec.titles("warning"))


def test_emergency_stop_halts_the_motion(make_controller) -> None:
    ctl, rec = make_controller(steps=200, dt=0.01)
    ctl.run_step("the mug")
    ctl.wait(30)
    ctl.approve()
    ctl.wait(30)
    ctl.execute()
    deadline = time.monotonic() + 10
    while "first_motion" not in [n for n, _ in ctl.timeline] and time.monotonic() < deadline:
        time.sleep(0.01)  # poll: the stop must land while the arm moves
    ctl.stop()
    assert ctl.wait(10)
    assert ctl.last_outcome.stopped and not ctl.world.in_blue_bin(4)
    assert "Emergency stop" in rec.titles("warning")
    assert ctl.home() and ctl.wait(10)


def test_run_to_target_removes_the_obstacle_first(make_controller) -> None:
    """The target sponge (2) lies under cube 3: the fake reasoner names the cube first."""
    ctl, _ = make_controller()
    ctl.target = 2  # as a dataset scenario would set it
    assert ctl.run_to_target("the rubik's cube") and ctl.wait(30)
    assert ctl.auto and ctl.proposal.decision.mark_id == 1
    ctl.approve()  # executes, then proposes the next step and waits
    ctl.wait(30)
    assert ctl.world.picks == [1] and ctl.auto and not ctl.executed
    done = ctl.episode.steps
    assert len(done) == 1 and done[0].failure == "S"  # cube 1 is no first pick of 2
    assert ctl.episode.k == 1 and ctl.last_record.operator == "pending"


def test_run_to_target_stops_when_the_target_is_placed(make_controller) -> None:
    ctl, rec = make_controller()
    ctl.target = 4
    ctl.run_to_target("the mug")
    ctl.wait(30)
    ctl.approve()
    ctl.wait(30)
    assert ctl.world.picks == [4] and not ctl.auto and ctl.episode.done
    assert any("Target reached" in b for _, _, b in rec.notes)


def test_new_scene_reset_and_annotation(make_controller) -> None:
    ctl, _ = make_controller()
    assert ctl.new_scene(7) and ctl.wait(30)
    assert ctl.source.seed == 7 and ctl.worlds.made[-1] == ("generated", 7)
    ctl.run_step("the mug")
    ctl.wait(30)
    sid = ctl.step_id
    ctl.annotate(sid, Annotation(("wrong target",), "meant the cube", correct_mark=1))
    line = read_steps(ctl.recorder.folder)[-1]
    assert line["annotation"]["correct_instance"] == 1
    with pytest.raises(ConsoleError, match="unknown failure"):
        Annotation(("X",))
    ctl.approve()
    ctl.wait(30)
    ctl.execute()
    ctl.wait(30)
    assert ctl.world.in_blue_bin(4)
    ctl.reset_scene()
    ctl.wait(30)
    assert not ctl.world.placed and ctl.proposal is None


@pytest.mark.slow
def test_close_does_not_wait_for_a_slow_backend_warm_up(tmp_path) -> None:
    release = threading.Event()
    p = fake_pipeline()
    p.localizer.warm_up = lambda: release.wait(60)  # a model that takes a minute to load
    ctl = Controller(recorder=SessionRecorder(tmp_path / "s"), speed=0.0, pipeline=p,
                     worlds=FakeWorlds())
    rec = Recorder()
    ctl.add_view(rec)
    assert ctl.start(seed=0) and ctl.wait(60) and ctl.obs is not None
    assert not ctl.wait_backends(0.1)  # still warming up
    t0 = time.perf_counter()
    ctl.close()
    assert time.perf_counter() - t0 < CLOSE_WARM_UP_WAIT + 5.0
    assert ctl.world is None
    release.set()  # the warm-up ends after the close: it leaves the closed console alone
    assert ctl.wait_backends(30)
    assert ctl.pipeline is None and "Backends ready" not in rec.titles()


def test_a_difficulty_wish_makes_a_scenario_with_an_instruction_to_try(make_controller) -> None:
    """The fake scene has one stack (a cube on the sponge): a Medium wish finds the sponge
    and suggests an instruction; a Hard wish tries DEMO_TRIES seeds, warns, and leaves no
    scenario."""
    from console.controller import DEMO_TRIES

    ctl, rec = make_controller()
    assert ctl.new_scene(3, None, "Medium") and ctl.wait(60)
    truth = ctl.obs.truth
    sponge = next(o.instance for o in truth.scene.objects if o.class_name == "sponge")
    assert ctl.target == sponge and truth.graph.difficulty(sponge).value == "Medium"
    assert ctl.instruction_hint and ctl.state.instruction_hint == ctl.instruction_hint
    assert "A Medium target" in rec.titles("info")
    made = len(ctl.worlds.made)
    assert ctl.new_scene(3, None, "Hard") and ctl.wait(60)
    assert len(ctl.worlds.made) - made == DEMO_TRIES
    assert [s for _, s in ctl.worlds.made[-DEMO_TRIES:]] == list(range(3, 3 + DEMO_TRIES))
    assert ctl.target is None and ctl.instruction_hint is None
    assert "No Hard target" in rec.titles("warning")
    assert ctl.source.seed == 3  # the first of the seeds tried is shown


def test_suggestions_follow_the_wish() -> None:
    from console.suggest import suggest
    from scenes.views import observe

    view = observe(fake_scene(0))
    sponge = next(o.instance for o in view.scene.objects if o.class_name == "sponge")
    medium = suggest(view, "Medium", 0)
    assert medium is not None and medium.target == sponge and len(medium.instructions) == 3
    assert suggest(view, None, 0).difficulty == "Medium"  # no wish: the deepest there is
    assert suggest(view, "Hard", 0) is None
    with pytest.raises(ValueError, match="unknown difficulty"):
        suggest(view, "Very hard", 0)
