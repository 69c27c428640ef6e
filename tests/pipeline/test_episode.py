"""The episode loop on a kinematic stand-in world (objects vanish when picked): stop
settings, failure attribution, approval hook, target memory, records on disk."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest
from scene_builders import box_scene

from pipeline.backends import BackendChoice, BackendError, make
from pipeline.episode import Approval, EpisodeConfig, attribute, run_episode
from pipeline.records import Outcome
from pipeline.stages import ReasonContext
from pipeline.storage import EpisodeWriter, read_episode
from scenes.generate import Scene
from scenes.views import Observation, observe

S = 0.06


def cube(x: float, y: float, layer: int = 0) -> tuple[str, float, tuple[float, float, float]]:
    return ("rubik's cube", S, (x, y, 0.01 + S / 2 + layer * S * 1.05))


@dataclass
class Picked:
    held: int | None
    placed: bool
    failure: str | None
    reason: str
    stopped: bool = False


class VanishingWorld:
    """Picks the object under the grasp point and removes it: no physics, exact truth."""

    def __init__(self, scene: Scene, drop: set[int] | None = None):
        self.scene = scene
        self.drop = drop or set()  # instances that are "lost in motion"
        self.picks: list[int] = []

    def observe(self) -> Observation:
        return Observation.from_view(observe(self.scene))

    def pick_and_place(self, T_world_tcp, width=None, expected=None):
        view = observe(self.scene)
        uv, _ = view.camera.project(T_world_tcp[:3, 3][None])
        u, v = np.clip(np.round(uv[0]).astype(int), 0, [639, 479])
        win = view.instances[max(v - 3, 0):v + 4, max(u - 3, 0):u + 4]
        ids, counts = np.unique(win[win > 0], return_counts=True)
        if len(ids) == 0:
            return Picked(None, False, "P", "closed on nothing")
        held = int(ids[np.argmax(counts)])
        self.picks.append(held)
        objs = tuple(o for o in self.scene.objects if o.instance != held)
        poses = {k: p for k, p in self.scene.poses.items() if k != held}
        self.scene = replace(self.scene, objects=objs, poses=poses)
        if held in self.drop:
            return Picked(held, False, "M", "lost during the motion")
        return Picked(held, True, None, "ok")


def oracle_pipeline():
    return BackendChoice("oracle", "oracle", "oracle", "antipodal", recognizer="none").build()


def medium_scene() -> Scene:  # 2 lies on 1; 3 apart
    return box_scene([cube(0.5, 0.0), cube(0.52, 0.015, 1), cube(0.42, -0.1)])


def test_medium_scene_takes_exactly_the_oracle_number_of_picks() -> None:
    world = VanishingWorld(medium_scene())
    ep = run_episode(world, oracle_pipeline(), "the lower cube", target=1)
    assert ep.success and ep.oracle_steps == 2
    assert world.picks == [2, 1] and len(ep.steps) == 2
    assert [s.failure for s in ep.steps] == [None, None]
    assert not ep.steps[0].decision.is_target and ep.steps[1].decision.is_target


def test_lost_object_stops_only_under_m_settings() -> None:
    spm = run_episode(VanishingWorld(medium_scene(), drop={2}), oracle_pipeline(), "x", target=1)
    assert not spm.success and spm.steps[-1].failure == "M" and len(spm.steps) == 1
    p_only = run_episode(VanishingWorld(medium_scene(), drop={2}), oracle_pipeline(), "x", target=1,
                         config=EpisodeConfig(stop_on=("P",)))
    assert p_only.success and len(p_only.steps) == 2


def test_wrong_object_is_a_p_or_s_failure() -> None:
    world = VanishingWorld(medium_scene())

    def choose_three(p):
        mark3 = next(m.id for m in p.marks if p.obs.truth.instances[
            int(m.uv[1]), int(m.uv[0])] == 3)
        return Approval("override", mark_id=mark3)

    ep = run_episode(world, oracle_pipeline(), "x", target=1, approve=choose_three)
    assert ep.steps[0].operator == "overridden"
    assert ep.steps[0].failure == "S"  # the mask is object 3, not an acceptable first pick
    assert world.picks == [3] and not ep.success


def test_attribution_rules() -> None:
    world = VanishingWorld(medium_scene())
    pipe = oracle_pipeline()
    p = pipe.propose(world.observe(), "x", ReasonContext(extra={"target_instance": 1}))
    assert attribute(p, Outcome(True, 2, True), 1).failure is None
    assert attribute(p, Outcome(True, 3, True), 1).failure == "P"  # grasped another object
    assert attribute(p, Outcome(True, None, False, "P"), 1).failure == "P"
    assert attribute(p, Outcome(True, 2, False, "M"), 1).failure == "M"


def test_reject_ends_the_episode_without_motion() -> None:
    world = VanishingWorld(medium_scene())
    ep = run_episode(world, oracle_pipeline(), "x", target=1, approve=lambda p: Approval("reject"))
    assert world.picks == [] and ep.stop_reason == "rejected by the operator"


def test_records_round_trip_on_disk(tmp_path) -> None:
    world = VanishingWorld(medium_scene())
    writer = EpisodeWriter(tmp_path, {"seed": 0})
    ep = run_episode(world, oracle_pipeline(), "the lower cube", target=1,
                     on_step=writer.write_step)
    writer.finish(ep)
    doc = read_episode(tmp_path)
    assert doc["success"] is True and len(doc["steps"]) == 2
    s0 = doc["steps"][0]
    assert s0["rgb"].shape == (480, 640, 3) and s0["marked"].shape == (480, 640, 3)
    assert s0["mask_array"].sum() == ep.steps[0].mask.area
    assert s0["decision"]["mark_id"] == ep.steps[0].decision.mark_id
    assert len(s0["grasps"]) == len(ep.steps[0].grasps)


def test_unknown_backend_lists_valid_options() -> None:
    with pytest.raises(BackendError, match="valid: oracle, depth"):
        make("localizer", "molmo7b")
    with pytest.raises(BackendError, match="stages: localizer"):
        make("planner", "x")


@dataclass
class Refused(Picked):
    refused: bool = True


class RefusingWorld(VanishingWorld):
    """Refuses the first ``n`` grasps before any motion (say, a finger on a wall)."""

    def __init__(self, scene: Scene, n: int):
        super().__init__(scene)
        self.n = n
        self.tried = 0

    def pick_and_place(self, T_world_tcp, width=None, expected=None):
        self.tried += 1
        if self.tried <= self.n:
            return Refused(None, False, "P", f"refused: finger on a wall ({self.tried})")
        return super().pick_and_place(T_world_tcp, width, expected)


def test_a_refused_grasp_is_followed_by_the_next_candidate_when_nobody_approved() -> None:
    world = RefusingWorld(box_scene([cube(0.5, 0.0)]), n=2)
    ep = run_episode(world, oracle_pipeline(), "the cube", target=1)
    first = ep.steps[0]
    assert ep.success and world.tried == 3 and first.chosen_grasp == 2
    assert "after grasp 1: refused: finger on a wall (1); grasp 2" in first.outcome.reason
    # one try only: the refusal ends the step as a P failure, nothing moved
    world = RefusingWorld(box_scene([cube(0.5, 0.0)]), n=1)
    ep = run_episode(world, oracle_pipeline(), "the cube", target=1,
                     config=EpisodeConfig(grasp_tries=1))
    assert not ep.success and world.tried == 1 and not ep.steps[0].outcome.executed
    assert ep.steps[0].failure == "P"
    # an operator's approved grasp is tried alone
    world = RefusingWorld(box_scene([cube(0.5, 0.0)]), n=1)
    ep = run_episode(world, oracle_pipeline(), "the cube", target=1,
                     approve=lambda p: Approval())
    assert world.tried == 1 and ep.steps[0].operator == "approved"
