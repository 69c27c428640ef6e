"""The push primitive in PyBullet: the closed pads drag a book lying against the bin wall
into the open (judged on the simulator's pose), refusals move nothing, and the leant pose
puts the pads' lowest point where it was asked."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.tools.bench_grasp import placed_scene
from robots.gripper_geometry import pad_corners
from robots.push import push_pose
from robots.world import SimWorld


@pytest.fixture(scope="module")
def book_world():
    scene = placed_scene("book", 0, "wall")  # a book 2 mm from the -y wall
    with SimWorld(scene, settle=0.3) as w:
        yield w


def _top_centre(w: SimWorld) -> np.ndarray:
    """The centre of the book's top face (the simulator's mesh, for the test only)."""
    T = w.object_pose(1)
    v = w.model(1).mesh.vertices @ T[:3, :3].T + T[:3, 3]
    return np.array([*v[:, :2].mean(axis=0), v[:, 2].max()])


@pytest.mark.slow
def test_a_book_against_the_wall_is_dragged_into_the_open(book_world: SimWorld) -> None:
    w = book_world
    b = w.workcell.red_bin
    top = _top_centre(w)
    wall_gap = top[1] - (b.centre[1] - b.inner_y / 2)
    start = top - [0.0, 0.0, 0.004]
    end = start + [0.0, 0.06, 0.0]  # away from the -y wall
    before = w.object_pose(1)[:3, 3].copy()
    out = w.push(start, end, expected=1)
    assert out.pushed and not out.refused and out.reason == "ok", out.reason
    after = w.object_pose(1)[:3, 3]
    moved = after - before
    assert moved[1] > 0.04 and abs(moved[0]) < 0.02, moved  # followed the pads
    assert out.moved == pytest.approx(float(np.linalg.norm(moved[:2])), abs=1e-3)
    assert w.in_red_bin(1) and abs(after[2] - before[2]) < 0.01  # still lying flat
    assert [p for p, _ in out.phases][:6] == ["close", "approach", "descend", "push", "lift",
                                             "open"]
    assert w.at_park()
    assert _top_centre(w)[1] - (b.centre[1] - b.inner_y / 2) > wall_gap + 0.04


def test_bad_pushes_are_refused_before_any_motion(book_world: SimWorld) -> None:
    w = book_world
    q0, t0 = w.executor.q().copy(), w.sim_time
    inside = _top_centre(w)
    b = w.workcell.red_bin
    outside = np.array([b.centre[0] + b.inner_x, b.centre[1], inside[2]])
    cases = {
        "outside the red bin": (outside, inside, {}),
        "longer than": (inside, inside + [0.0, 0.2, 0.0], {}),
        "same point": (inside, inside, {}),
        "finite": (inside * np.nan, inside, {}),
        "lean must be": (inside, inside + [0.0, 0.05, 0.0], {"lean": math.radians(80)}),
        "expected object 9": (inside, inside + [0.0, 0.05, 0.0], {"expected": 9}),
    }
    for words, (s, e, kw) in cases.items():
        out = w.push(s, e, **kw)
        assert out.refused and not out.pushed and words in out.reason, (words, out.reason)
    assert np.array_equal(w.executor.q(), q0) and w.sim_time == t0


def test_the_leant_push_pose_puts_the_pads_where_asked() -> None:
    tip = np.array([0.5, 0.05, 0.04])
    for lean in (0.0, math.radians(35)):
        T = push_pose(tip, yaw=0.7, lean=lean, toward=[1.0, 1.0])
        # the closed pads' far ends: their centre lies at the tip
        corners = pad_corners(None) @ T[:3, :3].T + T[:3, 3]
        far = corners[np.argsort(corners @ T[:3, 2])[-8:]]
        assert np.linalg.norm(far.mean(axis=0) - tip) < 0.002
        tilt = math.degrees(math.acos(-T[2, 2]))
        assert tilt == pytest.approx(math.degrees(lean), abs=1e-6)
        if lean:  # the gripper's top leans towards +x +y: it lies above the tip that way
            up = -T[:3, 2]
            assert up[0] > 0 and up[1] > 0 and up[0] == pytest.approx(up[1])
        else:  # straight down, the closing direction horizontal at the yaw
            assert T[:3, 0] == pytest.approx([math.cos(0.7), math.sin(0.7), 0.0])
