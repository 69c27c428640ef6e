"""``freegrasp bench step``: seconds per decision step (localize + mark + recognize + reason
+ segment + grasp) with the embedded, truth-free default backends at 640x480 on full bins
(20 objects), the per-stage split, grasp estimation alone on 20 000 points, and the
process's peak memory."""

from __future__ import annotations

import resource
import time
from statistics import median
from typing import Any

from pipeline.backends import BackendChoice
from pipeline.stages import ReasonContext
from scenes.generate import generate_scene
from scenes.views import Observation, observe

STAGES = ("localize", "mark", "recognize", "reason", "segment", "grasp")


def bench_step(n_scenes: int = 10, seed: int = 100, localizer: str = "oracle",
               instruction: str | None = None, n_objects: int = 20) -> dict[str, Any]:
    """Median per-stage and per-step seconds over ``n_scenes`` generated scenes (one warm-up
    step first, so model loading is not counted; it is reported separately as the start-up:
    building the backends, the first scene and that step, what a user waits for before a
    first decision; the other scenes are generated after it)."""
    choice = BackendChoice(localizer=localizer)
    t0 = time.perf_counter()
    pipeline = choice.build()
    views = [observe(generate_scene(seed, n_objects=n_objects))]
    obs0 = Observation.from_view(views[0])
    first = views[0].scene.objects[0].class_name
    pipeline.propose(obs0, instruction or f"the {first}", ReasonContext())  # warm-up: loads models
    startup = time.perf_counter() - t0
    views += [observe(generate_scene(seed + k, n_objects=n_objects)) for k in range(1, n_scenes)]
    per_stage: dict[str, list[float]] = {s: [] for s in STAGES}
    total, marks = [], []
    for v in views:
        obs = Observation.from_view(v)
        text = instruction or f"pick up the {v.scene.objects[-1].class_name}"
        p = pipeline.propose(obs, text, ReasonContext())
        for s in STAGES:
            per_stage[s].append(getattr(p.times, s))
        total.append(p.times.decision)
        marks.append(len(p.marks))
    out: dict[str, Any] = {"localizer": localizer, "steps": len(total), "step_s": median(total),
                           "startup_s": startup, "objects": n_objects,
                           "marks": median(marks), "backends": pipeline.backends}
    out.update({f"{s}_s": median(v) for s, v in per_stage.items()})
    return out


def bench_all(n_scenes: int = 10, n_objects: int = 20) -> dict[str, Any]:
    from pipeline.tools.bench_grasp_estimate import benchmark_grasping

    out: dict[str, Any] = {}
    for loc in ("oracle", "depth"):
        r = bench_step(n_scenes, localizer=loc, n_objects=n_objects)
        out.update({f"{loc}_{k}": v for k, v in r.items() if k != "localizer"})
    g = benchmark_grasping(20000)
    out["grasp_20k_points_s"] = g.get("median_s", g.get("estimate_median_s"))
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out
