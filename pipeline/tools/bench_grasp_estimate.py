"""``benchmark_grasping``: seconds per ``AntipodalGrasper.estimate`` on a rendered object.

The scene is built by hand (no physics): a kitchen sponge (graspable across its short
side) lying in the red bin with a rubik's cube beside it, seen by the paper's D415 camera
(1280x720) from the default height, lowered until the sponge's mask holds ``n_points``
depth pixels; the estimator subsamples the object cloud to exactly ``n_points`` (the
paper's GraspNet input size, 20000). Only ``estimate`` is timed, not the rendering.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace
from statistics import median
from typing import Any

import numpy as np

from pipeline.grasping.antipodal import AntipodalConfig, AntipodalGrasper
from pipeline.records import Mask
from scenes.camera import Intrinsics
from scenes.catalog import get_class
from scenes.generate import ObjectSpec, Pose, Scene
from scenes.views import CAMERA_HEIGHT, Observation, default_camera, observe

TARGET_S = 0.10
"""The paper's GraspNet time per step on a GPU [s]."""


def _resting(instance: int, cls: str, size: float, xy: tuple[float, float], yaw: float,
             floor_z: float) -> tuple[ObjectSpec, Pose]:
    c = get_class(cls)
    model = c.build(size, c.colours[0])
    z = floor_z - float(model.mesh.bounds[0][2])
    q = (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2)))
    return ObjectSpec(instance, cls, c.colours[0].name, size), Pose((xy[0], xy[1], z), q)


def benchmark_scene() -> Scene:
    """The benchmark's scene: object 1 a sponge (110 mm), object 2 a rubik's cube."""
    probe = Scene(0, (), {})
    floor = probe.workcell.red_bin.floor_z
    cx, cy = probe.workcell.red_bin.centre
    a = _resting(1, "sponge", 0.11, (cx + 0.02, cy + 0.01), np.radians(25.0), floor)
    b = _resting(2, "rubik's cube", 0.055, (cx - 0.06, cy - 0.05), np.radians(10.0), floor)
    return Scene(0, (a[0], b[0]), {1: a[1], 2: b[1]})


def benchmark_grasping(n_points: int = 20000, repeats: int = 11,
                       config: AntipodalConfig | None = None) -> dict[str, Any]:
    """Median seconds of ``estimate`` with an object cloud of ``n_points`` points.

    Returns the figures as a flat dict: wall-clock ``median_s``, ``min_s``, ``max_s``,
    ``median_cpu_s`` (process CPU time, all threads: steadier than wall time on a shared
    machine), per-stage medians ``stage_<name>_s``, ``n_points`` actually used,
    ``n_grasps``, ``target_s``."""
    scene = benchmark_scene()
    intrinsics = Intrinsics.realsense_d415_1280x720()
    height = CAMERA_HEIGHT
    for _ in range(4):  # lower the camera until the mask holds enough pixels
        view = observe(scene, default_camera(scene.workcell, intrinsics, height))
        mask = view.instances == 1
        have = int((mask & np.isfinite(view.depth)).sum())
        if have >= n_points:
            break
        floor = scene.workcell.red_bin.floor_z
        top = floor + 0.05
        height = max(0.15, top + (height - top) * float(np.sqrt(have / n_points)) * 0.97)
    cfg = config or AntipodalConfig()
    cfg = replace(cfg, max_object_points=n_points)
    grasper = AntipodalGrasper(cfg)
    obs = Observation.from_view(view)
    m = Mask(mask, 1)
    grasps = grasper.estimate(obs, m)  # warm-up (imports, caches)
    times, cpu, stages = [], [], {}
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        grasps = grasper.estimate(obs, m)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        assert grasper.last_plan is not None
        for k, v in grasper.last_plan.timings.items():
            stages.setdefault(k, []).append(v)
    plan = grasper.last_plan
    assert plan is not None
    out: dict[str, Any] = {
        "estimator": grasper.name,
        "n_points": int(plan.counts.get("object_points", 0)),
        "mask_pixels": have,
        "scene_points": int(plan.counts.get("scene_points", 0)),
        "resolution": f"{intrinsics.width}x{intrinsics.height}",
        "camera_height_m": round(height, 4),
        "repeats": repeats,
        "median_s": median(times),
        "min_s": min(times),
        "max_s": max(times),
        "median_cpu_s": median(cpu),
        "n_grasps": len(grasps),
        "best_score": grasps[0].score if grasps else None,
        "target_s": TARGET_S,
        "cpus": os.cpu_count(),
    }
    out.update({f"stage_{k}_s": median(v) for k, v in stages.items() if k != "total"})
    return out
