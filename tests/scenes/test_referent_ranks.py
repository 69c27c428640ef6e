"""Extremes and ordinals of scenes.referents, shared by the generator and the reasoner."""

from __future__ import annotations

import pytest

from scenes.referents import at_rank, furthest_towards, ranked_towards

POS = {1: (0.10, 0.9), 2: (0.12, 0.1), 3: (0.50, 0.5), 4: (0.93, 0.4)}


def _pos(i: int) -> tuple[float, float]:
    return POS[i]


@pytest.mark.parametrize(("direction", "margin", "expected"), [
    ("left", 0.05, [1, 2]),  # 2 is 0.02 behind 1: not clearly apart
    ("left", 0.01, [1]),
    ("right", 0.05, [4]),
    ("top", 0.05, [2]),
    ("bottom", 0.05, [1]),
])
def test_the_furthest_and_those_not_clearly_behind_it(direction: str, margin: float,
                                                      expected: list[int]) -> None:
    assert furthest_towards([4, 3, 2, 1], _pos, direction, margin) == sorted(
        expected, key=[4, 3, 2, 1].index)


def test_ranks_count_from_a_direction_with_ties_for_close_neighbours() -> None:
    ranked = ranked_towards([3, 4, 1, 2], _pos, "left", lambda i: i)
    assert ranked == [1, 2, 3, 4]
    assert at_rank(ranked, _pos, 3, "left", 0.05) == [3]
    assert at_rank(ranked, _pos, 2, "left", 0.05) == [1, 2]  # 0.02 apart: tied
    assert at_rank(ranked, _pos, 2, "left", 0.01) == [2]
    assert at_rank(ranked, _pos, 5, "left", 0.05) == [] == at_rank(ranked, _pos, 0, "left", 0.05)
    assert ranked_towards([3, 4, 1, 2], _pos, "bottom", lambda i: i)[0] == 1
