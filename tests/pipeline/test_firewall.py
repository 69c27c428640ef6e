"""The truth firewall: only ``oracle`` backends see simulator truth. Every other backend
decides the same on an observation whose truth was removed, and the pipeline never hands
one the truth or the target instance."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from pipeline.backends import REGISTRY, BackendChoice, make
from pipeline.firewall import sees_truth
from pipeline.records import Decision, Mark
from pipeline.segment.watershed import watershed_regions
from pipeline.stages import ReasonContext
from pipeline.step import Pipeline
from scenes.views import Observation


@pytest.fixture(scope="module")
def obs() -> Observation:
    from scenes.generate import generate_scene
    from scenes.views import observe

    return Observation.from_view(observe(generate_scene(11, n_objects=12)))


def test_every_registered_backend_is_classified() -> None:
    oracles = {(s, n) for s, opts in REGISTRY.items() for n in opts if n.startswith("oracle")}
    assert ("localizer", "oracle") in oracles and ("localizer", "oracle-labelled") in oracles
    for stage, opts in REGISTRY.items():
        for name in opts:
            backend = make(stage, name)
            assert sees_truth(backend) == name.startswith("oracle"), (stage, name)


@pytest.mark.slow
def test_non_oracle_backends_give_the_same_answer_without_truth(obs: Observation) -> None:
    blind = obs.without_truth()
    assert blind.truth is None and obs.truth is not None
    marks = make("localizer", "oracle").locate(obs)  # points only, the default
    assert marks and all(m.label == "" for m in marks)
    depth = make("localizer", "depth")
    assert depth.locate(obs) == depth.locate(blind)
    regions = watershed_regions(blind, marks)
    rec = make("recognizer", "learned")
    with_truth, without = rec.recognize(obs, marks, regions), rec.recognize(blind, marks, regions)
    assert with_truth == without
    from pipeline.marks import draw_marks

    marked = draw_marks(obs.rgb, marks)
    for reasoner, text in itertools.product(
            [*(make("reasoner", n) for n in ("geometric", "thinkgrasp-style", "random-free")),
             make("reasoner", "geometric", occlusion={"estimator": "learned"})],
            ("the mug", "the thing on the left", "the red object at the top")):
        ctx = ReasonContext(regions=regions, recognitions=with_truth)
        a = reasoner.decide(obs, marked, marks, text, ctx)
        b = reasoner.decide(blind, marked, marks, text, ctx)
        assert (a.mark_id, a.status, a.rationale, a.target_id) == \
            (b.mark_id, b.status, b.rationale, b.target_id)
    d = Decision(marks[0].id, "", True, "test", target_id=marks[0].id)
    seg = make("segmenter", "watershed")
    m1, m2 = seg.segment(obs, d, marks), seg.segment(blind, d, marks)
    assert np.array_equal(m1.mask, m2.mask)
    grasper = make("grasper", "antipodal")
    g1, g2 = grasper.estimate(obs, m1), grasper.estimate(blind, m2)
    assert len(g1) == len(g2) and all(np.allclose(a.T_world_grasp, b.T_world_grasp)
                                      for a, b in zip(g1, g2))


@dataclass
class Spy:
    """A stage that records what it was handed."""

    name: str
    saw: list[tuple[bool, bool]] = field(default_factory=list)

    def _seen(self, obs: Observation, context: Any = None) -> None:
        target = bool(context is not None and context.target_instance is not None)
        self.saw.append((obs.truth is not None, target))

    def locate(self, obs: Observation) -> list[Mark]:
        self._seen(obs)
        from pipeline.localize import OracleLocalizer

        return OracleLocalizer().locate(obs) if obs.truth is not None else \
            [Mark(1, (320.0, 240.0))]

    def recognize(self, obs: Observation, marks: Any, regions: Any) -> dict:
        self._seen(obs)
        return {}

    def decide(self, obs: Observation, marked: Any, marks: Any, instruction: str,
               context: ReasonContext) -> Decision:
        self._seen(obs, context)
        return Decision(marks[0].id, "thing", True, "spy", target_id=marks[0].id)

    def segment(self, obs: Observation, decision: Decision, marks: Any):
        from pipeline.records import Mask

        self._seen(obs)
        return Mask(np.zeros(obs.depth.shape, bool), decision.mark_id)

    def estimate(self, obs: Observation, mask: Any) -> list:
        self._seen(obs)
        return []


@pytest.mark.parametrize("prefix", ["", "oracle-"])
def test_the_pipeline_hands_truth_only_to_oracle_backends(obs: Observation, prefix: str) -> None:
    spies = [Spy(prefix + n) for n in ("loc", "reason", "seg", "grasp", "recognize")]
    loc, rea, seg, gra, rec = spies
    p = Pipeline(loc, rea, seg, gra, rec)
    p.propose(obs, "anything", ReasonContext(target_instance=3))
    seen = {s.name: s.saw for s in spies}
    sees = bool(prefix)
    for s in (loc, seg, rec):
        assert s.saw == [(sees, False)], seen
    assert rea.saw == [(sees, sees)], seen  # the target instance too, for oracles only
    assert gra.saw == [] or gra.saw == [(sees, False)]  # an empty mask gets no grasps


def test_the_default_choice_is_truth_free() -> None:
    c = BackendChoice()
    assert (c.localizer, c.recognizer, c.reasoner, c.segmenter) == \
        ("oracle", "learned", "geometric", "watershed")
    assert "no truth" in c.labels
    assert "truth" in BackendChoice(localizer="oracle-labelled").labels
