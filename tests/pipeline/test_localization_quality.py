"""Judging a localizer's marks against truth (``freegrasp bench localize``): on a generated
bin, marks made by hand from its true masks with one object marked twice, one folded into
a neighbour's region, one left out and one mark on the floor give exactly those outcomes;
the perception of the real localizers is judged on the same terms."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.evaluation.localization import judge_view, localization_reports
from pipeline.records import Mark, Recognition
from scenes.generate import generate_scene
from scenes.views import observe


@pytest.fixture(scope="module")
def view():
    return observe(generate_scene(21, n_objects=8))


def _pixel(mask: np.ndarray, k: int = 0) -> tuple[float, float]:
    ys, xs = np.nonzero(mask)
    order = np.lexsort((xs, ys))
    j = order[k * (len(order) - 1) // 4]
    return float(xs[j]), float(ys[j])


def test_hand_made_marks_get_the_outcomes_they_were_made_to_have(view) -> None:
    names = view.scene.class_names
    markable = [i for i in view.object_ids.tolist()
                if view.visible_fraction(i) >= 0.05 and (view.instances == i).sum() >= 60]
    assert len(markable) >= 5
    twice, folded, neighbour, left_out, misnamed = markable[:5]
    marks, regions, recs = [], {}, {}
    for inst in markable:
        if inst in (folded, left_out):
            continue
        m = view.instances == inst
        mid = len(marks) + 1
        marks.append(Mark(mid, _pixel(m, 2), ""))
        regions[mid] = m | (view.instances == folded) if inst == neighbour else m
        name = "rubber duck" if names[inst] != "rubber duck" else "apple"
        recs[mid] = Recognition(mid, ((name if inst == misnamed else names[inst], 0.9),),
                                (("red", 1.0),))
    m = view.instances == twice
    marks.append(Mark(len(marks) + 1, _pixel(m, 0), ""))
    floor = view.instances == 0
    marks.append(Mark(len(marks) + 1, _pixel(floor, 2), ""))
    j = judge_view(view, marks, regions, recs)
    outcome = {o.instance: o.outcome for o in j.objects}
    assert set(outcome) == set(markable)
    assert outcome[twice] == "split" and outcome[folded] == "merged"
    assert outcome[left_out] == "missed"
    assert all(outcome[i] == "one" for i in markable if i not in (twice, folded, left_out))
    assert j.spurious == 1 and j.marks == len(markable) - 2 + 2
    usable = {o.instance for o in j.objects if o.usable}
    assert usable == {i for i in markable if i not in (twice, folded, left_out, misnamed)}
    assert len(j.region_purity) == len(regions)  # the second mark and the floor have none
    assert min(j.region_purity) < 1.0 == max(j.region_purity)  # the neighbour's region


def test_the_real_localizers_are_judged_on_shared_scenes() -> None:
    reports = localization_reports(("depth", "oracle"), n_scenes=2, seed=9000, n_objects=10)
    depth, oracle = reports["depth"].summary(), reports["oracle"].summary()
    assert depth["objects"] == oracle["objects"] > 0  # the same bins and the same rule
    assert oracle["one"] == 1.0 and oracle["spurious_marks"] == 0  # it marks by that rule
    for s in (depth, oracle):
        assert abs(sum(s[k] for k in ("one", "split", "merged", "missed")) - 1.0) < 1e-9
        assert 0.0 <= s["usable"] <= s["one"]
    md = reports["depth"].markdown()
    assert "| all |" in md and "least usable classes" in md
