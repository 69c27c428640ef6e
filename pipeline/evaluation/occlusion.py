"""How well the occlusion graph is estimated, against simulator truth (``freegrasp bench
occlusion``).

The reasoner's chain ("the juice box is under the screwdriver: remove it first") is only as
good as its graph of what lies on what. This module runs the pipeline's own perception on
generated bins or on a dataset build's stored views (marks, watershed regions, behind the
truth firewall), estimates the graph over the marks, maps each mark to the object under its
point, and judges the edges against the simulator's pairwise hidden fractions
(:func:`scenes.ground_truth.occlusion_fractions`: ``F[a, b]``, the part of b's silhouette
that a hides).

* an estimated edge a -> b is **right** when a hides some of b (``F[a, b] > 0``); an edge
  between marks on the same object, or from a mark on no object, is wrong;
* **recall** is over the true edges hiding at least ``min_fraction`` (5 %) of an object, and
  by band of hidden fraction;
* each estimator is also run on the objects' true masks in place of the perceived regions
  (``... on true masks``): what the estimate loses to the regions rather than to the rule.

Truth is read only to judge, after perception ran.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np

from pipeline.backends import BackendChoice
from pipeline.records import Mark
from scenes.views import SceneView

FRACTION_BANDS = ((0.2, 1.01, ">= 20 %"), (0.05, 0.2, "5-20 %"), (0.0, 0.05, "< 5 %"))
"""Bands of the hidden fraction ``F[a, b]`` that recall is reported by."""

MIN_FRACTION = 0.05
"""True edges hiding at least this much of an object are the ones recall counts."""


@dataclass(frozen=True)
class EdgeJudgement:
    """One ordered object pair of a view that is a true edge, an estimated one, or both:
    ``fraction`` F[a, b] (0 when a hides nothing of b), ``found`` whether it was estimated,
    and the two classes (occluder, occluded)."""

    scene_seed: int
    a: int
    b: int
    classes: tuple[str, str]
    fraction: float
    found: bool


@dataclass
class OcclusionReport:
    """Every judged pair of every view for one estimator, plus the estimated edges that
    map to no pair of objects (``unmapped``) and seconds per view."""

    estimator: str
    pairs: list[EdgeJudgement] = field(default_factory=list)
    unmapped: int = 0
    seconds: list[float] = field(default_factory=list)
    min_fraction: float = MIN_FRACTION

    def summary(self, worst: int = 5) -> dict[str, Any]:
        found = [p for p in self.pairs if p.found]
        right = sum(p.fraction > 0 for p in found)
        n_est = len(found) + self.unmapped
        due = [p for p in self.pairs if p.fraction >= self.min_fraction]
        hit = sum(p.found for p in due)
        precision = right / n_est if n_est else 1.0
        recall = hit / len(due) if due else 1.0
        bands = {}
        for lo, hi, name in FRACTION_BANDS:
            band = [p for p in self.pairs if lo <= p.fraction < hi and p.fraction > 0]
            bands[name] = {"true": len(band), "found": sum(p.found for p in band)}
        missed, false = self.errors()
        misses = missed + false
        return {
            "estimator": self.estimator, "views": len(self.seconds),
            "estimated": n_est, "right": right, "true": len(due), "found": hit,
            "precision": precision, "recall": recall,
            "f1": 2 * precision * recall / (precision + recall) if precision + recall else 0.0,
            "by_fraction": bands,
            "worst_pairs": [[f"{a} on {b}", n] for (a, b), n in misses.most_common(worst)],
            "seconds_per_view": float(np.median(self.seconds)) if self.seconds else 0.0,
        }


    def errors(self) -> tuple[Counter[tuple[str, str]], Counter[tuple[str, str]]]:
        """Per (occluder, occluded) class pair: the true edges hiding at least
        ``min_fraction`` that were not found, and the found edges that hide nothing."""
        missed: Counter[tuple[str, str]] = Counter()
        false: Counter[tuple[str, str]] = Counter()
        for p in self.pairs:
            if p.fraction >= self.min_fraction and not p.found:
                missed[p.classes] += 1
            elif p.found and p.fraction == 0:
                false[p.classes] += 1
        return missed, false


def worst_pairs_png(reports: Sequence[OcclusionReport], k: int = 8) -> bytes:
    """A bar chart of the ``k`` class pairs with the most errors over ``reports`` (each
    estimator's missed and false edges side by side), as PNG bytes."""
    from pipeline.evaluation.chart import bar_chart_png

    counts = [r.errors() for r in reports]
    total: Counter[tuple[str, str]] = Counter()
    for missed, false in counts:
        total.update(missed)
        total.update(false)
    worst = [pair for pair, _ in sorted(total.items(), key=lambda kv: (-kv[1], kv[0]))[:k]]
    series = []
    for r, (missed, false) in zip(reports, counts, strict=True):
        series.append((f"{r.estimator}: missed", [float(missed[p]) for p in worst]))
        series.append((f"{r.estimator}: false", [float(false[p]) for p in worst]))
    top = max((v for _, vals in series for v in vals), default=1.0)
    return bar_chart_png("occlusion edges most often wrong, by class pair (A on B)",
                         [f"{a}\non {b}" for a, b in worst], series, y_label="edges",
                         y_max=max(1.0, top), group_px=40 + 22 * len(series))


def judge_graph(view: SceneView, graph: nx.DiGraph, owner: Mapping[int, int],
                report: OcclusionReport) -> None:
    """Add the pairs of ``view`` to ``report``: the estimated ``graph`` over mark ids
    mapped to objects through ``owner`` (mark id -> instance, 0 for none), against the
    view's hidden fractions."""
    ids = [int(i) for i in view.object_ids.tolist()]
    index = {o: k for k, o in enumerate(ids)}
    F = view.fractions
    spec = {o.instance: o.class_name for o in view.scene.objects}
    estimated: set[tuple[int, int]] = set()
    for a, b in graph.edges:
        oa, ob = owner.get(int(a), 0), owner.get(int(b), 0)
        if oa and ob and oa != ob and oa in index and ob in index:
            estimated.add((oa, ob))
        else:
            report.unmapped += 1
    pairs = {(a, b) for a in ids for b in ids if a != b and F[index[a], index[b]] > 0}
    for a, b in sorted(pairs | estimated):
        report.pairs.append(EdgeJudgement(view.scene.seed, a, b, (spec[a], spec[b]),
                                          float(F[index[a], index[b]]), (a, b) in estimated))


def true_regions(view: SceneView, owner: Mapping[int, int]) -> dict[int, np.ndarray]:
    """Each mark's object's true visible mask (marks on no object keep none)."""
    return {m: view.instances == o for m, o in owner.items() if o}


ESTIMATORS = ("rules", "learned")


def occlusion_reports(n_scenes: int = 20, seed: int = 9100, n_objects: int | None = 20,
                      base: BackendChoice | None = None, dataset: Path | None = None,
                      progress: Callable[[int, int], None] | None = None,
                      estimators: Sequence[str] = ESTIMATORS, weights: Path | None = None
                      ) -> dict[str, OcclusionReport]:
    """Perceive ``n_scenes`` bins with the backends of ``base`` (default: the defaults) and
    judge each of ``estimators``' graphs (the geometric reasoner's ``rules`` and
    ``learned``, the latter with the ``weights`` file, default the shipped one) on the
    perceived regions and on the true masks. The bins are generated (seeds ``seed``,
    ``seed + 1``, ...; ``n_objects`` each, None for the generator's 4-20), or with
    ``dataset`` the stored views of that build."""
    unknown = [e for e in estimators if e not in ESTIMATORS]
    if unknown:
        raise ValueError(f"unknown occlusion estimator(s) {unknown}; choose from {ESTIMATORS}")
    from pipeline.evaluation.localization import dataset_views, mark_owners
    from pipeline.occlusion.estimator import LearnedOcclusion
    from scenes.generate import generate_scene
    from scenes.views import Observation, observe

    pipeline = (base or BackendChoice()).build()
    learned = LearnedOcclusion(weights)

    def rules_graph(obs: Observation, marks: Sequence[Mark],
                    regions: Mapping[int, np.ndarray]) -> nx.DiGraph:
        from pipeline.reasoning.obstruction import estimate_occlusion

        return estimate_occlusion(obs.depth, regions)

    def learned_graph(obs: Observation, marks: Sequence[Mark],
                      regions: Mapping[int, np.ndarray]) -> nx.DiGraph:
        return learned.estimate(obs.rgb, obs.depth, regions, obs.camera.intrinsics.fx)

    known = {"rules": rules_graph, "learned": learned_graph}
    chosen: dict[str, Callable[[Observation, Sequence[Mark], Mapping[int, np.ndarray]],
                               nx.DiGraph]] = {e: known[e] for e in estimators}
    reports = {f"{name}{suffix}": OcclusionReport(f"{name}{suffix}")
               for name in chosen for suffix in ("", " on true masks")}
    views: Iterable[SceneView] = (
        dataset_views(dataset, n_scenes) if dataset is not None else
        (observe(generate_scene(seed + k, n_objects=n_objects)) for k in range(n_scenes)))
    for k, view in enumerate(views):
        obs = Observation.from_view(view)
        seen = pipeline.perceive(obs)
        blind = obs.without_truth()
        owner = mark_owners(view, seen.marks)
        truth_masks = true_regions(view, owner)
        for name, estimate in chosen.items():
            t0 = time.perf_counter()
            g = estimate(blind, seen.marks, seen.regions)
            reports[name].seconds.append(time.perf_counter() - t0)
            judge_graph(view, g, owner, reports[name])
            t0 = time.perf_counter()
            g = estimate(blind, seen.marks, truth_masks)
            reports[f"{name} on true masks"].seconds.append(time.perf_counter() - t0)
            judge_graph(view, g, owner, reports[f"{name} on true masks"])
        if progress is not None:
            progress(k + 1, n_scenes)
    return reports
