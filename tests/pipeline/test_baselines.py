"""The baselines and the true-graph ablation on a hand-built scene with a known answer: a
toy block lies on the rubik's cube asked for, a banana and a mug are free. ``geometric``
and ``oracle-graph`` remove the block, ``thinkgrasp-style`` goes for the cube anyway,
``random-free`` draws among the free objects, repeatably."""

from __future__ import annotations

import pytest
from scene_builders import box_scene

from pipeline.backends import BackendChoice
from pipeline.stages import ReasonContext
from scenes.errors import FreeGraspError
from scenes.views import Observation, observe

CUBE, BLOCK, BANANA, MUG = 1, 2, 3, 4


@pytest.fixture(scope="module")
def obs() -> Observation:
    scene = box_scene([("rubik's cube", 0.06, (0.5, 0.0, 0.04)),
                       ("toy block", 0.06, (0.52, 0.02, 0.103)),
                       ("banana", 0.18, (0.40, -0.1, 0.04)),
                       ("mug", 0.09, (0.58, 0.1, 0.05))], seed=3)
    o = Observation.from_view(observe(scene))
    assert [e[:2] for e in o.truth.graph.edges()] == [(BLOCK, CUBE)]  # the scene is as meant
    return o


def decide(obs: Observation, reasoner: str, **options: object):
    choice = BackendChoice(localizer="oracle-labelled", reasoner=reasoner, recognizer="none",
                           options={"reasoner": options} if options else {})
    p = choice.build()
    # the marks are numbered like the instances (the localizer's order)
    return p.propose(obs, "the rubik's cube", ReasonContext(target_instance=CUBE))


@pytest.mark.parametrize("reasoner, pick, is_target", [
    ("geometric", BLOCK, False), ("oracle-graph", BLOCK, False), ("oracle", BLOCK, False),
    ("thinkgrasp-style", CUBE, True)])
@pytest.mark.slow
def test_each_rule_s_choice_on_a_buried_target(obs, reasoner, pick, is_target) -> None:
    d = decide(obs, reasoner).decision
    assert (d.status, d.mark_id, d.is_target) == ("ok", pick, is_target), d.rationale
    if reasoner == "thinkgrasp-style":
        assert "no obstruction reasoning; under [2]" in d.rationale


@pytest.mark.slow
def test_random_free_draws_free_objects_repeatably(obs) -> None:
    picks = [decide(obs, "random-free", seed=s).decision.mark_id for s in range(12)]
    assert set(picks) <= {BLOCK, BANANA, MUG} and len(set(picks)) >= 2
    assert picks == [decide(obs, "random-free", seed=s).decision.mark_id for s in range(12)]
    with pytest.raises(FreeGraspError, match="seed must be an integer >= 0"):
        decide(obs, "random-free", seed=-1)


def test_oracle_graph_needs_truth(obs) -> None:
    from pipeline.backends import make
    from pipeline.marks import draw_marks

    reasoner = make("reasoner", "oracle-graph")
    marks = make("localizer", "oracle-labelled").locate(obs)
    blind = obs.without_truth()
    with pytest.raises(FreeGraspError, match="needs simulator truth"):
        reasoner.decide(blind, draw_marks(blind.rgb, marks), marks, "the rubik's cube",
                        ReasonContext())


def test_the_occlusion_variants_change_only_the_estimator_setting() -> None:
    from pipeline.backends import BackendChoice
    from pipeline.evaluation.suite import variant_choice
    from scenes.errors import FreeGraspError

    base = BackendChoice(options={"reasoner": {"occlusion": {"gap": 0.006}, "max_chars": 300}})
    learned = variant_choice(base, "learned-occlusion")
    assert learned.options["reasoner"] == {"occlusion": {"gap": 0.006, "estimator": "learned"},
                                           "max_chars": 300}
    assert base.options["reasoner"]["occlusion"] == {"gap": 0.006}  # the base is untouched
    assert variant_choice(BackendChoice(), "rules-occlusion").options == {
        "reasoner": {"occlusion": {"estimator": "rules"}}}
    reasoner = learned.make("reasoner")
    assert reasoner.config.occlusion.estimator == "learned" and reasoner.config.occlusion.gap == 0.006
    with pytest.raises(FreeGraspError, match="base reasoner is 'openai'"):
        variant_choice(BackendChoice(reasoner="openai"), "learned-occlusion")
