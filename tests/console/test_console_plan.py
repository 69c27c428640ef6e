"""Plan, then execute, in the console: Approve previews the motion and moves nothing,
Execute runs that preview, a new grasp replans, a refused plan is shown where it fails."""

from __future__ import annotations

import time

import numpy as np
import pytest

from console.plan_panel import NO_PLAN, plan_markdown
from console.plan_view import PHASE_RGB, grasp_fraction, path_segments
from console.session import read_steps
from pipeline.episode import arm_width
from robots.pick_preview import PreviewSamples


def _approved(ctl) -> None:
    assert ctl.run_step("the mug") and ctl.wait(30)
    assert ctl.approve() and ctl.wait(30)


def test_approve_plans_and_nothing_moves_until_execute(make_controller) -> None:
    ctl, rec = make_controller()
    w = ctl.world
    assert ctl.run_step("the mug") and ctl.wait(30)
    assert ctl.state.plan is None and w.planned == []
    q0, streamed = w.joint_state().q.copy(), len(rec.joint_states)
    assert ctl.approve() and ctl.wait(30)
    shown = ctl.state.plan
    assert shown is not None and shown.ok and shown.grasp_index == 0
    assert len(w.planned) == 1 and w.ran == [] and w.picks == []
    assert np.array_equal(w.joint_state().q, q0) and len(rec.joint_states) == streamed
    assert "plan" in set().union(*rec.changes)
    # the samples follow the fake's straight moves: park first, place last
    s = shown.samples
    assert np.allclose(s.q[0], w.PARK) and np.allclose(s.q[-1], w.planned[0].plan.q_place)
    assert s.names == ("approach", "descend", "lift", "transfer")
    assert ctl.execute() and ctl.wait(30)
    assert w.ran == [w.planned[0]]  # the previewed plan, not a new one
    assert ctl.state.plan is None  # the scene moved on
    line = read_steps(ctl.recorder.folder)[0]
    assert line["plan"]["ok"] and line["plan"]["grasp"] == 0


def test_another_grasp_after_approval_replans_it(make_controller) -> None:
    ctl, _ = make_controller()
    _approved(ctl)
    first = ctl.state.plan
    assert ctl.select_grasp(2) and ctl.wait(30)
    shown = ctl.state.plan
    assert shown is not first and shown.grasp_index == 2
    g = ctl.proposal.grasps[2]
    assert shown.preview.matches(g.T_world_tcp, arm_width(ctl.world, g), shown.preview.expected)
    assert ctl.execute() and ctl.wait(30)
    assert ctl.world.ran == [shown.preview] and ctl.last_record.chosen_grasp == 2


def test_an_override_drops_the_plan_until_approved_again(make_controller) -> None:
    ctl, _ = make_controller()
    _approved(ctl)
    assert ctl.override_mark(2) and ctl.wait(30)
    assert ctl.state.plan is None and not ctl.state.can_execute
    assert ctl.approve() and ctl.wait(30)
    assert ctl.state.plan is not None and len(ctl.world.planned) == 2


def test_a_refused_plan_warns_and_execute_records_it_without_motion(make_controller) -> None:
    ctl, rec = make_controller()
    ctl.world.refuse = True
    streamed = len(rec.joint_states)
    _approved(ctl)
    shown = ctl.state.plan
    assert shown is not None and not shown.ok
    assert any("cannot be executed" in t for t in rec.titles("warning"))
    assert "unreachable" in plan_markdown(ctl.state) and "Refused" in plan_markdown(ctl.state)
    assert ctl.execute() and ctl.wait(30)
    o = ctl.last_outcome
    assert not o.executed and o.failure == "P" and "unreachable" in o.reason
    assert ctl.world.picks == [] and len(rec.joint_states) <= streamed + 1  # the final state


@pytest.mark.slow
def test_the_plan_panel_and_the_ghost(make_app) -> None:
    app = make_app(robot=True)
    ctl = app.ctl
    assert plan_markdown(ctl.state) == NO_PLAN and app.plan.slider.disabled
    _approved(ctl)
    assert not app.decision.graph.visible  # the fake reasoner writes no occlusion graph
    assert not app.plan.slider.disabled and "Planned" in app.plan.text.content
    assert app.plan_view.shown is ctl.state.plan and app.plan_view.root.visible
    # the ghost starts at the grasp; the slider scrubs it
    s = ctl.state.plan.samples
    assert abs(app.plan.slider.value / 100 - grasp_fraction(s)) < 0.01
    ghost = app.plan_view.ghost
    assert ghost is not None and ghost.urdf is not app.robot.urdf
    n = ghost.updates
    app.plan_view.scrub(0.0)
    assert ghost.updates == n + 1
    app.plan.show.value = False
    app.plan._visible()
    assert not app.plan_view.root.visible
    # play runs the ghost to the end
    assert app.plan_view.play(speed=0.0)
    deadline = time.time() + 10
    while app.plan_view.fraction < 1.0 and time.time() < deadline:
        time.sleep(0.05)
    assert app.plan_view.fraction == 1.0 and ghost.updates > n + 5
    ctl.execute()
    ctl.wait(30)
    assert app.plan_view.shown is None and not app.plan_view.root.visible


def test_path_segments_are_coloured_by_phase() -> None:
    tcp = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 1]], float)
    seg, rgb = path_segments(tcp, np.array([0, 0, 1, 1]), ("approach", "lift"))
    assert seg.shape == (3, 2, 3) and np.allclose(seg[1], [[1, 0, 0], [1, 1, 0]])
    assert tuple(rgb[0, 0]) == PHASE_RGB["approach"] and tuple(rgb[1, 1]) == PHASE_RGB["lift"]
    assert path_segments(tcp[:1], np.zeros(1, int), ("approach",))[0].shape == (0, 2, 3)
    s = PreviewSamples(np.array([0.0, 1.0, 3.0, 4.0]), np.zeros((4, 6)), tcp,
                       np.array([0, 1, 1, 2]), ("approach", "descend", "lift"))
    assert grasp_fraction(s) == 0.75


def test_the_history_shows_earlier_steps_and_one_in_3d(make_app) -> None:
    app = make_app()
    ctl = app.ctl
    with ctl.acting(5):
        _approved(ctl)
        assert ctl.execute() and ctl.wait(30)
    h = app.history
    assert h.step.options[0].startswith("#0 ep1 step 1: mark 4 (mug, target), placed")
    assert "Operator: **approved** (proposed by tab 5, approved by tab 5, executed by tab 5)" \
        in h.text.content
    assert h.image.image.shape[:2] == ctl.state.obs.rgb.shape[:2]
    h.in_3d.value = True
    h._toggle_3d()
    step = app._history_step
    assert step is not None and step.key == "step0000"
    assert app.draw._obs is not ctl.state.obs  # the recorded cloud, not the live one
    assert len(app.draw._marks) == 2 * len(step.marks())  # a sphere and a label each
    assert ctl.run_step("the sponge") and ctl.wait(30)  # the live scene moves on
    assert app._history_step is None and not h.in_3d.value
    assert app.draw._obs is ctl.state.obs
    assert len(h.step.options) == 2 and h.step.options[0].startswith("#1 ")


def test_the_decision_panel_lists_the_recognizers_reading(make_controller) -> None:
    from dataclasses import replace

    from console.panels import decision_markdown
    from pipeline.records import Recognition

    ctl, _ = make_controller()
    assert ctl.run_step("the mug") and ctl.wait(30)
    p = ctl.proposal
    seen = {4: Recognition(4, (("mug", 0.91), ("cup", 0.06)), (("red", 0.8),)),
            2: Recognition(2, (), (), known=False, reason="unlike any object it was trained on")}
    state = replace(ctl.state, proposal=replace(p, recognitions=seen))
    text = decision_markdown(state)
    assert ("*Recognizer, per mark:* 2: not sure (unlike any object it was trained on) · "
            "4: mug 0.91, red 0.80") in text
    assert "Recognizer" not in decision_markdown(ctl.state)  # the fakes recognise nothing
