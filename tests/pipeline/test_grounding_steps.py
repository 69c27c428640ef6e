"""Each grounding step on a hand-built case whose answer it decides: with every step the
intended mark is found; with that one step left out, it is not."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import networkx as nx
import pytest

from pipeline.reasoning.embedding import CatalogMatcher
from pipeline.reasoning.grounding import STEP_NAMES, STEPS, Grounder, MarkFacts
from pipeline.reasoning.parse import parse_instruction
from pipeline.records import Recognition
from scenes.errors import FreeGraspError


def mark(i: int, label: str, pos: tuple[float, float], area: int = 2000,
         colours: dict[str, float] | None = None,
         recognition: Recognition | None = None) -> MarkFacts:
    """A mark at ``pos`` (bin-normalised x right, y down) labelled ``label`` (a catalog
    class; "" for an unlabelled mark the ``recognition`` names)."""
    uv = (100 + 400 * pos[0], 60 + 300 * pos[1])
    return MarkFacts(i, uv, label, label or None, 1.0 if label else 0.0, uv, pos, area,
                     dict(colours or {}), recognition=recognition)


@dataclass
class Case:
    marks: list[MarkFacts]
    instruction: str
    expected: list[int]
    on: list[tuple[int, int]] = field(default_factory=list)  # (a, b): a lies on b
    same_object: Callable | None = None
    parsed: Callable = lambda ref: True  # what the parse must give for the case to hold


def _rec(i: int, *classes: tuple[str, float]) -> Recognition:
    return Recognition(i, tuple(classes), (("white", 0.9),))


CASES: dict[str, Case] = {
    "noun": Case([mark(1, "mug", (0.3, 0.5)), mark(2, "banana", (0.7, 0.5))], "the mug", [1],
                 parsed=lambda r: r.noun == "mug"),
    "colour": Case([mark(1, "mug", (0.3, 0.5), colours={"red": 0.9}),
                    mark(2, "mug", (0.7, 0.5), colours={"blue": 0.9})], "the red mug", [1],
                   parsed=lambda r: r.colour == "red"),
    "region": Case([mark(1, "mug", (0.15, 0.15)), mark(2, "mug", (0.85, 0.85))],
                   "the mug in the top left corner", [1], parsed=lambda r: r.region == "top_left"),
    "relation": Case([mark(1, "mug", (0.3, 0.3)), mark(2, "mug", (0.8, 0.8)),
                      mark(3, "banana", (0.32, 0.32))], "the mug under the banana", [1],
                     on=[(3, 1)], parsed=lambda r: r.relation == "under"),
    "extreme": Case([mark(1, "mug", (0.2, 0.5)), mark(2, "mug", (0.5, 0.5)),
                     mark(3, "mug", (0.8, 0.5))], "the leftmost mug", [1],
                    parsed=lambda r: r.extreme == "left"),
    "ordinal": Case([mark(1, "mug", (0.2, 0.5)), mark(2, "mug", (0.5, 0.5)),
                     mark(3, "mug", (0.8, 0.5))], "the second mug from the left", [2],
                    parsed=lambda r: r.ordinal == 2 and r.ordinal_from == "left"),
    "size": Case([mark(1, "mug", (0.3, 0.5), area=6000), mark(2, "mug", (0.7, 0.5), area=1500)],
                 "the big mug", [1], parsed=lambda r: r.size == "large"),
    # both red enough to pass the colour cut (0.6 of the best), one clearly redder
    "colour tie": Case([mark(1, "mug", (0.3, 0.5), colours={"red": 0.9}),
                        mark(2, "mug", (0.7, 0.5), colours={"red": 0.6, "blue": 0.4})],
                       "the red mug", [1], parsed=lambda r: r.colour == "red"),
    # both fit "mug" fully (p >= recognized_full), one far likelier to be one
    "recognizer tie": Case([mark(1, "", (0.3, 0.5), recognition=_rec(1, ("mug", 0.9),
                                                                       ("banana", 0.1))),
                            mark(2, "", (0.7, 0.5), recognition=_rec(2, ("banana", 0.6),
                                                                       ("mug", 0.4)))],
                           "the mug", [1]),
    # one hammer the localizer left in two marks: the larger part stands for it
    "parts of one": Case([mark(1, "hammer", (0.3, 0.5), area=3000),
                          mark(2, "hammer", (0.4, 0.5), area=1200)], "the hammer", [1],
                         same_object=lambda ids, name: name == "hammer"),
}


@pytest.fixture(scope="module")
def matcher() -> CatalogMatcher:
    return CatalogMatcher()


def _ground(case: Case, matcher: CatalogMatcher, steps=STEP_NAMES):  # type: ignore[no-untyped-def]
    graph = nx.DiGraph()
    graph.add_nodes_from(m.id for m in case.marks)
    for a, b in case.on:
        graph.add_edge(a, b, strength=1.0)
    facts = [MarkFacts(**{**m.__dict__, "colours": dict(m.colours)}) for m in case.marks]
    g = Grounder(facts, graph, matcher, same_object=case.same_object, steps=steps)
    ref = parse_instruction(case.instruction)
    assert not ref.problem and case.parsed(ref), ref
    return g.resolve(ref)


def test_every_step_has_a_case() -> None:
    assert tuple(CASES) == STEP_NAMES == tuple(STEPS)


@pytest.mark.parametrize("step", STEP_NAMES)
def test_the_step_decides_its_case(step: str, matcher: CatalogMatcher) -> None:
    case = CASES[step]
    res = _ground(case, matcher)
    assert res.status == "ok" and res.ids == case.expected, res.to_json()
    without = _ground(case, matcher, [s for s in STEP_NAMES if s != step])
    assert not (without.status == "ok" and without.ids == case.expected), without.to_json()


def test_a_step_that_leaves_nothing_says_why(matcher: CatalogMatcher) -> None:
    case = Case([mark(1, "mug", (0.3, 0.5), colours={"blue": 0.9})], "the red mug", [])
    res = _ground(case, matcher)
    assert res.status == "not_found" and res.ids == [] and "nothing red" in res.reason


def test_unknown_steps_are_refused(matcher: CatalogMatcher) -> None:
    with pytest.raises(FreeGraspError, match="unknown grounding steps"):
        Grounder([], nx.DiGraph(), matcher, steps=["noun", "smell"])
