"""Joining the parts of one object cut apart by a depth step, or by another object lying
across it, on hand-made segments with a stand-in recognizer: same class and the union fits
the class -> one segment; two dice side by side, two classes, pieces with floor between
them, or an unsure recognizer -> unchanged."""

from __future__ import annotations

import numpy as np

from pipeline.localize.merge_parts import (
    bridged,
    class_extents,
    floor_extents,
    merge_parts,
    parts_of_one,
)
from pipeline.records import Recognition
from scenes.camera import Camera, Intrinsics
from scenes.views import Observation

W, H, F, Z = 640, 480, 600.0, 0.5  # 1 px = Z / F = 0.83 mm on the floor
TOP = Z - 0.02  # [m] camera depth of the segments' surfaces, 2 cm above the floor


def observation(*raised: tuple[np.ndarray, float]) -> Observation:
    """A camera 0.5 m above the floor; ``raised`` (mask, depth [m]) pixels nearer."""
    cam = Camera.looking_down(Intrinsics(W, H, F, F, W / 2, H / 2), np.zeros(3), Z)
    depth = np.full((H, W), Z, np.float32)
    for mask, z in raised:
        depth[mask] = z
    return Observation(np.zeros((H, W, 3), np.uint8), depth, cam)


def box(u0: int, v0: int, u1: int, v1: int) -> np.ndarray:
    m = np.zeros((H, W), bool)
    m[v0:v1, u0:u1] = True
    return m


class Names:
    """Recognizes each segment as the class of the first box it overlaps."""

    def __init__(self, named: list[tuple[np.ndarray, str]], confidence: float = 0.9):
        self.named = named
        self.confidence = confidence
        self.calls = 0

    def recognize(self, obs, marks, regions):
        self.calls += 1
        out = {}
        for m in marks:
            name = next(n for b, n in self.named if (b & regions[m.id]).any())
            out[m.id] = Recognition(m.id, ((name, self.confidence),), (("red", 1.0),))
        return out


def test_extents_are_measured_in_metres_on_the_floor() -> None:
    # 120 px x 30 px at 0.83 mm / px -> 0.100 m x 0.025 m
    long_side, short_side = floor_extents(observation(), box(100, 100, 220, 130))
    assert abs(long_side - 120 * Z / F) < 2e-3 and abs(short_side - 30 * Z / F) < 2e-3


def test_class_extents_are_the_catalog_shape_at_its_largest() -> None:
    from scenes.catalog import get_class

    for name in ("water bottle", "wrench", "dice"):
        cls = get_class(name)
        ext = class_extents(name)
        assert ext[0] >= ext[1] >= ext[2] > 0
        assert abs(ext[0] - cls.size_range[1]) < 0.01 * cls.size_range[1]
    assert class_extents("wrench")[2] < 0.25 * class_extents("wrench")[1]  # flat
    assert class_extents("dice")[2] > 0.9 * class_extents("dice")[0]  # a cube


def test_two_halves_of_a_stapler_become_one() -> None:
    top, base = box(100, 100, 180, 130), box(182, 100, 262, 130)  # 0.135 m together
    rec = Names([(top, "stapler"), (base, "stapler")])
    out = merge_parts(observation(), [top, base], rec)
    assert len(out) == 1 and np.array_equal(out[0], top | base)


def test_what_stays_apart() -> None:
    obs = observation()
    a, b = box(100, 100, 130, 130), box(132, 100, 162, 130)  # 25 mm squares, touching
    assert len(merge_parts(obs, [a, b], Names([(a, "dice"), (b, "dice")]))) == 2  # 52 mm > 30
    c, d = box(100, 200, 180, 230), box(182, 200, 262, 230)
    assert len(merge_parts(obs, [c, d], Names([(c, "stapler"), (d, "hammer")]))) == 2
    e, f = box(100, 300, 180, 330), box(200, 300, 280, 330)  # 20 px of floor apart
    floor_between = observation((e, TOP), (f, TOP))
    assert len(merge_parts(floor_between, [e, f], Names([(e, "stapler"), (f, "stapler")]))) == 2
    # two water bottles lying side by side: as long as one, but twice as wide (0.10 m
    # against the catalog bottle's 0.07 m)
    g, h = box(100, 340, 340, 400), box(100, 402, 340, 462)  # 0.20 m x 0.05 m each
    bottles = Names([(g, "water bottle"), (h, "water bottle")])
    assert len(merge_parts(obs, [g, h], bottles)) == 2
    unsure = Names([(c, "stapler"), (d, "stapler")], confidence=0.4)
    assert len(merge_parts(obs, [c, d], unsure)) == 2


def test_a_joined_pair_is_recognised_again_before_joining_a_third() -> None:
    parts = [box(100, 100, 150, 130), box(152, 100, 202, 130), box(204, 100, 254, 130)]
    rec = Names([(p, "hammer") for p in parts])  # 3 x 42 mm = 0.128 m: fits a hammer
    out = merge_parts(observation(), parts, rec)
    assert len(out) == 1 and rec.calls == 3  # all three, then each union once


def test_an_object_lying_across_another_leaves_it_one_object() -> None:
    # a 0.13 m hammer, 2 cm high, with a box 4 cm high across its middle: two pieces
    left, right = box(100, 100, 150, 130), box(170, 100, 256, 130)
    across = box(150, 60, 170, 170)
    obs = observation((left | right, TOP), (across, Z - 0.04))
    assert bridged(obs.depth, left, right)
    out = merge_parts(obs, [left, right, across],
                      Names([(left, "hammer"), (right, "hammer"), (across, "book")]))
    assert len(out) == 2 and any(np.array_equal(s, left | right) for s in out)
    # the same pieces with floor between them are two objects
    apart = observation((left | right, TOP))
    assert not bridged(apart.depth, left, right)
    assert len(merge_parts(apart, [left, right], Names([(left, "hammer"), (right, "hammer")]))) == 2


def test_a_bridge_that_is_mostly_floor_is_no_bridge() -> None:
    # a thin stick across the gap covers a sixth of it: the rest is floor
    left, right = box(100, 100, 150, 130), box(170, 100, 220, 130)
    stick = box(150, 112, 170, 117)
    obs = observation((left | right, TOP), (stick, Z - 0.04))
    assert not bridged(obs.depth, left, right)


def test_the_windowed_bridge_test_answers_as_the_whole_image_does() -> None:
    """``bridged`` looks only at a window around the pair; on random pairs of pieces with
    a gap between them, some at the image's edge, and a random bar across or beside the
    gap, its answer is that of the same test on the whole image."""
    from pipeline.localize.merge_parts import _bridged_in

    rng = np.random.default_rng(7)
    answers = []
    for _ in range(60):
        u0 = int(rng.integers(-40, W - 60))
        v0 = int(rng.integers(-20, H - 30))
        wa, wb, h = (int(x) for x in rng.integers(8, 120, 3))
        gap, dv = int(rng.integers(3, 80)), int(rng.integers(-h // 2, h // 2 + 1))
        a = box(max(u0, 0), max(v0, 0), u0 + wa, v0 + h)
        b = box(u0 + wa + gap, max(v0 + dv, 0), u0 + wa + gap + wb, v0 + dv + h)
        if not a.any() or not b.any():
            continue
        bv = v0 + int(rng.integers(-h, h))
        bar = box(max(u0 + wa - 5, 0), max(bv, 0), u0 + wa + gap + 5, bv + int(rng.integers(2, 2 * h)))
        bar &= ~a & ~b
        depth = observation((a | b, TOP), (bar, Z - float(rng.uniform(0.0, 0.05)))).depth
        whole = _bridged_in(depth, a, b, 0.005, 0.5, open_edges=False)
        assert bridged(depth, a, b) == whole
        answers.append(whole)
    assert 10 <= sum(answers) <= len(answers) - 10, sum(answers)  # both answers are exercised


def test_what_joins_two_pieces_across_the_gap() -> None:
    """Joined: scissors lying over a hammer's handle but below its head (nearer than the
    handle only), a stretch of the object itself at the pieces' height (a thin shaft the
    depth-jump bands ate). Apart: a lower thing between two higher pieces."""
    head, handle = box(100, 100, 150, 140), box(170, 110, 260, 130)
    head_z, handle_z = Z - 0.035, Z - 0.015
    scissors = box(150, 60, 170, 170)
    over_handle = observation((head, head_z), (handle, handle_z), (scissors, Z - 0.025))
    assert bridged(over_handle.depth, head, handle)
    # two stretches of a 12 px shaft, each 3 px narrower on both sides (the jump bands),
    # with 20 px of the shaft between them 2 mm lower
    shaft = box(100, 114, 220, 126)
    a, b = box(100, 117, 150, 123), box(170, 117, 220, 123)
    stretch = observation((shaft, TOP + 0.002), (a | b, TOP))
    assert bridged(stretch.depth, a, b)
    low = observation((head, head_z), (handle, head_z), (scissors, Z - 0.010))
    assert not bridged(low.depth, head, handle)


class Unsure:
    """A stand-in recognizer: ``named`` (box, classes) per segment, by the first box it
    overlaps; a segment overlapping two boxes (a union) gets ``union``."""

    def __init__(self, named: list[tuple[np.ndarray, tuple[tuple[str, float], ...]]],
                 union: tuple[tuple[str, float], ...]):
        self.named, self.union = named, union

    def recognize(self, obs, marks, regions):
        out = {}
        for m in marks:
            hits = [c for b, c in self.named if (b & regions[m.id]).any()]
            out[m.id] = Recognition(m.id, self.union if len(hits) > 1 else hits[0], (("red", 1.0),))
        return out


def test_an_unsure_fragment_joins_its_sure_neighbour_when_the_union_is_that_class() -> None:
    head, handle = box(100, 100, 140, 140), box(142, 112, 262, 128)  # 0.135 m together
    obs = observation()
    hammer = (("hammer", 0.95),)
    fragment = (("teddy bear", 0.55), ("hammer", 0.30))  # a hammer's head alone
    out = merge_parts(obs, [head, handle], Unsure([(head, fragment), (handle, hammer)], hammer))
    assert len(out) == 1 and np.array_equal(out[0], head | handle)
    # the union looks like something else: apart
    other = Unsure([(head, fragment), (handle, hammer)], (("book", 0.7),))
    assert len(merge_parts(obs, [head, handle], other)) == 2
    # the fragment gives the neighbour's class no chance (a die beside a hammer): apart
    die = (("dice", 0.55), ("lego brick", 0.40))
    assert len(merge_parts(obs, [head, handle], Unsure([(head, die), (handle, hammer)], hammer))) == 2
    # sure of another class: apart
    sure = (("teddy bear", 0.9), ("hammer", 0.08))
    assert len(merge_parts(obs, [head, handle], Unsure([(head, sure), (handle, hammer)], hammer))) == 2
    # off in the crops' rule (the shipped weights' training crops are cut without it)
    from pipeline.localize.merge_parts import CROPS_MERGE

    assert len(merge_parts(obs, [head, handle], Unsure([(head, fragment), (handle, hammer)], hammer),
                           CROPS_MERGE)) == 2


def test_parts_of_one_object_by_geometry_alone() -> None:
    """The test the reasoner asks of marks left tied: linked through one another, and
    together the size of one object of the class (a stapler is at most 0.18 m long and
    0.06 m wide: the catalog's shape; 1 px = 0.83 mm)."""
    top, mid, base = box(100, 100, 150, 130), box(152, 100, 200, 130), box(202, 100, 250, 130)
    obs = observation((top | mid | base, TOP))
    assert parts_of_one(obs, [top, mid, base], "stapler")  # 0.125 m, touching in a chain
    assert parts_of_one(obs, [base, top, mid], "stapler")  # linked through the middle one
    assert parts_of_one(obs, [top, base], "stapler")  # the middle part raised between them
    assert not parts_of_one(observation((top | base, TOP)), [top, base], "stapler")  # floor
    assert not parts_of_one(obs, [top], "stapler")  # one mark is no tie
    wide = [box(100, 200, 250, 245), box(100, 247, 250, 292)]  # two staplers side by side:
    assert all(parts_of_one(observation((m, TOP)), [m, m], "stapler") for m in wide)  # each fits

    assert not parts_of_one(observation(*((m, TOP) for m in wide)), wide, "stapler")
    long = [box(100, 300, 230, 330), box(232, 300, 362, 330)]  # 0.22 m: over 0.18 m + 15 %
    assert not parts_of_one(observation(*((m, TOP) for m in long)), long, "stapler")
