"""``bench occlusion``: estimated occlusion edges judged against the hidden fractions."""

from __future__ import annotations

from types import SimpleNamespace

import networkx as nx
import numpy as np
import pytest

from pipeline.evaluation.occlusion import OcclusionReport, judge_graph, occlusion_reports


def _view() -> SimpleNamespace:
    """Three objects: 1 hides 40 % of 2 and nothing of 3, 2 hides 3 % of 3, 3 hides 10 % of 1."""
    F = np.zeros((3, 3))
    F[0, 1], F[1, 2], F[2, 0] = 0.4, 0.03, 0.1
    objects = [SimpleNamespace(instance=i, class_name=n)
               for i, n in ((1, "book"), (2, "mug"), (3, "pen"))]
    return SimpleNamespace(object_ids=np.array([1, 2, 3]), fractions=F,
                           scene=SimpleNamespace(seed=5, objects=objects))


def test_edges_are_judged_by_the_fraction_they_hide() -> None:
    g = nx.DiGraph([(11, 12), (11, 13), (12, 13), (14, 11), (11, 15)])
    owner = {11: 1, 12: 2, 13: 3, 14: 0, 15: 1}  # 14 on no object, 15 a second mark on 1
    report = OcclusionReport("rules")
    judge_graph(_view(), g, owner, report)
    s = report.summary()
    # estimated: 1->2 (right), 1->3 (wrong: hides nothing), 2->3 (right, 3 %); 14->11 and
    # 11->15 map to no pair of objects
    assert (s["estimated"], s["right"]) == (5, 2) and s["precision"] == pytest.approx(0.4)
    # true edges of 5 % or more: 1->2 found, 3->1 missed
    assert (s["true"], s["found"]) == (2, 1) and s["recall"] == pytest.approx(0.5)
    assert s["f1"] == pytest.approx(2 * 0.4 * 0.5 / 0.9)
    assert s["by_fraction"] == {">= 20 %": {"true": 1, "found": 1},
                                "5-20 %": {"true": 1, "found": 0},
                                "< 5 %": {"true": 1, "found": 1}}
    assert sorted(s["worst_pairs"]) == [["book on pen", 1], ["pen on book", 1]]


@pytest.mark.slow
def test_a_generated_bin_is_judged_on_perceived_regions_and_on_true_masks() -> None:
    reports = occlusion_reports(n_scenes=1, seed=4242, n_objects=12)
    assert set(reports) == {"rules", "rules on true masks", "learned", "learned on true masks"}
    for name in ("rules", "learned"):
        perceived, true = (reports[k].summary() for k in (name, f"{name} on true masks"))
        assert perceived["views"] == true["views"] == 1 and true["true"] == perceived["true"] > 0
        # each estimator on the true masks finds at least as much as on the perceived regions
        assert true["found"] >= perceived["found"] and true["precision"] >= 0.9, name
    with pytest.raises(ValueError, match="unknown occlusion estimator"):
        occlusion_reports(n_scenes=1, seed=4242, n_objects=4, estimators=("rules", "vlm"))


def test_the_worst_pairs_picture_counts_missed_and_false_edges_per_estimator() -> None:
    import cv2

    from pipeline.evaluation.occlusion import EdgeJudgement, worst_pairs_png

    def judged(name: str, rows: list[tuple[str, str, float, bool]]) -> OcclusionReport:
        r = OcclusionReport(name)
        r.pairs = [EdgeJudgement(1, k, k + 1, (a, b), f, found)
                   for k, (a, b, f, found) in enumerate(rows)]
        return r

    rules = judged("rules", [("spoon", "pliers", 0.3, False), ("spoon", "pliers", 0.1, False),
                             ("mug", "book", 0.0, True), ("mug", "book", 0.02, False)])
    learned = judged("learned", [("spoon", "pliers", 0.3, True), ("mug", "book", 0.0, True),
                                 ("pen", "cup", 0.5, False)])
    missed, false = rules.errors()
    # a true edge under 5 % that was not found is no error: recall does not count it
    assert missed == {("spoon", "pliers"): 2} and false == {("mug", "book"): 1}
    assert learned.errors() == ({("pen", "cup"): 1}, {("mug", "book"): 1})
    png = worst_pairs_png([rules, learned], k=2)
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.shape[0] > 100 and img.shape[1] > 200
    # the two worst pairs: mug on book (2 false), spoon on pliers (2 missed); pen on cup out
    two = worst_pairs_png([rules, learned], k=2)
    three = worst_pairs_png([rules, learned], k=3)
    assert two == png and cv2.imdecode(np.frombuffer(three, np.uint8),
                                       cv2.IMREAD_COLOR).shape[1] > img.shape[1]
