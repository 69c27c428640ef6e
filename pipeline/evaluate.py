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

from pipeline.backends import make
from pipeline.marks import draw_marks
from pipeline.metrics import (
    localization_score,
    localization_summary,
    reasoning_success,
    segmentation_success,
)
from pipeline.segment.watershed import watershed_regions
from pipeline.stages import ReasonContext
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


@dataclass
class EvalReport:
    rows: list[RowResult] = field(default_factory=list)
    localization: dict[str, float] = field(default_factory=dict)
    backends: dict[str, str] = field(default_factory=dict)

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
        head = f"{'category':28s} {'RSR':>13s} {'SSR':>13s}"
        lines = [head, "-" * len(head)]
        for name, m in t.items():
            lines.append(f"{name:28s} {m['rsr'][0]:6.2f}+-{m['rsr'][1]:.2f} "
                         f"{m['ssr'][0]:6.2f}+-{m['ssr'][1]:.2f}")
        loc = self.localization
        lines.append(f"localization AP {loc.get('AP', 0):.2f} AR {loc.get('AR', 0):.2f} "
                     f"F1 {loc.get('F1', 0):.2f}; median {self.median_seconds():.3f} s per row")
        return "\n".join(lines)

    def median_seconds(self) -> float:
        return float(np.median([r.seconds for r in self.rows])) if self.rows else 0.0


def evaluate_dataset(root: Path, localizer: str = "oracle", reasoner: str = "geometric",
                     segmenter: str = "watershed", limit: int | None = None,
                     progress: Callable[[str], None] | None = None) -> EvalReport:
    """Evaluate our dataset at ``root`` (needs its ``scenes/`` folders for depth and
    truth); ``limit`` rows at most (spread over the categories)."""
    ds = FreeGraspDataset(root)
    if not (Path(root) / "scenes").exists():
        raise DatasetError(f"{root}: no scenes/ folder; static evaluation needs our scene "
                           "folders (depth, camera). The published FreeGraspData has no depth.")
    if limit is not None and limit < 1:
        raise DatasetError(f"limit must be >= 1 row, got {limit}")
    loc, rea, seg = make("localizer", localizer), make("reasoner", reasoner), make("segmenter", segmenter)
    chosen = list(range(len(ds)))
    if limit is not None and limit < len(ds):
        chosen = sorted(set(np.linspace(0, len(ds) - 1, limit).round().astype(int).tolist()))
    ds.check_rows(chosen)
    rows = [ds[k] for k in chosen]
    report = EvalReport(backends={"localizer": localizer, "reasoner": reasoner, "segmenter": segmenter})
    cache: dict[int, tuple[Observation, np.ndarray, list, np.ndarray, dict]] = {}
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
            marks = loc.locate(obs)
            marked = draw_marks(obs.rgb, marks)
            regions = watershed_regions(obs, marks) if marks else {}
            cache = {row.scene_id: (obs, instances, marks, marked, regions)}
            loc_scores.append(localization_score([m.uv for m in marks], instances))
        obs, instances, marks, marked, regions = cache[row.scene_id]
        ctx = ReasonContext(extra={"regions": regions, "target_instance": row.target_instance})
        decision = rea.decide(obs, marked, marks, row.annotation, ctx)
        predicted, ssr = None, False
        if decision.ok:
            m = next(m for m in marks if m.id == decision.mark_id)
            h, w = instances.shape
            u, v = int(np.clip(round(m.uv[0]), 0, w - 1)), int(np.clip(round(m.uv[1]), 0, h - 1))
            predicted = int(instances[v, u]) or None
            mask = seg.segment(obs, decision, marks)
            ssr = segmentation_success(mask.mask, instances, row.first_pick_instances)
        report.rows.append(RowResult(row.scene_id, row.target, row.split, row.category, predicted,
                                     reasoning_success(predicted, row.first_pick_instances), ssr,
                                     decision.status, time.perf_counter() - t0))
        if progress:
            progress(f"row {k + 1}/{len(rows)}")
    report.localization = localization_summary(loc_scores)
    return report
