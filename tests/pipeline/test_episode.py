"""The episode loop on a kinematic stand-in world (objects vanish when picked): stop
settings, failure attribution, approval hook, target memory, records on disk."""

from __future__ import annotations

from dataclasses import dataclass, replace
from types import SimpleNamespace

import numpy as np
import pytest
from scene_builders import box_scene

from pipeline.backends import BackendChoice, BackendError, make
from pipeline.episode import Approval, EpisodeConfig, attribute, run_episode
from pipeline.records import Outcome
from pipeline.stages import ReasonContext
from pipeline.storage import EpisodeWriter, read_episode
from scenes.errors import FreeGraspError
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


@pytest.mark.slow
def test_lost_object_stops_only_under_m_settings() -> None:
    """Under the paper's protocol (one try per pick) a lost object ends an (S,P,M) episode;
    with the default two tries the engine observes again and goes on."""
    paper = EpisodeConfig(pick_tries=1)
    spm = run_episode(VanishingWorld(medium_scene(), drop={2}), oracle_pipeline(), "x", target=1,
                      config=paper)
    assert not spm.success and spm.steps[-1].failure == "M" and len(spm.steps) == 1
    p_only = run_episode(VanishingWorld(medium_scene(), drop={2}), oracle_pipeline(), "x", target=1,
                         config=EpisodeConfig(stop_on=("P",), pick_tries=1))
    assert p_only.success and len(p_only.steps) == 2
    retried = run_episode(VanishingWorld(medium_scene(), drop={2}), oracle_pipeline(), "x",
                          target=1)
    assert retried.success and len(retried.steps) == 2
    assert retried.steps[0].failure == "M" and retried.steps[0].notes.get("retry") is True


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
    p = pipe.propose(world.observe(), "x", ReasonContext(target_instance=1))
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


class SlippingWorld(VanishingWorld):
    """The first pick of each instance in ``slip`` closes on it and loses it at once, the
    object staying where it was (taken from the fingers mid-lift); the next one holds."""

    def __init__(self, scene: Scene, slip: set[int]):
        super().__init__(scene)
        self.slip = set(slip)

    def pick_and_place(self, T_world_tcp, width=None, expected=None):
        view = observe(self.scene)
        uv, _ = view.camera.project(T_world_tcp[:3, 3][None])
        u, v = np.clip(np.round(uv[0]).astype(int), 0, [639, 479])
        inst = int(view.instances[v, u])
        if inst in self.slip:
            self.slip.discard(inst)
            self.picks.append(inst)
            return Picked(None, False, "P", "closed on nothing (slipped out in the lift)")
        return super().pick_and_place(T_world_tcp, width, expected)


@pytest.mark.slow
def test_a_slip_is_retried_and_the_paper_protocol_counts_it() -> None:
    """A pick that loses the object is retried after a fresh observation (pick_tries=2):
    the target ends placed; with one try it is the episode's P failure."""
    world = SlippingWorld(box_scene([cube(0.5, 0.0)]), slip={1})
    ep = run_episode(world, oracle_pipeline(), "the cube", target=1,
                     config=EpisodeConfig(stop_on=("P",)))
    assert ep.success and world.picks == [1, 1] and len(ep.steps) == 2
    assert ep.steps[0].failure == "P" and ep.steps[0].notes["retry"] is True
    world = SlippingWorld(box_scene([cube(0.5, 0.0)]), slip={1})
    paper = run_episode(world, oracle_pipeline(), "the cube", target=1,
                        config=EpisodeConfig(stop_on=("P",), pick_tries=1))
    assert not paper.success and len(paper.steps) == 1 and "retry" not in paper.steps[0].notes
    # two slips in a row on one object use up both tries
    world = SlippingWorld(box_scene([cube(0.5, 0.0)]), slip={1})
    world.pick_and_place = _always_slips(world)  # type: ignore[method-assign]
    ep = run_episode(world, oracle_pipeline(), "the cube", target=1,
                     config=EpisodeConfig(stop_on=("P",)))
    assert not ep.success and len(ep.steps) == 2 and ep.stop_reason.startswith("failure P")


@pytest.mark.slow
def test_a_retry_does_not_repeat_the_grasp_that_lost_the_object() -> None:
    """The object slips and stays where it was, so a fresh look finds the same grasps:
    the retry takes another one (its pose differs from the failed one by more than the
    grasper's duplicate suppression), and the target ends placed."""
    from pipeline.episode import same_grasp

    world = SlippingWorld(box_scene([cube(0.5, 0.0)]), slip={1})
    tried: list[np.ndarray] = []
    pick = world.pick_and_place

    def recording(T_world_tcp, width=None, expected=None):
        tried.append(np.array(T_world_tcp))
        return pick(T_world_tcp, width, expected)

    world.pick_and_place = recording  # type: ignore[method-assign]
    ep = run_episode(world, oracle_pipeline(), "the cube", target=1,
                     config=EpisodeConfig(stop_on=("P",)))
    assert ep.success and len(tried) == 2
    first, second = (s.grasps[s.chosen_grasp].T_world_grasp for s in ep.steps)
    assert not same_grasp(first, second)
    assert ep.steps[1].grasps and all(not same_grasp(g.T_world_grasp, first)
                                      for g in ep.steps[1].grasps)


def _always_slips(world: VanishingWorld):
    def pick(T_world_tcp, width=None, expected=None):
        world.picks.append(-1)
        return Picked(None, False, "P", "closed on nothing")
    return pick


class FixedChoice:
    """A reasoner that always picks the mark nearest pixel ``uv``, calling it the target,
    with ``alternatives`` (marks nearest those pixels) in its plan, as the geometric one
    writes them."""

    name = "fixed-choice"

    def __init__(self, uv: tuple[float, float], alternatives: tuple[tuple[float, float], ...] = ()):
        self.uv, self.alternatives = np.asarray(uv), [np.asarray(a) for a in alternatives]

    def decide(self, obs, marked, marks, instruction, context):
        import json

        from pipeline.records import Decision

        def nearest(uv):
            return min(marks, key=lambda m: float(np.linalg.norm(np.asarray(m.uv) - uv))).id

        pick = nearest(self.uv)
        raw = json.dumps({"plan": {"alternatives": [nearest(a) for a in self.alternatives]}})
        return Decision(pick, "marker", True, "it is the marker", raw=raw, target_id=pick)


@pytest.mark.slow
def test_an_object_that_cannot_be_grasped_is_not_tried_again_and_again() -> None:
    """The chosen object has no grasp: the next step does not repeat the same failure;
    it takes another free object the reasoner named, or ends at once saying why."""
    from grasp_scenes import BIN, extents, resting

    dx = BIN.inner_x / 2 - extents("marker", 0.15)[1] / 2 - 0.0005
    marker, cube_obj = resting(1, "marker", 0.15, (dx, 0.0), 90.0), \
        resting(2, "rubik's cube", 0.05, (-0.08, 0.05), 0.0)
    scene = Scene(0, (marker[0], cube_obj[0]), {1: marker[1], 2: cube_obj[1]})
    view = observe(scene)
    at = {i: tuple(np.argwhere(view.instances == i).mean(axis=0)[::-1]) for i in (1, 2)}
    # the target is the cube (so the marker is the wrong object, an S failure that the (P)
    # setting lets pass: the case that ran to the step limit)
    pipe = oracle_pipeline()
    pipe.reasoner = FixedChoice(at[1])
    world = VanishingWorld(scene)
    ep = run_episode(world, pipe, "the marker", target=2,
                     config=EpisodeConfig(max_steps=8, stop_on=("P",)))
    assert len(ep.steps) == 1 and not ep.success and world.picks == []
    assert ep.steps[0].failure == "S" and not ep.steps[0].grasps
    assert ep.stop_reason.startswith(f"no grasp on mark {ep.steps[0].decision.mark_id}: 0 of ")
    assert "bin wall" in ep.stop_reason and "nothing else to try" in ep.stop_reason
    assert ep.steps[0].grasp_funnel["kept"] == 0 and "bin wall" in ep.steps[0].grasp_funnel["line"]
    # with another free object named, the next step takes it instead of repeating
    pipe.reasoner = FixedChoice(at[1], alternatives=(at[2],))
    world = VanishingWorld(scene)
    ep = run_episode(world, pipe, "the marker", target=2,
                     config=EpisodeConfig(max_steps=8, stop_on=("P",)))
    assert world.picks == [2] and ep.success and len(ep.steps) == 2
    assert "could not be picked last step" in ep.steps[1].decision.rationale


class PushingWorld(VanishingWorld):
    """:class:`VanishingWorld` that can push: the object under the push's start slides by
    the drag (``moves=False``: the push runs and nothing moves; a number: that fraction
    of the drag, a push that slips)."""

    def __init__(self, scene: Scene, moves: bool | float = True):
        super().__init__(scene)
        self.moves = moves
        self.pushes: list[tuple[int, np.ndarray]] = []

    def push(self, start, end, yaw=None, lean=0.0, expected=None, **kw):
        view = observe(self.scene)
        uv, _ = view.camera.project(np.asarray(start, dtype=float)[None])
        u, v = np.clip(np.round(uv[0]).astype(int), 0, [639, 479])
        inst = int(view.instances[v, u])
        shift = np.subtract(end, start)
        self.pushes.append((inst, shift))
        shift = shift * float(self.moves)
        if self.moves and inst:
            p = self.scene.poses[inst]
            moved = (p.position[0] + shift[0], p.position[1] + shift[1], p.position[2])
            self.scene = replace(self.scene, poses={**self.scene.poses,
                                                    inst: replace(p, position=moved)})
        return SimpleNamespace(pushed=True, refused=False, stopped=False, reason="ok")


def _marker_against_the_wall() -> tuple[Scene, dict[int, tuple[float, float]]]:
    from grasp_scenes import BIN, extents, resting

    dx = BIN.inner_x / 2 - extents("marker", 0.15)[1] / 2 - 0.0005
    marker, cube_obj = resting(1, "marker", 0.15, (dx, 0.0), 90.0), \
        resting(2, "rubik's cube", 0.05, (-0.08, 0.05), 0.0)
    scene = Scene(0, (marker[0], cube_obj[0]), {1: marker[1], 2: cube_obj[1]})
    view = observe(scene)
    return scene, {i: tuple(np.argwhere(view.instances == i).mean(axis=0)[::-1]) for i in (1, 2)}


@pytest.mark.slow
def test_an_object_no_grasp_reaches_is_pushed_into_the_open_then_picked() -> None:
    scene, at = _marker_against_the_wall()
    pipe = oracle_pipeline()
    pipe.reasoner = FixedChoice(at[1])
    world = PushingWorld(scene)
    ep = run_episode(world, pipe, "the marker", target=1, config=EpisodeConfig(stop_on=("P",)))
    first, second = ep.steps
    assert ep.success and world.picks == [1] and len(world.pushes) == 1
    assert world.pushes[0][0] == 1 and world.pushes[0][1][0] < -0.02  # away from the +x wall
    assert not first.grasps and first.outcome.pushed and first.outcome.executed
    assert first.failure is None and first.notes["push"]["why"].startswith("no grasp reaches")
    assert "the next step looks again" in first.outcome.reason
    assert second.grasps and second.outcome.placed
    # push_tries=0: the old behaviour, a P failure without motion
    world = PushingWorld(scene)
    ep = run_episode(world, pipe, "the marker", target=1,
                     config=EpisodeConfig(stop_on=("P",), push_tries=0))
    assert not ep.success and world.pushes == [] and ep.steps[0].failure == "P"
    assert "no grasp on mark" in ep.steps[0].outcome.reason


@pytest.mark.slow
def test_a_push_that_moves_nothing_is_not_made_again() -> None:
    scene, at = _marker_against_the_wall()
    pipe = oracle_pipeline()
    pipe.reasoner = FixedChoice(at[1])
    world = PushingWorld(scene, moves=False)
    ep = run_episode(world, pipe, "the marker", target=1, config=EpisodeConfig(stop_on=("P",)))
    assert len(world.pushes) == 1 and len(ep.steps) == 2 and not ep.success
    assert ep.steps[0].outcome.pushed and ep.steps[1].failure == "P"
    assert ep.stop_reason.startswith("failure P: no grasp on mark")
    with pytest.raises(FreeGraspError, match="push_tries"):
        EpisodeConfig(push_tries=-1)


def test_a_push_that_slips_is_followed_by_a_second_one() -> None:
    """The first drag moves the marker a fifth of the way: still no grasp, so the next
    step pushes again from the new view (``push_tries`` 2), and no third time."""
    scene, at = _marker_against_the_wall()
    pipe = oracle_pipeline()
    pipe.reasoner = FixedChoice(at[1])
    world = PushingWorld(scene, moves=0.2)
    ep = run_episode(world, pipe, "the marker", target=1, config=EpisodeConfig(stop_on=("P",)))
    assert len(world.pushes) == 2 and [s.outcome.pushed for s in ep.steps] == [True, True, False]
    assert world.pushes[0][0] == world.pushes[1][0] == 1  # the marker, twice
    assert ep.steps[2].failure == "P" and ep.stop_reason.startswith("failure P: no grasp on")


@pytest.mark.slow
def test_when_the_world_refuses_every_grasp_the_object_is_pushed() -> None:
    """Every grasp tried is refused before motion (a finger on a wall): in a step nobody
    approved the engine pushes the object instead, once, and the next step picks it."""
    from pipeline.grasping.push import PushCandidate

    class Refuses3(PushingWorld):
        def __init__(self, scene):
            super().__init__(scene)
            self.refused = 0

        def pick_and_place(self, T_world_tcp, width=None, expected=None):
            if self.refused < 3:
                self.refused += 1
                return SimpleNamespace(held=None, placed=False, failure="P", stopped=False,
                                       reason="refused: finger hits red_bin wall", refused=True)
            return super().pick_and_place(T_world_tcp, width, expected)

    pipe = oracle_pipeline()
    push = PushCandidate((0.5, 0.0, 0.05), (0.46, 0.0, 0.05), 0.0, 0.001, 0.04, "drag it 4 cm")
    pipe.with_pushes = lambda p: replace(p, pushes=(push,))  # type: ignore[method-assign]
    world = Refuses3(box_scene([cube(0.5, 0.0)]))
    ep = run_episode(world, pipe, "the cube", target=1, config=EpisodeConfig(stop_on=("P",)))
    first = ep.steps[0]
    assert world.refused == 3 and len(world.pushes) == 1 and ep.success
    assert first.outcome.pushed and first.failure is None and first.chosen_grasp is None
    assert first.outcome.reason.startswith("every grasp refused (refused: finger hits")
    assert first.notes["push"]["why"] == "drag it 4 cm" and first.grasps
    # an operator's approved grasp that is refused stays a refusal: nothing is pushed
    world = Refuses3(box_scene([cube(0.5, 0.0)]))
    ep = run_episode(world, pipe, "the cube", target=1, config=EpisodeConfig(stop_on=("P",)),
                     approve=lambda p: Approval())
    assert world.pushes == [] and ep.steps[0].failure == "P"


def _die_boxed_in() -> tuple[Scene, dict[int, tuple[float, float]]]:
    """A 23 mm die 1 mm from the -y wall with a 60 mm toy block 3 mm beside it: the wall
    blocks closing across the wall, the block closing along it; alone, the die is grasped
    leaning away from the wall (two candidates), and the block has grasps of its own."""
    from grasp_scenes import BIN, extents, resting

    die, block = extents("dice", 0.023), extents("toy block", 0.06)
    y = -(BIN.inner_y / 2 - die[1] / 2 - 0.001)
    objs = (resting(1, "dice", 0.023, (0.0, y), 0.0),
            resting(2, "toy block", 0.06, (die[0] / 2 + 0.003 + block[0] / 2,
                                           y + (block[1] - die[1]) / 2), 0.0))
    scene = Scene(0, tuple(o for o, _ in objs), {o.instance: p for o, p in objs})
    view = observe(scene)
    return scene, {i: tuple(np.argwhere(view.instances == i).mean(axis=0)[::-1]) for i in (1, 2)}


@pytest.mark.slow
def test_a_neighbour_in_the_way_of_every_grasp_is_picked_first() -> None:
    """The die has no grasp and no push (the closed gripper does not fit beside the
    block either); without the block's pixels the grasper finds the die's grasps, so the
    block (found by the pipeline's own watershed masks, no truth) is picked first and the
    next step has grasps on the die. With ``clear_the_way`` off the step fails as before."""
    from pipeline.clearing import marks_in_the_way

    scene, at = _die_boxed_in()
    pipe = BackendChoice("oracle", "oracle", "watershed", "antipodal", recognizer="none").build()
    pipe.reasoner = FixedChoice(at[1])
    alone = Observation.from_view(observe(replace(scene, objects=scene.objects[:1],
                                                  poses={1: scene.poses[1]})))
    p_alone = pipe.propose(alone, "the die", ReasonContext())
    assert p_alone.grasps  # the brute-force answer: without the block the die has grasps

    p = pipe.propose(Observation.from_view(observe(scene)), "the die", ReasonContext())
    assert not p.grasps and not p.pushes
    block_mark = min(p.marks, key=lambda m: float(np.linalg.norm(np.subtract(m.uv, at[2])))).id
    found = marks_in_the_way(pipe, p)
    assert [b.mark_id for b in found] == [block_mark] and found[0].grasps > 0

    world = VanishingWorld(scene)
    ep = run_episode(world, pipe, "the die", target=1, config=EpisodeConfig(stop_on=("P",)))
    first = ep.steps[0]
    assert world.picks[0] == 2 and first.decision.mark_id == block_mark
    assert f"mark {block_mark} is in the way of its grasps" in first.decision.rationale
    assert first.notes["making_way_for"] == p.decision.mark_id
    assert len(ep.steps) >= 2 and ep.steps[1].grasps and ep.steps[1].chosen_instance == 1

    world = VanishingWorld(scene)
    ep = run_episode(world, pipe, "the die", target=1,
                     config=EpisodeConfig(stop_on=("P",), clear_the_way=False))
    assert world.picks == [] and len(ep.steps) == 1 and ep.steps[0].failure == "P"
