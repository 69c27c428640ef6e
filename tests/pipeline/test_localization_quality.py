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


@pytest.mark.slow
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


@pytest.mark.slow
def test_a_builds_stored_views_are_judged_with_their_truth(small_dataset, tmp_path) -> None:
    """On a dataset build the views come from its scenes/ folders, spread over its scene
    ids; each object's judgement is the one judge_view gives on that stored view, and a
    folder without scenes/ (the published FreeGraspData) is refused."""
    from pipeline.evaluation.localization import dataset_views
    from scenes.errors import DatasetError
    from scenes.freegraspdata import FreeGraspDataset

    root, _ = small_dataset
    ids = FreeGraspDataset(root).scene_ids
    views = list(dataset_views(root, 3))
    step = max(1, len(ids) // 3)
    assert [v.scene.seed for v in views] == [
        v.scene.seed for v in dataset_views(root, len(ids))][::step][:3]
    assert len(views) == min(3, len(ids))
    reports = localization_reports(("oracle",), n_scenes=3, dataset=root)
    judged = reports["oracle"].views
    assert len(judged) == len(views)
    for v, j in zip(views, judged, strict=True):
        want = {i for i in v.object_ids.tolist()
                if v.visible_fraction(i) >= 0.05 and (v.instances == i).sum() >= 60}
        assert {o.instance for o in j.objects} == want  # the stored truth, by the oracle's rule
        assert all(o.outcome == "one" for o in j.objects)  # oracle points: one mark each
    with pytest.raises(DatasetError, match="no scenes/ folder"):
        next(dataset_views(tmp_path, 1))
