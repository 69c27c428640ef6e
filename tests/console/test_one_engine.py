"""One episode engine: the console's flow and the headless ``run_episode`` drive the same
:class:`pipeline.episode.EpisodeStepper`, so the same approvals give the same record."""

from __future__ import annotations

import pytest
from console_fakes import FakeWorld, FakeWorlds, fake_pipeline, fake_scene

from console.access import DataRoots
from console.controller import Controller
from pipeline.episode import Approval, EpisodeConfig, EpisodeError, EpisodeStepper, run_episode


def _essence(steps) -> list[tuple]:
    return [(s.index, s.instruction, s.decision.mark_id, s.decision.is_target, s.operator,
             s.outcome.executed, s.outcome.held, s.outcome.placed, s.failure, s.chosen_grasp,
             s.target_instance, s.chosen_instance) for s in steps]


@pytest.mark.parametrize(("instruction", "target"), [("the rubik's cube", 2), ("the mug", 4),
                                                     ("the rubik's cube", None)])
def test_console_and_headless_episodes_record_the_same(tmp_path, instruction: str,
                                                       target: int | None) -> None:
    config = EpisodeConfig(max_steps=4, stop_on=("P", "M"))
    headless = run_episode(FakeWorld(fake_scene()), fake_pipeline(), instruction, target,
                           config, approve=lambda p: Approval())
    ctl = Controller(speed=0.0, pipeline=fake_pipeline(), worlds=FakeWorlds(),
                     data_roots=DataRoots.of([tmp_path]), stop_on=config.stop_on)
    ctl.steps.config = config
    try:
        assert ctl.start(seed=0) and ctl.wait(60) and ctl.wait_backends(60)
        ctl.target = target
        assert ctl.run_to_target(instruction) and ctl.wait(30)
        for _ in range(config.max_steps):
            if ctl.episode.done or not ctl.state.can_approve:
                break
            assert ctl.approve() and ctl.wait(30)
        console = ctl.episode.record()
        pending = ctl.episode.pending
    finally:
        ctl.close()
    ended = list(headless.steps)
    if ended and not ended[-1].decision.ok:
        # the headless approver has nothing to approve and ends the episode there; the
        # console leaves that proposal pending for the operator (re-run, or override)
        last = ended.pop()
        assert pending is not None and pending.decision.status == last.decision.status
        assert headless.stop_reason == f"reasoner: {last.decision.status}"
    else:
        assert (console.success, console.stop_reason) == (headless.success,
                                                          headless.stop_reason)
    assert _essence(console.steps) == _essence(ended) and console.steps
    assert console.oracle_steps == headless.oracle_steps


def test_the_stepper_one_step_at_a_time() -> None:
    world = FakeWorld(fake_scene())
    ep = EpisodeStepper(world, fake_pipeline(), "the mug", target=4)
    with pytest.raises(EpisodeError, match="no proposal yet"):
        ep.execute()
    p = ep.propose()
    assert p.decision.ok and ep.k == 0 and ep.operator == "pending"
    with pytest.raises(EpisodeError, match="grasp 9 does not exist"):
        ep.select_grasp(8)
    ep.select_grasp(1)
    ep.approve()
    rec = ep.execute()
    assert rec.chosen_grasp == 1 and rec.operator == "approved" and rec.outcome.placed
    assert ep.done and ep.success and ep.stop_reason == "target placed in the blue bin"
    with pytest.raises(EpisodeError, match="the episode is over"):
        ep.propose()


def test_a_refused_pick_is_not_executed_and_ends_a_p_episode() -> None:
    world = FakeWorld(fake_scene())
    world.refuse = True
    ep = EpisodeStepper(world, fake_pipeline(), "the mug", target=4,
                        config=EpisodeConfig(stop_on=("P",)))
    ep.propose()
    rec = ep.execute()
    assert not rec.outcome.executed and rec.failure == "P"
    assert ep.done and not ep.success and ep.stop_reason.startswith("failure P")


def test_override_and_reject() -> None:
    ep = EpisodeStepper(FakeWorld(fake_scene()), fake_pipeline(), "the mug", target=4)
    p = ep.propose()
    other = next(m.id for m in p.marks if m.id != p.decision.mark_id)
    assert ep.override(other).decision.mark_id == other and ep.operator == "overridden"
    with pytest.raises(EpisodeError, match="no mark 99"):
        ep.override(99)
    rec = ep.reject()
    assert rec.operator == "rejected" and not rec.outcome.executed
    assert ep.done and ep.stop_reason == "rejected by the operator"
