"""Static evaluation (no arm): the paper's RSR / SSR table and localization AP / AR / F1.

Each row is one (scene, target, instruction): localize, mark, recognise, reason and
segment on the stored view (``scenes/scene{S}/``: RGB-D and camera); the prediction is
the instance under the chosen mark's point (RSR) and the mask (SSR, IoU >= 0.5), both
judged against the row's acceptable first picks in the dataset's own masks
(``npz_file/{S}.npz``, as the published FreeGraspData is judged). Before any row runs,
every row's target and first picks are checked to be objects of its scene.

On the published FreeGraspData (no ``scenes/`` folder: real RGB photographs, masks only
for judging) the same rows run with the backends that need no depth, camera or truth
(:data:`RGB_ONLY`: Molmo, GPT-4o or another VLM, GroundingDINO + SAM).

The unit of work is a scene (its rows share one perception). Units run through
:mod:`pipeline.evaluation.runner`: resumable in ``--out``, ``--workers N`` processes,
results identical for any N. The stages run behind the truth firewall
(:mod:`pipeline.firewall`), as in an episode.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.backends import BackendChoice
from pipeline.evaluation.results import RowResult, StaticResults
from pipeline.evaluation.runner import Progress, check_run, run_units
from pipeline.metrics import localization_score, reasoning_success, segmentation_success
from pipeline.records import GraspCandidate, Mark, Mask
from pipeline.stages import ReasonContext
from scenes.errors import DatasetError
from scenes.freegraspdata import FreeGraspDataset
from scenes.views import Observation

RGB_ONLY: dict[str, tuple[str, ...]] = {
    "localizer": ("molmo", "molmo-api"), "recognizer": ("none",), "reasoner": ("openai",),
    "segmenter": ("gdino-sam",)}
"""The backends that need neither depth, a camera nor simulator truth: what runs on the
published FreeGraspData (real RGB photographs, masks only for judging)."""


def depth_free_problems(choice: BackendChoice) -> list[str]:
    """The stages of ``choice`` whose backend needs depth or truth, each with the choices
    that do not."""
    return [f"--{stage} {getattr(choice, stage)} needs depth or simulator truth (use "
            f"{' or '.join(names)})" for stage, names in RGB_ONLY.items()
            if getattr(choice, stage) not in names]


def published_observation(ds: FreeGraspDataset, scene_id: int,
                          shape: tuple[int, int]) -> Observation:
    """A published FreeGraspData scene as an observation: its RGB photograph, no depth
    (NaN), no truth, and a nominal pinhole camera (the data set has none; only so the types
    hold: no RGB-only backend reads it). ``shape`` (H, W) of its ``npz_file`` masks, which
    the image must match."""
    from scenes.camera import Camera, Intrinsics

    row = next(r for r in ds if r.scene_id == scene_id)
    rgb = row.image()
    if rgb.shape[:2] != tuple(shape):
        raise DatasetError(f"{ds.root}: scene {scene_id}'s image is {rgb.shape[1]} x "
                           f"{rgb.shape[0]} px but its npz_file masks are {shape[1]} x "
                           f"{shape[0]}; the files do not belong together")
    H, W = rgb.shape[:2]
    cam = Camera.looking_down(Intrinsics(W, H, float(W), float(W), W / 2, H / 2),
                              np.zeros(3), 1.0)
    return Observation(np.ascontiguousarray(rgb[..., :3]), np.full((H, W), np.nan, np.float32),
                       cam)


class _NoGrasps:
    """The static evaluation estimates no grasps."""

    name = "none"

    def estimate(self, obs: Observation, mask: Mask) -> list[GraspCandidate]:
        return []


def chosen_rows(n_rows: int, limit: int | None) -> list[int]:
    """All rows, or ``limit`` rows spread evenly over the dataset (its rows are ordered by
    category, so every category keeps its share)."""
    if limit is not None and limit < 1:
        raise DatasetError(f"limit must be >= 1 row, got {limit}")
    if limit is None or limit >= n_rows:
        return list(range(n_rows))
    return sorted(set(np.linspace(0, n_rows - 1, limit).round().astype(int).tolist()))


def dataset_fingerprint(root: Path) -> dict[str, Any]:
    """What identifies a built dataset for a resumed run: its ``dataset.json`` (seed,
    scenarios) when there is one, and the size and mtime-free hash of its parquet."""
    import hashlib
    import json

    ds = FreeGraspDataset(root)
    h = hashlib.sha256()
    for p in ds.parquet_paths:
        h.update(p.read_bytes())
    out: dict[str, Any] = {"parquet_sha256": h.hexdigest()[:16], "rows": len(ds)}
    meta = Path(root) / "dataset.json"
    if meta.exists():
        try:
            doc = json.loads(meta.read_text(encoding="utf-8"))
        except ValueError:
            doc = {}
        for k in ("seed", "scenarios"):
            if k in doc:
                out[k] = doc[k]
    return out


def instance_under(marks: Sequence[Mark], mark_id: int | None,
                   instances: np.ndarray) -> int | None:
    """The instance (1-based) under mark ``mark_id``'s point, None for no mark or none."""
    m = next((m for m in marks if m.id == mark_id), None)
    if m is None:
        return None
    return int(instances[m.pixel(instances.shape)]) or None


@dataclass(frozen=True)
class StaticJob:
    """What every worker needs: the dataset, the backends, the rows of each scene (by
    unit key ``scene{S}``), and the model-call store."""

    root: str
    choice: BackendChoice
    rows_by_scene: dict[str, list[int]]
    record_calls: str | None = None
    replay: str | None = None


def _static_worker(job: StaticJob) -> Callable[[str], dict[str, Any]]:
    """Build the pipeline once per process; return the function that runs one scene."""
    from pipeline.vlm.replay import use_call_store
    from scenes.scene_store import load_view

    pipeline = job.choice.build(grasper=_NoGrasps())
    use_call_store(pipeline, Path(job.record_calls) if job.record_calls else None,
                   Path(job.replay) if job.replay else None)
    ds = FreeGraspDataset(Path(job.root))

    def run_scene(key: str) -> dict[str, Any]:
        import time

        rows = job.rows_by_scene[key]
        scene_id = ds[rows[0]].scene_id
        folder = Path(job.root) / "scenes" / f"scene{scene_id}"
        instances = ds.masks(scene_id).instances
        if folder.exists():
            view = load_view(folder)
            if instances.shape != view.instances.shape:
                raise DatasetError(f"{job.root}/npz_file/{scene_id}.npz: instance map "
                                   f"{instances.shape} does not match {folder}'s view "
                                   f"{view.instances.shape}")
            obs = Observation.from_view(view)
        else:  # the published FreeGraspData: RGB only
            obs = published_observation(ds, scene_id, instances.shape)
        seen = pipeline.perceive(obs)
        loc = localization_score([m.uv for m in seen.marks], instances)
        out_rows = []
        for k in rows:
            row = ds[k]
            t0 = time.perf_counter()
            ctx = ReasonContext(target_instance=row.target_instance)
            decision = pipeline.decide(obs, seen, row.annotation, ctx)
            t1 = time.perf_counter()
            predicted, ssr = None, False
            target_mark = decision.target_id if decision.target_id is not None else (
                decision.mark_id if decision.is_target else None)
            grounded = instance_under(seen.marks, target_mark, instances) == row.target_instance
            if decision.ok:
                predicted = instance_under(seen.marks, decision.mark_id, instances)
                mask = pipeline.segment(obs, decision, seen.marks, seen.regions)
                ssr = segmentation_success(mask.mask, instances, row.first_pick_instances)
            t2 = time.perf_counter()
            out_rows.append(asdict(RowResult(
                k, row.scene_id, row.target, row.split, row.category, predicted,
                reasoning_success(predicted, row.first_pick_instances), ssr, decision.status,
                decision.mark_id, decision.is_target, reason_s=t1 - t0, segment_s=t2 - t1,
                grounded=grounded)))
        t = seen.times
        return {"scene_id": scene_id, "rows": out_rows, "marks": len(seen.marks),
                "localization": asdict(loc),
                "seconds": {"localize": t.localize, "mark": t.mark, "recognize": t.recognize}}

    return run_scene


def evaluate_static(root: Path, out: Path, choice: BackendChoice | None = None,
                    limit: int | None = None, workers: int = 1,
                    progress: Progress | None = None, record_calls: Path | None = None,
                    replay: Path | None = None, name: str = "",
                    ray: str | None = None) -> StaticResults:
    """Evaluate the dataset at ``root`` into the run folder ``out``: one of our builds (its
    ``scenes/`` folders give depth, camera and truth), or the published FreeGraspData
    (RGB only: :data:`RGB_ONLY` backends); ``limit`` rows at most (spread over the
    categories). A run already in ``out`` with the same settings resumes; ``name`` labels
    it in reports (default: the backends); ``ray`` runs the scenes on a Ray cluster."""
    ds = FreeGraspDataset(root)
    choice = choice or BackendChoice()
    if not (Path(root) / "scenes").exists():
        problems = depth_free_problems(choice)
        if problems:
            raise DatasetError(f"{root}: no scenes/ folder, so no depth, camera or truth (the "
                               "published FreeGraspData has RGB photographs and masks only); "
                               + "; ".join(problems))
    rows = chosen_rows(len(ds), limit)
    ds.check_rows(rows)
    by_scene: dict[str, list[int]] = {}
    for k in rows:
        by_scene.setdefault(f"scene{ds[k].scene_id}", []).append(k)
    spec = {"kind": "static", "dataset": str(Path(root).resolve()),
            "dataset_id": dataset_fingerprint(root), "backends": backends_record(choice),
            "rows": len(rows), "limit": limit}
    check_run(Path(out), spec)
    job = StaticJob(str(root), choice, by_scene, str(record_calls) if record_calls else None,
                    str(replay) if replay else None)
    units = run_units(Path(out), list(by_scene), _static_worker, job, workers, progress, ray)
    return StaticResults.from_units(units, spec, choice.labels, name or _label(choice))


def backends_record(choice: BackendChoice) -> dict[str, Any]:
    """The backends and their options as a record may hold them (no secrets, no grasper)."""
    from pipeline.backend_config import public_options

    out = public_options(choice)
    out.pop("grasper", None)
    out["options"] = {s: o for s, o in out["options"].items() if s != "grasper" and o}
    return out


def _label(choice: BackendChoice) -> str:
    return (f"{choice.localizer} + {choice.recognizer} + {choice.reasoner} + "
            f"{choice.segmenter}")
