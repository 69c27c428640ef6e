"""Push planning on hand-built bins with a known answer: an object flush against a wall is
dragged away from it, a die in a corner with a lean that clears both walls, and nothing is
pushed that has room already or is too flat to press on. The gripper is checked against
the URDF's hulls (yourdfpy, ``grasp_scenes.gripper_hits``), not the planner's model."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from grasp_scenes import (
    BIN,
    extents,
    gripper_hits,
    observation_and_mask,
    resting,
    view_of,
    world_points,
)

from pipeline.grasping.clouds import bin_wall_points
from pipeline.grasping.push import (
    PushCandidate,
    PushPlannerConfig,
    first_accepted_push,
    plan_pushes,
)
from robots.push import push_pose
from scenes.errors import FreeGraspError


def _plan(*objects, config: PushPlannerConfig | None = None):
    view = view_of(*objects)
    obs, mask = observation_and_mask(view, 1)
    return view, plan_pushes(obs.depth, obs.camera, mask.mask, config)


def _gripper_at(c: PushCandidate, at: str = "start") -> SimpleNamespace:
    tip = np.array(c.start if at == "start" else c.end)
    T = push_pose(tip, c.yaw, c.lean, np.subtract(c.end, c.start))
    return SimpleNamespace(T_world_tcp=T, width=0.0)


def _walls() -> np.ndarray:
    lo = np.array([BIN.centre[0] - 0.3, BIN.centre[1] - 0.3, 0.0])
    return bin_wall_points(BIN, lo, -lo + 2 * np.r_[BIN.centre, 0.0], 0.002)


def test_a_box_flush_against_a_wall_is_dragged_away_from_it() -> None:
    # a juice box lying 1 mm from the +x wall: the direction away from it is -x
    half = extents("juice box", 0.10)[0] / 2
    box = resting(1, "juice box", 0.10, (BIN.inner_x / 2 - half - 0.001, 0.02), 0.0)
    view, plan = _plan(box)
    assert plan.pushes, plan.reason
    c = plan.pushes[0]
    d = np.subtract(c.end, c.start)[:2]
    assert d[0] < 0 and abs(d[1]) < -d[0], d  # mostly away from the +x wall
    assert 0.035 < c.distance < 0.085
    assert c.clearance_before < 0.01 < 0.03 < c.clearance_after
    # the pads press on the object's top: a few mm below it, within its footprint
    top = float(world_points(view, (1,))[:, 2].max())
    assert top - 0.006 < c.start[2] < top
    centre = np.array(box[1].position[:2])
    assert np.linalg.norm(np.array(c.start[:2]) - centre) < 0.03
    # the executor's gripper at the start and the end of the drag clears the wall
    walls = _walls()
    for at in ("start", "end"):
        hits = gripper_hits(_gripper_at(c, at), walls)
        assert hits["fingers"] == 0 and hits["linkage"] == 0, (at, hits)
    assert "drag it" in c.why and "cm" in c.why


def test_a_die_in_a_corner_is_pulled_out_with_a_lean_clear_of_both_walls() -> None:
    size = 0.025
    half = extents("dice", size)[:2] / 2
    die = resting(1, "dice", size, (BIN.inner_x / 2 - half[0] - 0.001,
                                    BIN.inner_y / 2 - half[1] - 0.001), 0.0)
    _, plan = _plan(die)
    assert plan.pushes, plan.reason
    c = plan.pushes[0]
    d = np.subtract(c.end, c.start)[:2]
    assert d[0] < 0 and d[1] < 0  # out of the (+x, +y) corner
    # straight down the gripper's body cannot clear both walls beside a 25 mm die
    assert math.degrees(c.lean) >= 30
    walls = _walls()
    hits = gripper_hits(_gripper_at(c), walls)
    assert hits["fingers"] == 0 and hits["linkage"] == 0, hits
    upright = SimpleNamespace(T_world_tcp=push_pose(np.array(c.start), c.yaw), width=0.0)
    assert sum(gripper_hits(upright, walls).values()) > 0  # the lean is what clears them


def test_a_mask_of_only_the_top_does_not_make_the_objects_sides_obstacles() -> None:
    """A 57 mm cube flush in the (+x, +y) corner, its mask only the top face (as a depth
    region often is): the sides seen beside the mask move with the cube, so it is still
    dragged out of the corner. Taken for neighbours, they block every drag."""
    size = 0.057
    half = extents("rubik's cube", size)[:2] / 2
    cube = resting(1, "rubik's cube", size, (BIN.inner_x / 2 - half[0] - 0.001,
                                              BIN.inner_y / 2 - half[1] - 0.001), 0.0)
    view = view_of(cube)
    obs, mask = observation_and_mask(view, 1)
    pts, uv = view.camera.depth_to_points(view.depth)
    top = float(world_points(view, (1,))[:, 2].max())
    top_face = np.zeros_like(mask.mask)
    on_top = (view.instances[uv[:, 1], uv[:, 0]] == 1) & (pts[:, 2] > top - 0.004)
    top_face[uv[on_top, 1], uv[on_top, 0]] = True
    sides = int(mask.mask.sum() - top_face.sum())
    assert sides > 0.1 * mask.mask.sum()  # the camera sees the sides beside the top
    plan = plan_pushes(obs.depth, obs.camera, top_face)
    assert plan.pushes, plan.reason
    d = np.subtract(plan.pushes[0].end, plan.pushes[0].start)[:2]
    assert d[0] < 0 and d[1] < 0  # out of the corner
    blind = plan_pushes(obs.depth, obs.camera, top_face, PushPlannerConfig(own_band=0.0))
    assert not blind.pushes and "more room" in blind.reason


def test_nothing_is_pushed_that_has_room_or_is_too_flat() -> None:
    cube = resting(1, "rubik's cube", 0.05, (0.0, 0.0), 0.0)
    _, plan = _plan(cube)
    assert not plan.pushes and "more room" in plan.reason
    # against a wall but only a few millimetres high: nothing to press on
    half = extents("eraser", 0.05)[1] / 2
    flat = resting(1, "eraser", 0.05, (0.0, BIN.inner_y / 2 - half - 0.001), 0.0)
    high = extents("eraser", 0.05)[2]
    cfg = PushPlannerConfig(press=high)
    _, plan = _plan(flat, config=cfg)
    assert not plan.pushes and "too flat" in plan.reason


def test_a_neighbour_in_the_way_is_not_ploughed_into() -> None:
    """A box against the +x wall with a taller cube 35 mm from it at -x: the drag keeps
    clear of the cube and ends with room from both the cube and the wall (brute force over
    the two objects' points)."""
    half = extents("juice box", 0.10)[0] / 2
    x = BIN.inner_x / 2 - half - 0.001
    box = resting(1, "juice box", 0.10, (x, 0.0), 0.0)
    other = resting(2, "rubik's cube", 0.06, (x - 2 * half - 0.035, 0.0), 0.0)
    view, plan = _plan(box, other)
    assert plan.pushes, plan.reason
    c = plan.pushes[0]
    shift = np.subtract(c.end, c.start)[:2]
    ours, theirs = world_points(view, (1,))[::7, :2], world_points(view, (2,))[::7, :2]

    def gap(f: float) -> float:
        d = (ours + f * shift)[:, None, :] - theirs[None, :, :]
        return float(np.sqrt((d ** 2).sum(axis=2)).min())

    assert min(gap(f) for f in np.linspace(0.0, 1.0, 11)) > 0.01  # never into the cube
    wall_gap = BIN.centre[0] + BIN.inner_x / 2 - float((ours + shift)[:, 0].max())
    assert min(gap(1.0), wall_gap) > 0.015  # room on both sides at the end


def test_push_records_round_trip_and_bad_settings_are_refused() -> None:
    c = PushCandidate((0.5, 0.0, 0.04), (0.45, 0.0, 0.04), 0.3, 0.002, 0.05, "why", 0.4)
    assert PushCandidate.from_json(c.to_json()) == c
    assert c.distance == pytest.approx(0.05)
    with pytest.raises(FreeGraspError, match="not a push record"):
        PushCandidate.from_json({"start": [0.5, 0.0], "end": [0.4, 0.0, 0.0], "yaw": 0})
    with pytest.raises(FreeGraspError, match="distances"):
        PushPlannerConfig(distances=())
    with pytest.raises(FreeGraspError, match="max_pushes"):
        PushPlannerConfig(max_pushes=0)


class _RefusingWorld:
    """Refuses the first ``refuse`` pushes it is handed, then makes every one."""

    def __init__(self, refuse: int) -> None:
        self.refuse, self.calls = refuse, []

    def push(self, start, end, yaw=None, lean=0.0, expected=None, **kw):  # type: ignore[no-untyped-def]
        self.calls.append((tuple(start), expected, kw))
        n = len(self.calls)
        refused = n <= self.refuse
        return SimpleNamespace(refused=refused, pushed=not refused,
                               reason=f"refusal {n}" if refused else "ok")


def _candidates(n: int) -> list[PushCandidate]:
    return [PushCandidate((0.01 * k, 0.0, 0.1), (0.01 * k + 0.05, 0.0, 0.1), 0.0, 0.01, 0.03,
                          f"push {k}") for k in range(n)]


def test_the_first_push_the_world_takes_is_made_and_the_refusals_say_why() -> None:
    pushes = _candidates(4)
    world = _RefusingWorld(refuse=2)
    attempt = first_accepted_push(world, pushes, expected=7, stop="event")
    assert attempt.made is pushes[2] and attempt.result.pushed
    assert attempt.refusals == ("refusal 1", "refusal 2")
    assert [c[0] for c in world.calls] == [p.start for p in pushes[:3]]
    assert all(c[1] == 7 and c[2] == {"stop": "event"} for c in world.calls)

    world = _RefusingWorld(refuse=10)
    attempt = first_accepted_push(world, pushes, expected=7, tries=2)
    assert attempt.made is None and len(world.calls) == 2
    assert attempt.refusals == ("refusal 1", "refusal 2") and attempt.result.refused
