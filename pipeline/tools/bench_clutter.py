"""``freegrasp bench clutter``: picks in cluttered bins, their speed and success.

For each bin size (4, 10 and 20 objects), ``scenes`` generated scenes; in each, an
episode of ``picks`` picks of free objects (free in the true occlusion graph: the
benchmark chooses what to pick, the system does the rest): the pipeline's perception with
the oracle points (no labels), the grasp mask the pipeline plans on (the perceived region
of the chosen mark, :meth:`pipeline.step.Pipeline.segment`) and the default grasper, then
the simulated pick and place. A free object without a grasp, or whose grasp the executor
refuses, gives way to the next free one. Reported per size: picks, success (the chosen
object held and placed in the blue bin), the share of the free objects whose grasps were
estimated that got no candidate, wall seconds per simulated second, the split of the wall
time (physics stepping, waking frozen objects, planning with its checks, the checks
alone), and the wall time of each episode including perception.

With ``pushes`` > 0, an episode in which no free object could be picked drags one of them
into the open instead (the first, in the same seeded order, without a grasp that the push
planner and the executor accept), then looks again: at most ``pushes`` times per
episode. Unlike the episode engine, which pushes the object it chose, this pushes only
when every free object failed, which in bins of 10 or more objects is rare. The pushes
are counted with their wall and simulated seconds, apart from the picks' figures (the
split and the episode times include them).
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import replace
from statistics import median
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.backends import BackendChoice
from pipeline.episode import arm_width
from pipeline.records import Decision
from scenes.generate import generate_scene
from scenes.views import Observation

if TYPE_CHECKING:
    from pipeline.step import Pipeline
    from robots.pick_config import FreezeMode


def _scene_seed(seed: int, n: int, k: int) -> int:
    return int(np.random.SeedSequence([seed, n, k, 0xC1]).generate_state(1)[0])


def pick_free_object(world: Any, obs: Observation, rng: np.random.Generator,
                     pipeline: Pipeline, tally: Counter[str] | None = None,
                     push: bool = False) -> dict[str, Any] | None:
    """Pick one free object of ``obs`` (the first, in a seeded order, that has a grasp the
    executor accepts) with ``pipeline``'s marks, regions and grasps; its localizer must be
    ``oracle`` (which mark is which object comes from its ``last_instances``). None when
    none could be tried. ``tally`` counts the free objects whose grasps were estimated
    (``"estimated"``) and those of them with no candidate (``"no_candidate"``). With
    ``push``, when none could be picked, the first of those without a candidate that a
    push reaches is pushed instead: the record then has ``"pushed"`` (the instance)."""
    tally = tally if tally is not None else Counter()
    truth = obs.truth
    assert truth is not None
    seen = pipeline.perceive(obs)
    mark_of = {inst: m for m, inst in pipeline.localizer.last_instances.items()}
    free = [i for i in truth.graph.free_objects() if i in mark_of]
    refused = 0
    no_grasp: list[tuple[int, Any]] = []
    for inst in rng.permutation(free).tolist():
        m = mark_of[inst]
        decision = Decision(m, "", True, "benchmark: a free object", target_id=m)
        mask = pipeline.segment(obs, decision, seen.marks, seen.regions)
        if not mask.area:
            continue
        grasps = pipeline.grasper.estimate(obs.without_truth(), mask)
        tally["estimated"] += 1
        tally["no_candidate"] += not grasps
        if not grasps:
            no_grasp.append((int(inst), mask))
        for g in grasps[:3]:
            r = world.pick_and_place(g.T_world_tcp, arm_width(world, g), int(inst))
            if r.refused:
                refused += 1
                continue
            return {"instance": int(inst), "success": bool(r.success and r.held == inst),
                    "failure": r.failure, "reason": r.reason, "sim_s": r.sim_seconds,
                    "wall_s": r.wall_seconds, "refused_before": refused}
    return _push_one(world, obs, pipeline, no_grasp) if push else None


def _push_one(world: Any, obs: Observation, pipeline: Pipeline,
              candidates: list[tuple[int, Any]]) -> dict[str, Any] | None:
    """Push the first of ``candidates`` (instance, mask) whose pushes the world accepts."""
    from pipeline.grasping.push import first_accepted_push, plan_pushes

    for inst, mask in candidates:
        plan = plan_pushes(obs.depth, obs.camera, mask.mask, pipeline.push_planner)
        attempt = first_accepted_push(world, plan.pushes, expected=inst)
        if attempt.made is not None:
            r = attempt.result
            return {"pushed": inst, "moved": r.moved, "reason": r.reason,
                    "sim_s": r.sim_seconds, "wall_s": r.wall_seconds}
    return None


def bench_clutter(sizes: tuple[int, ...] = (4, 10, 20), scenes: int = 3, picks: int = 3,
                  seed: int = 0, freeze: FreezeMode = "idle", pushes: int = 0,
                  progress: Any = None) -> dict[str, Any]:
    """The benchmark of the module doc; one record per bin size under ``"sizes"``."""
    if pushes < 0:
        raise ValueError(f"pushes must be >= 0 (pushes per episode), got {pushes}")
    from robots.pick import PickConfig
    from robots.world import SimWorld

    pipeline = BackendChoice(localizer="oracle", recognizer="none").build()
    config = replace(PickConfig(), freeze=freeze)
    out: dict[str, Any] = {"freeze": freeze, "sizes": {}, "seed": seed, "pushes": pushes}
    total = len(sizes) * scenes
    done = 0
    for n in sizes:
        rows: list[dict[str, Any]] = []
        episodes: list[float] = []
        clock0: dict[str, float] = {}
        split = {"physics": 0.0, "waking": 0.0, "planning": 0.0, "checks": 0.0}
        tally: Counter[str] = Counter()
        pushed: list[dict[str, Any]] = []
        for k in range(scenes):
            s = _scene_seed(seed, n, k)
            world = SimWorld(generate_scene(s, n_objects=n), settle=0.0, config=config)
            rng = np.random.default_rng(s)
            try:
                clock0 = world.clock.snapshot()
                t0 = time.perf_counter()
                made, left = 0, pushes
                while made < picks:
                    r = pick_free_object(world, world.observe(), rng, pipeline, tally,
                                         push=left > 0)
                    if r is None:
                        break
                    if "pushed" in r:
                        left -= 1
                        pushed.append({**r, "scene_seed": s})
                        continue
                    made += 1
                    rows.append({**r, "scene_seed": s})
                episodes.append(time.perf_counter() - t0)
                spent = world.clock.since(clock0)
                for key in split:
                    split[key] += spent[key]
            finally:
                world.close()
            done += 1
            if progress:
                progress(done, total, f"{n} objects, scene {k + 1}/{scenes}")
        sim = sum(r["sim_s"] for r in rows)
        wall = sum(r["wall_s"] for r in rows)
        out["sizes"][str(n)] = {
            "picks": len(rows), "success_rate": float(np.mean([r["success"] for r in rows]))
            if rows else 0.0,
            "no_candidate_rate": tally["no_candidate"] / tally["estimated"]
            if tally["estimated"] else float("nan"),
            "wall_per_sim": wall / sim if sim else float("nan"),
            "sim_s_per_pick": sim / len(rows) if rows else float("nan"),
            "wall_s_per_pick": wall / len(rows) if rows else float("nan"),
            "split_s": {k: round(v, 2) for k, v in split.items()},
            "episode_wall_s": episodes, "episode_wall_median_s": median(episodes)
            if episodes else float("nan"),
            "failures": [f"{r['failure']}: {r['reason']}" for r in rows if not r["success"]],
            "pushes": len(pushed), "push_wall_s": sum(r["wall_s"] for r in pushed),
            "push_sim_s": sum(r["sim_s"] for r in pushed)}
    return out
