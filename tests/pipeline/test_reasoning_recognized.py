"""The geometric reasoner on unlabelled marks named by a recognizer: it grounds by the
recognizer's classes (so a wrong recognition misleads it: it reads no truth), says when it
is not sure what a mark is, and breaks ties by the recognizer's probabilities. The
recognitions are written by hand here, so the test does not depend on the trained model."""

from __future__ import annotations

import json

import pytest
from test_reasoning_scenes import Case, Put, case

from pipeline.reasoning import GeometricReasoner
from pipeline.reasoning.geometric import GeometricConfig
from pipeline.reasoning.grounding import GroundingConfig
from pipeline.records import Recognition
from pipeline.stages import ReasonContext


@pytest.fixture(scope="module")
def reasoner() -> GeometricReasoner:
    r = GeometricReasoner()
    r.warm_up()
    return r


@pytest.fixture(scope="module")
def scene() -> Case:
    return case([Put("mug", (0.0, 0.09), "blue"), Put("rubik's cube", (0.0, -0.09)),
                 Put("banana", (0.09, 0.0)), Put("sponge", (-0.09, 0.0))], labels=False)


def sure(c: Case, inst: int, cls: str, p: float = 0.95) -> Recognition:
    return Recognition(c.mark_of[inst], ((cls, p), ("cup", round(1 - p, 3))), (("blue", 0.9),))


def recognitions(c: Case, names: dict[int, str]) -> dict[int, Recognition]:
    return {c.mark_of[i]: sure(c, i, n) for i, n in names.items()}


TRUE = {1: "mug", 2: "rubik's cube", 3: "banana", 4: "sponge"}


def run(r: GeometricReasoner, c: Case, text: str, recs: dict[int, Recognition]):
    ctx = ReasonContext(regions=c.regions, recognitions=recs)
    return r.decide(c.obs.without_truth(), c.obs.rgb, c.marks, text, ctx)


def test_recognised_classes_ground_the_noun(reasoner, scene: Case) -> None:
    for inst, text in ((1, "the mug"), (2, "the rubik's cube"), (3, "the yellow fruit"),
                       (4, "grab the sponge")):
        d = run(reasoner, scene, text, recognitions(scene, TRUE))
        assert d.ok and d.target_id == scene.mark_of[inst], (text, d.rationale)


def test_a_wrong_recognition_misleads_it(reasoner, scene: Case) -> None:
    swapped = recognitions(scene, {**TRUE, 1: "sponge", 4: "mug"})
    d = run(reasoner, scene, "the mug", swapped)
    assert d.ok and d.target_id == scene.mark_of[4]


def test_a_mark_it_cannot_tell_is_reported(reasoner, scene: Case) -> None:
    recs = recognitions(scene, TRUE)
    recs[scene.mark_of[2]] = Recognition(scene.mark_of[2], (), (), known=False,
                                         reason="unlike any object it was trained on")
    d = run(reasoner, scene, "the mug", recs)
    assert d.ok and d.target_id == scene.mark_of[1]
    assert f"not sure what mark {scene.mark_of[2]} is (unlike any object" in d.rationale
    # nothing is surely a Rubik's cube: the mark it cannot name is the only candidate
    d = run(reasoner, scene, "the rubik's cube", recs)
    assert d.ok and d.target_id == scene.mark_of[2]
    assert "no mark is surely a rubik's cube" in d.rationale


def test_an_absent_object_is_not_found_when_every_mark_is_named(reasoner, scene: Case) -> None:
    d = run(reasoner, scene, "the tennis ball", recognitions(scene, TRUE))
    assert not d.ok and d.status == "not_found" and "no tennis ball in the bin" in d.rationale


def test_an_unsure_guess_still_counts_and_is_named_with_a_question_mark(reasoner, scene) -> None:
    recs = recognitions(scene, TRUE)
    m = scene.mark_of[1]
    recs[m] = Recognition(m, (("mug", 0.42), ("cup", 0.38), ("bowl", 0.1)), (("blue", 0.8),))
    d = run(reasoner, scene, "the mug", recs)
    assert d.ok and d.target_id == m
    assert '"recognized": "mug 0.42, cup 0.38; blue 0.80"' in d.raw


def test_the_recognizer_breaks_a_tie(reasoner) -> None:
    two = case([Put("mug", (0.0, 0.09), "blue"), Put("mug", (0.0, -0.09), "blue"),
                Put("banana", (0.09, 0.0))], labels=False)
    a, b = two.mark_of[1], two.mark_of[2]
    recs = {a: Recognition(a, (("mug", 0.9), ("cup", 0.1)), (("blue", 0.9),)),
            b: Recognition(b, (("cup", 0.7), ("mug", 0.3)), (("blue", 0.9),)),
            two.mark_of[3]: Recognition(two.mark_of[3], (("banana", 0.99),), (("yellow", 0.9),))}
    d = run(reasoner, two, "the mug", recs)
    assert d.ok and d.target_id == a and "likeliest by the recognizer" in d.rationale
    recs[b] = Recognition(b, (("mug", 0.85), ("cup", 0.15)), (("blue", 0.9),))
    assert run(reasoner, two, "the mug", recs).status == "ambiguous"


def test_a_colour_that_fits_better_elsewhere_does_not_empty_the_region(reasoner) -> None:
    """"The orange thing at the bottom" when the bin's most orange thing is at the top and the
    sponge at the bottom fits orange under 0.6 of it (the recognizer reads the sponge as
    yellow): the colour cut against the whole bin leaves nothing at the bottom, so the region
    is searched for the most orange thing there, and the rationale says why."""
    c = case([Put("orange", (0.1, 0.0)), Put("sponge", (-0.1, 0.05), "orange"),
              Put("mug", (-0.1, -0.08), "white")], labels=False)
    fruit, sponge, mug = (c.mark_of[i] for i in (1, 2, 3))
    recs = {fruit: Recognition(fruit, (("orange", 0.99),), (("orange", 0.99),)),
            sponge: Recognition(sponge, (("sponge", 0.99),), (("yellow", 0.99),)),
            mug: Recognition(mug, (("mug", 0.99),), (("white", 0.99),))}
    d = run(reasoner, c, "the orange thing at the bottom", recs)
    assert d.ok and d.target_id == sponge, d.rationale
    fit = json.loads(d.raw)["grounding"]["scores"]
    assert 0.15 <= fit[str(sponge)]["colour"] < 0.6 * fit[str(fruit)]["colour"]  # the case
    assert f"nothing in the bottom is as orange as {fruit} (orange)" in d.rationale
    # where the region holds something as orange as the best, the cut is the bin's, as before
    d = run(reasoner, c, "the orange thing at the top", recs)
    assert d.ok and d.target_id == fruit and "is as orange as" not in d.rationale
    # the relaxation asks the colour's least fit (min_colour) of what it keeps there
    strict = GeometricReasoner(GeometricConfig(grounding=GroundingConfig(min_colour=0.9)),
                               matcher=reasoner.matcher)
    d = run(strict, c, "the orange thing at the bottom", recs)
    assert d.status == "not_found" and "in the bottom" in d.rationale
