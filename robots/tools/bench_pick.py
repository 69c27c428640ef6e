"""Pick-and-place benchmark: every catalog class alone in the red bin, a top-down grasp.

For each class and seed: the seed draws the instance (size, colour), an orientation and a
small offset; the object is set down near the red bin's centre in a uniformly random
orientation (``orientation="random"``, as scene generation drops objects) or in its catalog
("as built") orientation with a random yaw (``"upright"``), and settles under physics; if
it rolls away it is moved back to the centre and settles again. When no top-down grasp
through (near) the centre of mass fits the resting pose (a bowl upside down, a spray bottle
on its wide side), or when the executor refuses every one (the object
against a bin wall), another pose of the same instance is drawn, up to :data:`MAX_DRAWS`
times (counted in ``redrawn``). :func:`robots.grasp_oracle.top_down_grasps` proposes grasps
(their closing line through, or near, the centre of mass); the first that the executor does not refuse is
executed by :meth:`robots.world.SimWorld.pick_and_place` with ``expected`` = the object.
Success = the outcome's ``success`` (held that object, kept it, it ended in the blue bin).

Figures: per class the success rate, the failure kinds, the simulated and wall seconds of a
full cycle (park -> pick -> place -> park) and their ratio (wall / sim < 1 = faster than real
time; planning included). Work is spread over ``workers`` processes.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from typing import Any

import numpy as np

from robots.grasp_oracle import TopDownGrasp, top_down_grasps
from scenes.catalog import ObjectModel, class_names, get_class
from scenes.generate import ObjectSpec, Pose, Scene
from scenes.physics import BinPhysics, random_quaternion
from scenes.transforms import matrix_to_quat_wxyz, quat_wxyz_to_matrix, rot_z
from scenes.workcell import Workcell

TARGET_SUCCESS = 0.95
MAX_OFFSET = 0.5
"""A grasp counts as "through the centre" when its closing line passes within this fraction
of the object's size of the centre of mass (horizontally) ..."""
MAX_ALONG = 0.6
"""... and its grasp point lies within this fraction of the size of the centre of mass
along that line (a bowl's rim, its line through the bowl's centre, is as near as it gets)."""
MAX_DRAWS = 5
"""Resting poses drawn per episode until one admits a top-down grasp (e.g. a bowl upside
down admits none); the draws are reported."""


def single_object_scene(class_name: str, seed: int, orientation: str = "random",
                        workcell: Workcell | None = None, draw: int = 0) -> Scene:
    """A settled scene with one instance of ``class_name`` near the red bin's centre
    (``draw`` > 0: another pose, same instance)."""
    wc = workcell or Workcell.default()
    rng = np.random.default_rng([seed, sum(map(ord, class_name))])
    size, colour = get_class(class_name).sample(rng)
    rng = np.random.default_rng([seed, sum(map(ord, class_name)), draw])
    cls = get_class(class_name)
    spec = ObjectSpec(1, cls.name, colour.name, round(size, 4))
    model = spec.model()
    if orientation == "upright":
        q = matrix_to_quat_wxyz(rot_z(rng.uniform(0, 2 * np.pi))[:3, :3])
    elif orientation == "random":
        q = random_quaternion(rng)
    else:
        raise ValueError(f"orientation must be 'upright' or 'random', got {orientation!r}")
    with BinPhysics(wc) as sim:
        R = quat_wxyz_to_matrix(q)
        low = float((model.mesh.vertices @ R.T)[:, 2].min())
        xy = np.array(wc.red_bin.centre) + rng.uniform(-0.02, 0.02, 2)
        sim.add_object(1, model, np.array([xy[0], xy[1], wc.red_bin.floor_z - low + 0.002]), q)
        sim.settle(3.0)
        p, qn = sim.object_pose(1)
        if np.linalg.norm(p[:2] - np.array(wc.red_bin.centre)) > 0.05:
            p[:2] = np.array(wc.red_bin.centre) + rng.uniform(-0.02, 0.02, 2)
            sim.set_object_pose(1, p, qn)
            sim.settle(2.0)
            p, qn = sim.object_pose(1)
    return Scene(int(seed), (spec,), {1: Pose(tuple(map(float, p)), tuple(map(float, qn)))},
                 workcell=wc)


def run_one(class_name: str, seed: int, orientation: str = "random",
            max_draws: int = MAX_DRAWS) -> dict[str, Any]:
    """One benchmark episode; returns a JSON-able record. A resting pose whose every central
    grasp the executor refuses (e.g. the object lies against a bin wall) counts as one
    that admits none: the next pose is drawn."""
    from robots.world import SimWorld

    last = "no top-down grasp fits"
    for draw in range(max_draws):
        scene = single_object_scene(class_name, seed, orientation, draw=draw)
        size = scene.objects[0].size
        if not _central_grasps(scene.objects[0].model(), scene.poses[1].matrix(),
                               scene.workcell.red_bin.floor_z, size):
            continue
        with SimWorld(scene, settle=0.3) as world:
            grasps = _central_grasps(world.model(1), world.object_pose(1),
                                     world.workcell.red_bin.floor_z, size)
            for tried, g in enumerate(grasps, 1):
                out = world.pick_and_place(g.T_world_tcp, g.width, expected=1)
                if not out.refused:
                    return {"class": class_name, "seed": seed, "success": out.success,
                            "failure": out.failure, "reason": out.reason,
                            "sim_s": out.sim_seconds, "wall_s": out.wall_seconds,
                            "tried": tried, "refused": False, "draws": draw + 1}
                last = out.reason
    return {"class": class_name, "seed": seed, "success": False, "failure": "P",
            "reason": f"no executable top-down grasp in {max_draws} resting poses (last: {last})",
            "sim_s": 0.0, "wall_s": 0.0, "tried": 0, "refused": True, "draws": max_draws}


def _central_grasps(model: ObjectModel, T_world_obj: np.ndarray, floor_z: float,
                    size: float) -> list[TopDownGrasp]:
    """Oracle grasps whose closing line passes within ``MAX_OFFSET * size`` of the centre of
    mass, at most ``MAX_ALONG * size`` from it along the line."""
    return [g for g in top_down_grasps(model, T_world_obj, floor_z)
            if g.offset <= MAX_OFFSET * size and g.along <= MAX_ALONG * size]


def _run_star(args: tuple[str, int, str]) -> dict[str, Any]:
    return run_one(*args)


def run_jobs(fn: Callable[[Any], dict[str, Any]], jobs: Sequence[Any], workers: int,
             on_record: Callable[[int, dict[str, Any]], None] | None = None
             ) -> list[dict[str, Any]]:
    """``fn`` of each job, in order, over ``workers`` processes (one: in this process, so
    no pickling and plain tracebacks); ``on_record(done, record)`` after each."""
    records: list[dict[str, Any]] = []
    with ProcessPoolExecutor(workers) if workers > 1 else nullcontext() as pool:
        for record in (pool.map if pool else map)(fn, jobs):
            records.append(record)
            if on_record is not None:
                on_record(len(records), record)
    return records


def _report_progress(done: int, total: int, record: dict[str, Any], t0: float) -> None:
    """One stderr line per finished episode: count, episode, result, elapsed wall time."""
    result = "ok" if record["success"] else f"FAIL {record['failure']}"
    print(f"[{done}/{total}] {record['class']} seed {record['seed']}: {result} "
          f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)


def bench_pick(seeds: int | Sequence[int] = 20, classes: Sequence[str] | None = None,
               orientation: str = "random", workers: int | None = None,
               progress: bool = False) -> dict[str, Any]:
    """Run the benchmark; returns per-class figures and totals (see the module docstring).

    ``progress`` prints a line per finished episode on stderr (the full run takes an hour)."""
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    names = list(classes) if classes else list(class_names())
    for n in names:
        get_class(n)
    jobs = [(n, s, orientation) for n in names for s in seed_list]
    n_workers = workers if workers is not None else min(len(jobs), os.cpu_count() or 1)
    t0 = time.perf_counter()
    records = run_jobs(_run_star, jobs, n_workers, (lambda done, record: _report_progress(
        done, len(jobs), record, t0)) if progress else None)
    per_class: dict[str, dict[str, Any]] = {}
    for n in names:
        rs = [r for r in records if r["class"] == n]
        ok = [r for r in rs if r["success"]]
        done = [r for r in rs if r["sim_s"] > 0 and not r.get("refused", False)]
        sim = sum(r["sim_s"] for r in done)
        wall = sum(r["wall_s"] for r in done)
        per_class[n] = {
            "success_rate": len(ok) / len(rs),
            "n": len(rs),
            "failures": dict(Counter(str(r["failure"]) for r in rs if not r["success"])),
            "reasons": [f"seed {r['seed']}: {r['reason']}" for r in rs if not r["success"]],
            "sim_s_per_cycle": sim / len(done) if done else 0.0,
            "redrawn": sum(1 for r in rs if r.get("draws", 1) > 1),
            "wall_per_sim": wall / sim if sim else 0.0,
        }
    sim_all = sum(r["sim_s"] for r in records)
    wall_all = sum(r["wall_s"] for r in records)
    rates = [c["success_rate"] for c in per_class.values()]
    return {
        "orientation": orientation,
        "seeds": len(seed_list),
        "classes": per_class,
        "success_rate": float(np.mean([r["success"] for r in records])),
        "min_class_success": min(rates),
        "classes_below_target": sorted(n for n, c in per_class.items()
                                       if c["success_rate"] < TARGET_SUCCESS),
        "sim_s_per_cycle": sim_all / max(1, sum(1 for r in records if r["sim_s"] > 0)),
        "wall_per_sim": wall_all / sim_all if sim_all else 0.0,
        "faster_than_real_time": bool(sim_all and wall_all < sim_all),
        "bench_wall_s": time.perf_counter() - t0,
        "workers": n_workers,
    }


def main_bench_pick(seeds: int = 20, classes: Sequence[str] | None = None,
                    orientation: str = "random", workers: int | None = None,
                    progress: bool = True) -> dict[str, Any]:
    """Print a per-class table, then one JSON line of the figures; returns the figures."""
    r = bench_pick(seeds, classes, orientation, workers, progress)
    print(f"pick-and-place, {r['seeds']} seeds per class, orientation {r['orientation']}, "
          f"{r['workers']} workers")
    print(f"{'class':<18} {'success':>8} {'fail P/M':>9} {'sim s':>7} {'wall/sim':>9}")
    for n, c in r["classes"].items():
        f = c["failures"]
        print(f"{n:<18} {c['success_rate']:>8.0%} {f.get('P', 0):>4}/{f.get('M', 0):<4} "
              f"{c['sim_s_per_cycle']:>7.2f} {c['wall_per_sim']:>9.3f}")
        for reason in c["reasons"][:3]:
            print(f"    {reason}")
    print(f"overall {r['success_rate']:.1%}, lowest class {r['min_class_success']:.0%}, "
          f"below {TARGET_SUCCESS:.0%}: {', '.join(r['classes_below_target']) or 'none'}; "
          f"{r['sim_s_per_cycle']:.2f} sim s per cycle, wall/sim {r['wall_per_sim']:.3f}")
    summary = {k: v for k, v in r.items() if k != "classes"}
    summary["class_success"] = {n: c["success_rate"] for n, c in r["classes"].items()}
    print(json.dumps(summary, sort_keys=True))
    return r
