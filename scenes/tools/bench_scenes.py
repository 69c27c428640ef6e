"""``freegrasp bench scenes``: seconds per scene and the time to build a dataset."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from statistics import median
from typing import Any

from scenes.dataset_build import build_dataset
from scenes.generate import generate_scene, scene_render_items
from scenes.ground_truth import OcclusionGraph, occlusion_fractions
from scenes.render import render
from scenes.views import default_camera


def bench_scene_stages(n_scenes: int = 10, n_objects: int = 10, seed: int = 0) -> dict[str, float]:
    """Median seconds per scene for settle (physics), render and ground truth, at 640x480."""
    settle, draw, truth, total = [], [], [], []
    camera = default_camera()
    for k in range(n_scenes):
        t0 = time.perf_counter()
        scene = generate_scene(seed + k, n_objects=n_objects)
        t1 = time.perf_counter()
        r = render(camera, scene_render_items(scene), layers=True)
        t2 = time.perf_counter()
        assert r.object_depth is not None
        F = occlusion_fractions(r.object_depth)
        g = OcclusionGraph.from_fractions(r.object_ids.tolist(), F)
        for i in g.ids:
            g.difficulty(i)
            g.first_picks(i)
        t3 = time.perf_counter()
        settle.append(t1 - t0)
        draw.append(t2 - t1)
        truth.append(t3 - t2)
        total.append(t3 - t0)
    return {"settle_s": median(settle), "render_s": median(draw), "ground_truth_s": median(truth),
            "scene_s": median(total), "scene_max_s": max(total)}


def bench_scenes(n_scenes: int = 10, n_objects: int = 10, dataset_scenarios: int = 300,
                 workers: int = 2, seed: int = 0) -> dict[str, Any]:
    """Stage timings, then a full dataset build into a temporary folder (skipped if
    ``dataset_scenarios`` is 0)."""
    out: dict[str, Any] = {"objects": n_objects, "scenes": n_scenes, "resolution": "640x480"}
    out.update(bench_scene_stages(n_scenes, n_objects, seed))
    if dataset_scenarios > 0:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            report = build_dataset(Path(tmp), dataset_scenarios, seed=seed, workers=workers)
            out.update({"dataset_scenarios": dataset_scenarios, "dataset_workers": workers,
                        "dataset_scenes": report.scenes, "dataset_build_s": time.perf_counter() - t0})
    return out
