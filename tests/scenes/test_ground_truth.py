"""Occlusion graph rules on hand-made fraction matrices, and the real MetaGraspNet fixtures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from scenes.ground_truth import (
    Difficulty,
    OcclusionGraph,
    is_ambiguous,
    occlusion_fractions,
    support_graph,
)
from scenes.metagraspnet import read_order

FIXTURES = Path(__file__).resolve().parents[1] / "data" / "metagraspnet_v2" / "scene1557"


def test_fractions_from_layers_brute_force(rng: np.random.Generator) -> None:
    layers = np.where(rng.random((4, 30, 40)) < 0.5, rng.uniform(0.3, 0.6, (4, 30, 40)), np.inf)
    F = occlusion_fractions(layers.astype(np.float32))
    for a in range(4):
        for b in range(4):
            cover = np.isfinite(layers[b])
            expect = 0.0 if a == b else np.mean(layers[a][cover] < layers[b][cover])
            assert F[a, b] == pytest.approx(expect)


def test_pruning_below_one_percent() -> None:
    F = np.array([[0, 0.009, 0.5], [0, 0, 0], [0, 0.01, 0]])
    g = OcclusionGraph.from_fractions([1, 2, 3], F)
    assert [(a, b) for a, b, _ in g.edges()] == [(1, 3), (3, 2)]


def test_two_cycle_keeps_the_stronger_direction() -> None:
    F = np.array([[0, 0.3], [0.05, 0]])  # 1 hides 30 % of 2, 2 hides 5 % of 1
    g = OcclusionGraph.from_fractions([1, 2], F)
    assert [(a, b) for a, b, _ in g.edges()] == [(1, 2)]
    assert g.difficulty(2) is Difficulty.MEDIUM and g.is_free(1)


def test_three_cycle_loses_its_weakest_edge() -> None:
    F = np.zeros((3, 3))
    F[0, 1], F[1, 2], F[2, 0] = 0.4, 0.2, 0.1  # 1 -> 2 -> 3 -> 1
    g = OcclusionGraph.from_fractions([1, 2, 3], F)
    assert [(a, b) for a, b, _ in g.edges()] == [(1, 2), (2, 3)]
    assert g.difficulty(3) is Difficulty.HARD and g.first_picks(3) == [1]


def test_equal_cycle_tie_is_deterministic() -> None:
    F = np.array([[0, 0.2], [0.2, 0]])
    g = OcclusionGraph.from_fractions([1, 2], F)
    assert [(a, b) for a, b, _ in g.edges()] == [(1, 2)]  # removes (2, 1): the larger pair


def test_first_picks_are_all_free_ancestors() -> None:
    # 5 -> 3 -> 1 and 4 -> 1, 4 -> 2; target 1 needs 5, 3 and 4 removed
    g = OcclusionGraph.from_edges([1, 2, 3, 4, 5], [(5, 3), (3, 1), (4, 1), (4, 2)])
    assert g.first_picks(1) == [4, 5]
    assert g.blockers(1) == [3, 4, 5]
    seq = g.grasp_sequence(1)
    assert seq[-1] == 1 and sorted(seq[:-1]) == [3, 4, 5] and seq.index(5) < seq.index(3)
    assert g.difficulty(1) is Difficulty.HARD and g.difficulty(2) is Difficulty.MEDIUM


def test_ambiguity_and_support() -> None:
    names = {1: "banana", 2: "banana", 3: "mug"}
    assert is_ambiguous(names, 1) and not is_ambiguous(names, 3)
    s = support_graph([(1, 0, 1.0), (2, 1, 0.9), (3, 2, 0.2), (0, 3, 1.0)])
    assert sorted(s.edges) == [(1, 0), (2, 1)]  # sideways touch and scenery-on-top dropped


@pytest.mark.parametrize("view", ["0", "11"])
def test_real_metagraspnet_order_files(view: str) -> None:
    graph, occlusion = read_order(FIXTURES, view)
    assert graph.ids == list(range(1, 11))
    assert occlusion is not None and set(occlusion) == set(range(1, 11))
    # hand-read from the files: who occludes whom
    expected = {(1, 3), (1, 5), (3, 2), (3, 6), (3, 8), (3, 9), (4, 2), (4, 5), (4, 7), (5, 2), (10, 3)}
    if view == "0":
        expected |= {(1, 10)}
    assert {(a, b) for a, b, _ in graph.edges()} == expected
    free = [1, 4] if view == "0" else [1, 4, 10]
    assert graph.free_objects() == free
    depth = {"0": {1: 0, 4: 0, 10: 1, 7: 1, 5: 1, 3: 2, 2: 3, 6: 3, 8: 3, 9: 3},
             "11": {1: 0, 4: 0, 10: 0, 7: 1, 5: 1, 3: 1, 2: 2, 6: 2, 8: 2, 9: 2}}[view]
    for obj, d in depth.items():
        want = Difficulty.EASY if d == 0 else Difficulty.MEDIUM if d == 1 else Difficulty.HARD
        assert graph.difficulty(obj) is want, obj
    assert graph.first_picks(2) == [1, 4] if view == "0" else graph.first_picks(2) == [1, 4, 10]
