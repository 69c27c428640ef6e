"""Static evaluation on a FreeGraspData-style dataset: the paper's table of RSR and SSR per
category (Easy / Medium / Hard x without / with ambiguity), mean +- std over the three
instruction splits, plus localization AP / AR / F1.

Each row is one (scene, target, instruction): localize, mark, reason and segment on the
stored view (``scenes/scene{S}/``: RGB-D and camera); the prediction is the instance under
the chosen mark's point (RSR) and the mask (SSR, IoU >= 0.5), both judged against the
row's acceptable first picks in the dataset's own masks (``npz_file/{S}.npz``, as the
published FreeGraspData is judged). Before any row runs, every row's target and first
picks are checked to be objects of its scene.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.backends import BackendChoice
from pipeline.firewall import observation_for
from pipeline.metrics import (
    localization_score,
    localization_summary,
    reasoning_success,
    segmentation_success,
)
from pipeline.records import GraspCandidate, Mask
from pipeline.stages import ReasonContext
from pipeline.step import Perception, Pipeline
from pipeline.vlm.replay import use_call_store
from scenes.dataset_build import CATEGORIES, category_name
from scenes.errors import DatasetError
from scenes.freegraspdata import FreeGraspDataset
from scenes.scene_store import load_view
from scenes.views import Observation


@dataclass(frozen=True)
class RowResult:
    scene_id: int
    target: int
    split: str
    category: str
    predicted: int | None
    rsr: bool
    ssr: bool
    status: str
    seconds: float


class _NoGrasps:
    """The static evaluation estimates no grasps."""

    name = "none"

    def estimate(self, obs: Observation, mask: Mask) -> list[GraspCandidate]:
        return []


@dataclass
class EvalReport:
    rows: list[RowResult] = field(default_factory=list)
    localization: dict[str, float] = field(default_factory=dict)
    backends: dict[str, str] = field(default_factory=dict)
    labels: str = ""

    def table(self) -> dict[str, dict[str, tuple[float, float]]]:
        """category -> metric -> (mean, std) over splits."""
        out: dict[str, dict[str, tuple[float, float]]] = {}
        for d, a in CATEGORIES:
            name = category_name(d, a)
            rows = [r for r in self.rows if r.category == name]
            if not rows:
                continue
            out[name] = {}
            for metric in ("rsr", "ssr"):
                per_split = [np.mean([getattr(r, metric) for r in rows if r.split == s])
                             for s in sorted({r.split for r in rows})]
                out[name][metric] = (float(np.mean(per_split)), float(np.std(per_split)))
        return out

    def format(self) -> str:
        t = self.table()
        backends = ", ".join(f"{k} {v}" for k, v in self.backends.items())
        splits = len({r.split for r in self.rows})
        head = f"{'category':28s} {'rows':>5s} {'RSR':>13s} {'SSR':>13s}"
        lines = [f"backends: {backends}", f"labels: {self.labels}",
                 f"{len(self.rows)} rows; mean +- std over {splits} instruction splits", "",
                 head, "-" * len(head)]
        for name, m in t.items():
            n = sum(1 for r in self.rows if r.category == name)
            lines.append(f"{name:28s} {n:5d} {m['rsr'][0]:6.2f}+-{m['rsr'][1]:.2f} "
                         f"{m['ssr'][0]:6.2f}+-{m['ssr'][1]:.2f}")
        loc = self.localization
        lines.append(f"localization AP {loc.get('AP', 0):.2f} AR {loc.get('AR', 0):.2f} "
                     f"F1 {loc.get('F1', 0):.2f}; median {self.median_seconds():.3f} s per row")
        return "\n".join(lines)

    def median_seconds(self) -> float:
        return float(np.median([r.seconds for r in self.rows])) if self.rows else 0.0


def evaluate_dataset(root: Path, localizer: str = "oracle", reasoner: str = "geometric",
                     segmenter: str = "watershed", limit: int | None = None,
                     progress: Callable[[str], None] | None = None,
                     recognizer: str = "learned",
                     choice: BackendChoice | None = None, record_calls: Path | None = None,
                     replay: Path | None = None) -> EvalReport:
    """Evaluate our dataset at ``root`` (needs its ``scenes/`` folders for depth and
    truth); ``limit`` rows at most (spread over the categories). ``choice`` (backends with
    their options, e.g. from a config file) replaces the four names; ``record_calls`` /
    ``replay`` a folder the model backends' calls are stored in / answered from
    (:mod:`pipeline.vlm.replay`). The stages run behind the truth firewall
    (:mod:`pipeline.firewall`), as in an episode."""
    ds = FreeGraspDataset(root)
    if not (Path(root) / "scenes").exists():
        raise DatasetError(f"{root}: no scenes/ folder; static evaluation needs our scene "
                           "folders (depth, camera). The published FreeGraspData has no depth.")
    if limit is not None and limit < 1:
        raise DatasetError(f"limit must be >= 1 row, got {limit}")
    choice = choice or BackendChoice(localizer, reasoner, segmenter, recognizer=recognizer)
    pipeline = Pipeline(choice.make("localizer"), choice.make("reasoner"),
                        choice.make("segmenter"), _NoGrasps(),
                        choice.make("recognizer") if choice.recognizer != "none" else None)
    use_call_store(pipeline, record_calls, replay)
    chosen = list(range(len(ds)))
    if limit is not None and limit < len(ds):
        chosen = sorted(set(np.linspace(0, len(ds) - 1, limit).round().astype(int).tolist()))
    ds.check_rows(chosen)
    rows = [ds[k] for k in chosen]
    report = EvalReport(backends={k: v for k, v in pipeline.backends.items() if k != "grasper"},
                        labels=choice.labels)
    cache: dict[int, tuple[Observation, np.ndarray, Perception]] = {}
    loc_scores = []
    for k, row in enumerate(rows):
        t0 = time.perf_counter()
        if row.scene_id not in cache:
            folder = Path(root) / "scenes" / f"scene{row.scene_id}"
            view = load_view(folder)
            instances = ds.masks(row.scene_id).instances
            if instances.shape != view.instances.shape:
                raise DatasetError(f"{root}/npz_file/{row.scene_id}.npz: instance map "
                                   f"{instances.shape} does not match {folder}'s view "
                                   f"{view.instances.shape}")
            obs = Observation.from_view(view)
            seen = pipeline.perceive(obs)
            cache = {row.scene_id: (obs, instances, seen)}
            loc_scores.append(localization_score([m.uv for m in seen.marks], instances))
        obs, instances, seen = cache[row.scene_id]
        marks = seen.marks
        ctx = ReasonContext(extra={"target_instance": row.target_instance})
        decision = pipeline.decide(obs, seen, row.annotation, ctx)
        predicted, ssr = None, False
        if decision.ok:
            m = next(m for m in marks if m.id == decision.mark_id)
            h, w = instances.shape
            u, v = int(np.clip(round(m.uv[0]), 0, w - 1)), int(np.clip(round(m.uv[1]), 0, h - 1))
            predicted = int(instances[v, u]) or None
            mask = pipeline.segmenter.segment(observation_for(pipeline.segmenter, obs),
                                              decision, marks)
            ssr = segmentation_success(mask.mask, instances, row.first_pick_instances)
        report.rows.append(RowResult(row.scene_id, row.target, row.split, row.category, predicted,
                                     reasoning_success(predicted, row.first_pick_instances), ssr,
                                     decision.status, time.perf_counter() - t0))
        if progress:
            progress(f"row {k + 1}/{len(rows)}")
    report.localization = localization_summary(loc_scores)
    return report
