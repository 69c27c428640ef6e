"""Tests of scenes.instructions: generated grasp instructions single out their target.

Scenes are hand-built fact lists over classes that the catalog registers (picked from
``class_names()`` so the tests follow the catalog as it grows); the lexicon tests add
stand-in classes for the duration of one test.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from scenes import catalog
from scenes.catalog import Colour, ObjectClass
from scenes.errors import FreeGraspError
from scenes.instructions import (
    EXTREME_MARGIN,
    STYLES,
    Instruction,
    ObjectFacts,
    generate_instructions,
    refers_to,
)


def _classes(k: int) -> list[str]:
    """``k`` distinct catalog class names, preferring ones with several colours."""
    names = sorted(catalog.class_names(), key=lambda n: -len(catalog.get_class(n).colours))
    if len(names) < k:
        pytest.skip(f"the catalog has {len(names)} classes, this test needs {k}")
    return names[:k]


def _colours(name: str, k: int) -> list[str]:
    cols = [c.name for c in catalog.get_class(name).colours]
    if len(cols) < k:
        pytest.skip(f"class {name!r} has {len(cols)} colours, this test needs {k}")
    return cols[:k]


def _obj(i: int, name: str, x: float, y: float, colour: str | None = None,
         visible: float = 1.0) -> ObjectFacts:
    colour = colour or catalog.get_class(name).colours[0].name
    return ObjectFacts(i, name, colour, (x, y), visible, 500)


def _check(objects: list[ObjectFacts], target: int, occluders: dict[int, list[int]],
           seed: int, n: int = 3) -> list[Instruction]:
    out = generate_instructions(objects, target, occluders, np.random.default_rng(seed), n=n)
    assert len(out) == n
    for ins in out:
        assert ins.text.strip()
        assert ins.style in STYLES
        assert ins.target == target
        assert refers_to(ins, objects, occluders) == [target], ins
    return out


# ----------------------------------------------------------------------------- (1) unique


def test_unique_class_target_gets_three_distinct_styles() -> None:
    a, b, c = _classes(3)
    objects = [_obj(1, a, 0.2, 0.2), _obj(2, b, 0.5, 0.5), _obj(3, c, 0.8, 0.7)]
    seen: set[str] = set()
    for seed in range(30):
        out = _check(objects, 2, {}, seed)
        assert len({i.style for i in out}) == 3, [i.style for i in out]
        seen.update(i.style for i in out)
    # a unique class may be named bare
    assert "name" in seen
    assert "ordinal" not in seen  # no "second X from the left" with a single X


# ----------------------------------------------------------------------------- (2) ambiguous


def test_two_of_a_class_left_and_right_never_bare_name() -> None:
    a, b = _classes(2)
    col = _colours(a, 1)[0]
    objects = [_obj(1, a, 0.2, 0.5, col), _obj(2, a, 0.8, 0.5, col), _obj(3, b, 0.5, 0.1)]
    for target in (1, 2):
        for seed in range(40):
            out = _check(objects, target, {}, seed)
            assert all(i.style not in ("name", "description") for i in out)
            assert all(_bare(i) is False for i in out)
    bare = Instruction(text=a, style="name", class_name=a)
    assert refers_to(bare, objects, {}) == [1, 2]
    left = replace(bare, text=f"the {a} on the left", style="position", region="left")
    assert refers_to(left, objects, {}) == [1]
    assert refers_to(replace(left, region="right"), objects, {}) == [2]


def _bare(ins: Instruction) -> bool:
    """Whether an instruction's referent is the class alone."""
    return (ins.colour is None and ins.region is None and ins.extreme is None
            and ins.ordinal is None and ins.relation is None)


def test_ordinal_and_extreme_resolve_with_margins() -> None:
    (a,) = _classes(1)
    objects = [_obj(1, a, 0.10, 0.5), _obj(2, a, 0.45, 0.5), _obj(3, a, 0.50, 0.2),
               _obj(4, a, 0.90, 0.5)]
    second = Instruction(text="", style="ordinal", class_name=a, ordinal=2, ordinal_from="left")
    assert refers_to(second, objects, {}) == [2, 3]  # 0.45 vs 0.50: too close to rank
    assert refers_to(replace(second, ordinal=1), objects, {}) == [1]
    assert refers_to(replace(second, ordinal=1, ordinal_from="right"), objects, {}) == [4]
    assert refers_to(replace(second, ordinal=5), objects, {}) == []
    leftmost = Instruction(text="", style="position", class_name=a, extreme="left")
    assert refers_to(leftmost, objects, {}) == [1]
    close = [_obj(1, a, 0.1, 0.5), _obj(2, a, 0.1 + EXTREME_MARGIN / 2, 0.5)]
    assert refers_to(leftmost, close, {}) == [1, 2]


def test_region_boundaries_are_generous_when_checking() -> None:
    (a,) = _classes(1)
    # 0.36 is just right of the left third: generation would not call it "left", but a
    # check must count it, so "the X on the left" is not unique here.
    objects = [_obj(1, a, 0.1, 0.5), _obj(2, a, 0.36, 0.5)]
    left = Instruction(text="", style="position", class_name=a, region="left")
    assert refers_to(left, objects, {}) == [1, 2]
    corner = replace(left, region="top_left")
    assert refers_to(corner, [_obj(1, a, 0.1, 0.1), _obj(2, a, 0.1, 0.5)], {}) == [1]
    for seed in range(20):
        out = _check([*objects, _obj(3, _classes(2)[1], 0.9, 0.9)], 1, {}, seed)
        assert all(i.region != "left" for i in out)


# ----------------------------------------------------------------------------- (3) relation


def _under_scene() -> tuple[list[ObjectFacts], dict[int, list[int]], str, str]:
    a, b, c = _classes(3)
    col = _colours(a, 1)[0]
    objects = [
        _obj(1, a, 0.50, 0.50, col),  # the target, under the anchor
        _obj(2, b, 0.60, 0.45),       # unique class, lies on the target
        _obj(3, a, 0.55, 0.56, col),  # a twin, close by: position and rank cannot tell
        _obj(4, c, 0.10, 0.90),
    ]
    return objects, {1: [2]}, a, b


def test_relation_under_unique_occluder() -> None:
    objects, occ, _a, _b = _under_scene()
    unders = []
    for seed in range(50):
        for ins in _check(objects, 1, occ, seed):
            if ins.relation == "under":
                unders.append(ins)
    assert unders, "no 'under' instruction in 50 seeds"
    for ins in unders:
        assert ins.style == "relation"
        assert ins.anchor == 2
        assert ins.anchor_noun is not None and ins.anchor_noun.lower() in ins.text.lower()
        # the occluder is what makes it true: without the edge nothing is under it
        assert refers_to(ins, objects, {}) == []
        assert refers_to(ins, objects, {1: [2], 3: [2]}) == [1, 3]


def test_on_top_of_and_direction_relations() -> None:
    a, b = _classes(2)
    objects = [_obj(1, a, 0.3, 0.5), _obj(2, a, 0.8, 0.5), _obj(3, b, 0.5, 0.5)]
    on = Instruction(text="", style="relation", class_name=a, relation="on_top_of", anchor=3)
    assert refers_to(on, objects, {3: [1]}) == [1]
    assert refers_to(on, objects, {1: [3]}) == []
    left = replace(on, relation="left_of")
    assert refers_to(left, objects, {}) == [1]
    assert refers_to(replace(on, relation="right_of"), objects, {}) == [2]
    assert refers_to(replace(on, relation="above"), objects, {}) == []
    assert refers_to(replace(on, relation="next_to"), objects, {}) == [1, 2]
    far = [_obj(1, a, 0.05, 0.5), _obj(3, b, 0.6, 0.5)]
    assert refers_to(left, far, {}) == []  # 0.55 apart: not next to each other
    with pytest.raises(FreeGraspError, match="anchor"):
        refers_to(replace(on, anchor=None), objects, {})


# ----------------------------------------------------------------------------- (4) colour


def test_colour_instruction_names_the_right_colour() -> None:
    a, b = _classes(2)
    red, blue = _colours(a, 2)
    objects = [_obj(1, a, 0.5, 0.5, red), _obj(2, a, 0.52, 0.48, blue), _obj(3, b, 0.1, 0.9)]
    for target, mine, other in ((1, red, blue), (2, blue, red)):
        coloured = []
        for seed in range(30):
            coloured += [i for i in _check(objects, target, {}, seed) if i.colour is not None]
        assert coloured, "no colour instruction in 30 seeds"
        for ins in coloured:
            assert ins.colour == mine
            words = ins.text.lower().replace("?", " ").replace(".", " ").split()
            assert mine in words and other not in words
    red_one = Instruction(text="the red one", style="colour", colour=red)
    assert refers_to(red_one, objects, {}) == [1]


# ----------------------------------------------------------------------------- (5) determinism


def test_deterministic_given_seed_and_varied_across_seeds() -> None:
    objects, occ, _a, _b = _under_scene()
    for target in (1, 2, 4):
        first = generate_instructions(objects, target, occ, np.random.default_rng(7))
        again = generate_instructions(objects, target, occ, np.random.default_rng(7))
        assert first == again
    texts = {tuple(i.text for i in generate_instructions(objects, 4, occ,
                                                          np.random.default_rng(s)))
             for s in range(20)}
    assert len(texts) >= 15
    styles = {i.style for s in range(20)
              for i in generate_instructions(objects, 4, occ, np.random.default_rng(s))}
    assert len(styles) >= 4


# ----------------------------------------------------------------------------- (6) impossible


def test_identical_twins_without_neighbours_raise() -> None:
    (a,) = _classes(1)
    objects = [_obj(1, a, 0.5, 0.5), _obj(2, a, 0.5, 0.5)]
    with pytest.raises(FreeGraspError, match="cannot single out object 1"):
        generate_instructions(objects, 1, {}, np.random.default_rng(0))


def test_bad_input_raises() -> None:
    a, b = _classes(2)
    objects = [_obj(1, a, 0.2, 0.2), _obj(2, b, 0.7, 0.7)]
    with pytest.raises(FreeGraspError, match="not among"):
        generate_instructions(objects, 9, {}, np.random.default_rng(0))
    with pytest.raises(FreeGraspError, match="twice"):
        generate_instructions([*objects, _obj(2, a, 0.5, 0.5)], 1, {}, np.random.default_rng(0))
    with pytest.raises(FreeGraspError):
        generate_instructions([*objects, ObjectFacts(3, "no such class", "red", (0.5, 0.5),
                                                     1.0, 9)], 1, {}, np.random.default_rng(0))


def test_few_styles_still_give_n_valid_instructions() -> None:
    (a,) = _classes(1)
    # only rank along x (or the extreme) tells them apart
    objects = [_obj(1, a, 0.45, 0.5), _obj(2, a, 0.62, 0.5)]
    for seed in range(10):
        out = _check(objects, 2, {}, seed, n=4)
        assert len({i.text.lower() for i in out}) >= 2


# ----------------------------------------------------------------------------- lexicon


@pytest.fixture
def stand_ins(monkeypatch: pytest.MonkeyPatch) -> tuple[str, str]:
    """Two stand-in classes sharing the synonym "gizmo", for the duration of one test."""
    catalog.class_names()  # load the real catalog first

    def make(name: str, synonyms: tuple[str, ...]) -> ObjectClass:
        return ObjectClass(name, synonyms, ("the test thing with a dial",), (0.1, 0.1),
                           (0.1, 0.1), 0.5, (Colour("red", (200, 0, 0)),),
                           builder=lambda size, colour: [])

    one, two = "zz test doohickey", "zz test whatsit"
    monkeypatch.setitem(catalog._REGISTRY, one, make(one, ("gizmo", "zz test doohickeys",
                                                           "blue widget", "thingamajig")))
    monkeypatch.setitem(catalog._REGISTRY, two, make(two, ("gizmo",)))
    return one, two


def _texts(objects: list[ObjectFacts], target: int, seeds: int = 60) -> str:
    return " | ".join(i.text.lower() for s in range(seeds)
                      for i in generate_instructions(objects, target, {},
                                                     np.random.default_rng(s)))


def test_synonyms_filtered_by_scene(stand_ins: tuple[str, str]) -> None:
    one, two = stand_ins
    alone = _texts([_obj(1, one, 0.2, 0.2), _obj(2, _classes(1)[0], 0.8, 0.8)], 1)
    assert "gizmo" in alone and "thingamajig" in alone
    assert "doohickeys" not in alone  # plural
    assert "widget" not in alone  # a colour word the object may not have
    together = _texts([_obj(1, one, 0.2, 0.2), _obj(2, two, 0.8, 0.8)], 1)
    assert "gizmo" not in together  # would name the other class too
    assert "thingamajig" in together
    # the shared description would fit both classes: not used while both are there
    assert "dial" in alone and "dial" not in together


# ----------------------------------------------------------------------------- catalog-wide


def test_random_scenes_over_the_catalog() -> None:
    names = catalog.class_names()
    rng = np.random.default_rng(3)
    made = 0
    for _ in range(60):
        k = int(rng.integers(2, 12))
        objects = []
        for i in range(k):
            cls = catalog.get_class(names[int(rng.integers(len(names)))])
            colour = cls.colours[int(rng.integers(len(cls.colours)))].name
            objects.append(ObjectFacts(i + 1, cls.name, colour,
                                       (float(rng.random()), float(rng.random())),
                                       float(rng.uniform(0.1, 1.0)), 400))
        occ = {j: [i] for i in range(1, k + 1) for j in range(1, k + 1)
               if i < j and rng.random() < 0.1}
        for o in objects:
            try:
                out = generate_instructions(objects, o.instance, occ, rng)
            except FreeGraspError:
                continue
            made += 1
            assert len(out) == 3
            for ins in out:
                assert refers_to(ins, objects, occ) == [o.instance], ins
    assert made > 100


def test_fast_enough() -> None:
    objects, occ, _a, _b = _under_scene()
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(200):
        generate_instructions(objects, 1, occ, rng)
    per_call = (time.perf_counter() - t0) / 200
    assert per_call < 0.01, f"{per_call * 1e3:.2f} ms per call"
