"""``freegrasp bench grasp``: our grasper on every catalog class, alone in the red bin.

Unlike ``bench pick`` (which grasps through the object's true centre to measure the arm),
this picks through the default perception and grasper, as an episode does: for each class,
seed and placement the object is settled in the red bin (``centre``: near the middle;
``wall``: pushed against one wall; ``corner``: into a corner, each drawn from the seed),
the default pipeline marks it (oracle points, no labels) and plans grasps on its region
with the default grasper (antipodal, Contact-GraspNet where it finds none; no truth), and
the simulated UR5e + 2F-85 tries the candidates in order while the executor refuses them
before any motion (``grasp_tries``), as the episode engine does. Where no grasp reaches the
object, the pipeline's push (:mod:`pipeline.grasping.push`) drags it into the open and the
bin is looked at again, up to ``pushes`` times (the engine's ``push_tries``); so is an
object whose grasps the executor all refused. Success: the object held, kept and placed in
the blue bin.

Reported per class and placement: success rate, the episodes without a candidate and
what removed their candidates (the grasp funnel, summed), seconds per grasp estimate;
then one JSON line.
"""

from __future__ import annotations

import os
import sys
import time
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from robots.tools.bench_pick import run_jobs

PLACEMENTS = ("centre", "wall", "corner")


def placed_scene(class_name: str, seed: int, placement: str) -> Any:
    """A settled one-object scene of ``class_name`` at ``placement`` (see the module doc);
    the wall or corner is drawn from ``seed``."""
    from robots.tools.bench_pick import single_object_scene
    from scenes.generate import Pose, Scene
    from scenes.physics import BinPhysics
    from scenes.transforms import quat_wxyz_to_matrix

    if placement not in PLACEMENTS:
        raise ValueError(f"placement must be one of {', '.join(PLACEMENTS)}, got {placement!r}")
    scene = single_object_scene(class_name, seed)
    if placement == "centre":
        return scene
    wc = scene.workcell
    b = wc.red_bin
    spec = scene.objects[0]
    model = spec.model()
    p, q = np.array(scene.poses[1].position), np.array(scene.poses[1].quaternion)
    verts = model.mesh.vertices @ quat_wxyz_to_matrix(q).T
    lo, hi = verts[:, :2].min(axis=0), verts[:, :2].max(axis=0)
    rng = np.random.default_rng([seed, sum(map(ord, class_name)), 0x3A11])
    sx, sy = rng.choice([-1.0, 1.0], 2)
    axes = [int(rng.integers(2))] if placement == "wall" else [0, 1]
    inner = np.array([b.inner_x, b.inner_y]) / 2
    for k in axes:
        s = sx if k == 0 else sy
        reach = hi[k] if s > 0 else -lo[k]  # from the object's origin to its side facing the wall
        p[k] = b.centre[k] + s * (inner[k] - reach - 0.002)
    with BinPhysics(wc) as sim:
        sim.add_object(1, model, p, q)
        sim.settle(2.0)
        p, q = sim.object_pose(1)
    return Scene(scene.seed, scene.objects, {1: Pose(tuple(map(float, p)), tuple(map(float, q)))},
                 workcell=wc)


def run_one(class_name: str, seed: int, placement: str, grasp_tries: int | None = None,
            grasper: str | None = None, pushes: int | None = None) -> dict[str, Any]:
    """One benchmark pick; a JSON-able record. ``grasp_tries``: candidates tried while the
    executor refuses them (default: the episode engine's, ``EpisodeConfig.grasp_tries``);
    ``pushes``: how many times an object without a grasp is dragged into the open and
    looked at again (default: the engine's ``EpisodeConfig.push_tries``; 0: never)."""
    from pipeline.episode import EpisodeConfig

    defaults = EpisodeConfig()
    grasp_tries = grasp_tries or defaults.grasp_tries
    pushes = defaults.push_tries if pushes is None else pushes
    from pipeline.backends import BackendChoice
    from robots.world import SimWorld

    scene = placed_scene(class_name, seed, placement)
    pipeline = BackendChoice(recognizer="none", **({"grasper": grasper} if grasper else {})
                             ).build()
    rec: dict[str, Any] = {"class": class_name, "seed": seed, "placement": placement,
                           "success": False, "candidates": 0, "tried": 0, "estimate_s": 0.0,
                           "tilt_deg": 0.0, "pushed": 0,
                           "funnel": None, "reason": ""}
    with SimWorld(scene, settle=0.3) as world:
        for look in range(pushes + 1):
            p = _look(world, pipeline)
            if p is None:
                rec["reason"] = "the localizer marked nothing"
                return rec
            if look == 0:  # the grasper's own figures are those of the first look
                rec["estimate_s"] = p.times.grasp
                rec["candidates"] = len(p.grasps)
                if p.grasp_funnel is not None:
                    rec["funnel"] = p.grasp_funnel.to_json()
            if not p.grasps:
                rec["reason"] = p.no_grasp_reason
            elif _pick(world, p, grasp_tries, rec):
                return rec
            else:  # the executor refused every grasp tried: push, as the engine does
                p = pipeline.with_pushes(p)
            if look == pushes or not _push(world, p, rec):
                break
    rec["failure"] = "P"
    return rec


def _pick(world: Any, p: Any, grasp_tries: int, rec: dict[str, Any]) -> bool:
    """Try the best ``grasp_tries`` grasps of ``p`` while the executor refuses them;
    whether one ran (its outcome goes into ``rec``)."""
    from pipeline.episode import arm_width

    for g in p.grasps[:grasp_tries]:
        out = world.pick_and_place(g.T_world_tcp, arm_width(world, g), expected=1)
        rec["tried"] += 1
        rec["tilt_deg"] = float(np.degrees(np.arccos(np.clip(-g.T_world_grasp[2, 0], -1, 1))))
        if not out.refused:
            rec.update(success=bool(out.success), failure=out.failure, reason=out.reason)
            return True
        rec["reason"] = f"refused: {out.reason}"
    return False


def _look(world: Any, pipeline: Any) -> Any:
    """Observe, perceive, and plan grasps on the largest marked region (None: no mark)."""
    obs = world.observe()
    seen = pipeline.perceive(obs)
    if not seen.marks:
        return None
    mark = max(seen.marks, key=lambda m: int(seen.regions.get(m.id, np.zeros(1)).sum()))
    return pipeline.revise(_empty(obs, seen), mark.id, "benchmark: the only object")


def _push(world: Any, p: Any, rec: dict[str, Any]) -> bool:
    """Drag the object of proposal ``p`` (no grasp) into the open: its pushes in turn while
    the world refuses them; whether the arm pushed. Why not goes into ``rec``."""
    if not p.pushes:
        rec["reason"] += f"; no push: {p.push_why or 'none planned'}"
        return False
    from pipeline.grasping.push import first_accepted_push

    attempt = first_accepted_push(world, p.pushes, expected=1)
    if attempt.made is None:
        rec["reason"] += f"; push refused: {attempt.refusals[-1]}"
        return False
    rec["pushed"] += 1
    return bool(attempt.result.pushed)


def _empty(obs: Any, seen: Any) -> Any:
    """A proposal of the perceived step with no decision yet (``Pipeline.revise`` fills it)."""
    from pipeline.records import Decision
    from pipeline.step import Proposal

    return Proposal(obs, "the object", seen.marks, seen.marked, seen.regions,
                    Decision(None, "", False, "", status="not_found"), None, (), seen.times,
                    seen.recognitions)


def _run_star(args: tuple[str, int, str, str, int | None]) -> dict[str, Any]:
    class_name, seed, placement, grasper, pushes = args
    return run_one(class_name, seed, placement, grasper=grasper, pushes=pushes)


def bench_grasp(seeds: int | Sequence[int] = 20, classes: Sequence[str] | None = None,
                placements: Sequence[str] = PLACEMENTS, workers: int | None = None,
                progress: bool = False, grasper: str | None = None,
                pushes: int | None = None) -> dict[str, Any]:
    """Run the benchmark (see the module doc) with the ``grasper`` backend (default: the
    pipeline's) and ``pushes`` (:func:`run_one`); per class and placement the figures."""
    from pipeline.backends import BackendChoice

    grasper = grasper or BackendChoice().grasper
    from scenes.catalog import class_names, get_class

    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    names = list(classes) if classes else list(class_names())
    for n in names:
        get_class(n)
    for pl in placements:
        if pl not in PLACEMENTS:
            raise ValueError(f"placement must be one of {', '.join(PLACEMENTS)}, got {pl!r}")
    jobs = [(n, s, pl, grasper, pushes) for n in names for pl in placements for s in seed_list]
    n_workers = workers if workers is not None else min(len(jobs), os.cpu_count() or 1)
    t0 = time.perf_counter()

    def report(done: int, r: dict[str, Any]) -> None:
        print(f"[{done}/{len(jobs)}] {r['class']} {r['placement']} seed {r['seed']}: "
              f"{'ok' if r['success'] else 'FAIL ' + r['reason'][:90]}", file=sys.stderr,
              flush=True)

    records = run_jobs(_run_star, jobs, n_workers, report if progress else None)
    out: dict[str, Any] = {"grasper": grasper, "seeds": len(seed_list),
                           "placements": list(placements), "classes": {}}
    for n in names:
        per: dict[str, Any] = {}
        for pl in placements:
            rs = [r for r in records if r["class"] == n and r["placement"] == pl]
            removed: Counter[str] = Counter()
            for r in rs:
                if r["funnel"] and not r["candidates"]:
                    removed.update({k: v for k, v in r["funnel"]["removed"]})
            per[pl] = {"success": sum(r["success"] for r in rs) / len(rs), "n": len(rs),
                       "no_candidate": sum(not r["candidates"] for r in rs),
                       "no_candidate_removed_by": dict(removed.most_common(4)),
                       "failures": [f"seed {r['seed']}: {r['reason']}" for r in rs
                                    if not r["success"]]}
        out["classes"][n] = per
    by_place = {pl: float(np.mean([r["success"] for r in records if r["placement"] == pl]))
                for pl in placements}
    est = [r["estimate_s"] for r in records if r["estimate_s"]]
    out.update(success=float(np.mean([r["success"] for r in records])),
               leaning_successes=sum(r["success"] and r["tilt_deg"] > 5.0 for r in records),
               pushes=sum(r["pushed"] for r in records),
               pushed_successes=sum(r["success"] and r["pushed"] > 0 for r in records),
               success_by_placement=by_place,
               no_candidate_rate=float(np.mean([not r["candidates"] for r in records])),
               min_class_success=min(float(np.mean([r["success"] for r in records
                                                    if r["class"] == n])) for n in names),
               estimate_s_median=float(np.median(est)) if est else 0.0,
               bench_wall_s=time.perf_counter() - t0, workers=n_workers)
    return out
