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
