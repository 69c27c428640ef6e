"""A pick that loses the object: the console says it will try again, and the next step
does, on the same object, until it lands in the blue bin."""

from __future__ import annotations


def _pick(ctl, instruction: str = "the mug") -> None:
    assert ctl.run_step(instruction) and ctl.wait(30)
    assert ctl.approve() and ctl.wait(30)
    assert ctl.execute() and ctl.wait(30)


def test_a_slip_is_retried_on_the_same_object(make_controller) -> None:
    ctl, rec = make_controller(slips=1)
    _pick(ctl)
    first = ctl.last_record
    assert first.outcome.held is not None and not first.outcome.placed
    assert first.notes.get("retry") is True
    level, title, body = rec.notes[-1]
    assert (level, title) == ("warning", "Step 1 failed (P)")
    assert "lost during the lift" in body
    assert "Run step to observe the bin again and try once more (2 tries per object)" in body
    assert not ctl.steps.stepper.done
    _pick(ctl)
    second = ctl.last_record
    assert second.outcome.placed and second.outcome.held == first.outcome.held
    assert ctl.world.picks == [first.outcome.held, first.outcome.held]


def test_a_second_slip_ends_the_episode(make_controller) -> None:
    ctl, rec = make_controller(slips=2)
    _pick(ctl)
    _pick(ctl)
    assert ctl.steps.stepper.done and not ctl.steps.stepper.success
    assert ctl.last_record.notes.get("retry") is None
    assert "try once more" not in rec.notes[-1][2]


def test_an_object_without_a_grasp_is_pushed_then_picked(make_controller, monkeypatch) -> None:
    """The grasper finds nothing on the first look and the push planner has a drag: the
    console says so, Execute pushes (no pick), and the next step picks the object."""
    from pipeline.grasping.push import PushCandidate, PushPlan

    ctl, rec = make_controller()
    grasper = ctl.pipeline.grasper
    real = grasper.estimate
    looks = []

    def blind_once(obs, mask):
        looks.append(mask.mark_id)
        return [] if len(looks) == 1 else real(obs, mask)

    push = PushCandidate((0.6, 0.0, 0.03), (0.55, 0.0, 0.03), 0.0, 0.002, 0.05,
                         "no grasp reaches it: drag it 5 cm along -x (free space 2 -> 50 mm)")
    monkeypatch.setattr(grasper, "estimate", blind_once)
    monkeypatch.setattr("pipeline.step.plan_pushes", lambda *a, **k: PushPlan((push,)))
    assert ctl.run_step("the mug") and ctl.wait(30)
    assert not ctl.steps.proposal.grasps and ctl.steps.proposal.pushes == (push,)
    level, title, body = rec.notes[-1]
    assert (level, title) == ("info", "No grasp candidate: push first")
    assert "drag it 5 cm along -x" in body and "Approve and Execute push it" in body
    assert ctl.approve() and ctl.wait(30)
    assert ctl.execute() and ctl.wait(30)
    first = ctl.last_record
    (start, end, expected), = ctl.world.pushes
    assert (start, end) == (push.start, push.end) and expected is not None
    assert ctl.world.picks == [] and first.outcome.pushed and first.failure is None
    level, title, body = rec.notes[-1]
    assert level == "info" and title.startswith("Pushed the") and "Run step to pick it" in body
    _pick(ctl)
    assert ctl.last_record.outcome.placed and ctl.world.picks == [expected]
