"""``freegrasp scenes build``: generate scenes until every scenario category is filled.

Scene ``k`` of a build with seed ``S`` uses the seed ``SeedSequence([S, k])``, so a build is
the same whatever the worker count, and an interrupted build resumes: complete scene
folders are read back (their candidate scenarios are stored in ``scene.json``), never
regenerated. Scenes are consumed in id order; each contributes at most one target per
category (Easy / Medium / Hard x without / with ambiguity), three instructions each.
The parquet is written last, atomically: a build without one is unfinished.
"""

from __future__ import annotations

import io
import json
import multiprocessing as mp
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from scenes.errors import DatasetError, FreeGraspError, SceneGenerationError
from scenes.freegraspdata import PARQUET_NAME, Scenario, write_parquet
from scenes.generate import GenerationConfig, generate_scene
from scenes.metagraspnet import atomic_write_bytes, atomic_write_json
from scenes.scene_store import read_scene_json, write_scene_folder
from scenes.views import SceneView, observe

CATEGORIES: tuple[tuple[str, bool], ...] = tuple(
    (d, a) for a in (False, True) for d in ("Easy", "Medium", "Hard"))
MIN_VISIBLE_FRACTION = 0.2  # a person must see enough of a target to describe it
MIN_VISIBLE_PIXELS = 300
MAX_SCENES_PER_SCENARIO = 20


def category_name(difficulty: str, ambiguous: bool) -> str:
    return f"{difficulty} {'with' if ambiguous else 'without'} ambiguity"


def scene_seed(build_seed: int, scene_id: int) -> int:
    """The seed of scene ``scene_id`` in a build seeded ``build_seed``."""
    return int(np.random.SeedSequence([build_seed, scene_id]).generate_state(1)[0])


# ----------------------------------------------------------------------------- one scene


def object_facts(view: SceneView):  # -> list[ObjectFacts]
    """What an annotator sees of each visible object, positions normalised to the bin."""
    from scenes.instructions import ObjectFacts

    b = view.scene.workcell.red_bin
    cx, cy = b.centre
    corners = np.array([[cx + sx * b.inner_x / 2, cy + sy * b.inner_y / 2, b.floor_z]
                        for sx in (-1, 1) for sy in (-1, 1)])
    uv, _ = view.camera.project(corners)
    (u0, v0), (u1, v1) = uv.min(axis=0), uv.max(axis=0)
    facts = []
    for o in view.scene.objects:
        ys, xs = np.nonzero(view.instances == o.instance)
        if len(xs) == 0:
            continue
        centroid = (float(np.clip((xs.mean() - u0) / (u1 - u0), 0, 1)),
                    float(np.clip((ys.mean() - v0) / (v1 - v0), 0, 1)))
        facts.append(ObjectFacts(o.instance, o.class_name, o.colour, centroid,
                                 view.visible_fraction(o.instance), len(xs)))
    return facts


def scenario_candidates(view: SceneView, rng: np.random.Generator) -> list[dict[str, Any]]:
    """At most one target per category, with its first picks and three instructions."""
    from scenes.instructions import generate_instructions

    g = view.graph
    names = view.scene.class_names
    facts = object_facts(view)
    occluders = {i: g.occluders(i) for i in g.ids}
    by_cat: dict[tuple[str, bool], list[int]] = {}
    for f in facts:
        if f.visible_fraction < MIN_VISIBLE_FRACTION or f.area < MIN_VISIBLE_PIXELS:
            continue
        amb = sum(1 for n in names.values() if n == f.class_name) > 1
        by_cat.setdefault((g.difficulty(f.instance).value, amb), []).append(f.instance)
    out = []
    for cat in CATEGORIES:
        ids = by_cat.get(cat, [])
        for target in rng.permutation(ids).tolist() if ids else []:
            try:
                instr = generate_instructions(facts, int(target), occluders, rng, n=3)
            except FreeGraspError:
                continue
            out.append({"target": int(target), "difficulty": cat[0], "ambiguous": cat[1],
                        "first_picks": g.first_picks(int(target)),
                        "grasp_sequence": g.grasp_sequence(int(target)),
                        "instructions": [i.text for i in instr],
                        "styles": [i.style for i in instr]})
            break
    return out


@dataclass(frozen=True)
class SceneJob:
    out: str
    scene_id: int
    seed: int
    config: GenerationConfig


def build_scene(job: SceneJob) -> dict[str, Any]:
    """Generate (or, if already on disk, read back) one scene; return its candidates."""
    root = Path(job.out)
    folder = root / "scenes" / f"scene{job.scene_id}"
    if folder.exists() and (root / "npz_file" / f"{job.scene_id}.npz").exists():
        try:
            d = read_scene_json(folder)
            return {"scene_id": job.scene_id, "scenarios": d["scenarios"], "resumed": True}
        except (DatasetError, KeyError):
            pass  # damaged: regenerate below
    t0 = time.perf_counter()
    try:
        scene = generate_scene(job.seed, job.config)
    except SceneGenerationError as err:
        return {"scene_id": job.scene_id, "scenarios": [], "failed": str(err)}
    view = observe(scene)
    rng = np.random.default_rng([job.seed, 1])
    cands = scenario_candidates(view, rng)
    buf = io.BytesIO()
    np.savez_compressed(buf, instances_objects=view.instances.astype(np.uint8),
                        instances_semantic=view.semantic, occlusion=view.fractions.astype(np.float32),
                        occlusion_objects=view.amodal, object_ids=view.object_ids)
    atomic_write_bytes(root / "npz_file" / f"{job.scene_id}.npz", buf.getvalue())
    write_scene_folder(root / "scenes", job.scene_id, scene, [view], {"scenarios": cands})
    return {"scene_id": job.scene_id, "scenarios": cands, "resumed": False,
            "seconds": time.perf_counter() - t0}


# ----------------------------------------------------------------------------- the build


@dataclass
class BuildReport:
    scenes: int
    resumed: int
    failed: int
    scenarios: int
    seconds: float
    counts: dict[str, int]


def quotas(n_scenarios: int) -> dict[tuple[str, bool], int]:
    """Scenarios per category: n / 6 each, the remainder to the first categories."""
    if n_scenarios <= 0:
        raise DatasetError(f"--scenarios must be positive, got {n_scenarios}")
    q, r = divmod(n_scenarios, len(CATEGORIES))
    return {c: q + (1 if k < r else 0) for k, c in enumerate(CATEGORIES)}


def build_dataset(out: Path, n_scenarios: int, seed: int = 0, workers: int = 1,
                  config: GenerationConfig | None = None,
                  progress: Callable[[str], None] | None = None,
                  ray: str | None = None) -> BuildReport:
    """Build a FreeGraspData-style dataset of ``n_scenarios`` scenarios into ``out``, on
    ``workers`` processes or on a Ray cluster at address ``ray`` (:mod:`scenes.distributed`;
    ``out`` on a file system its nodes share). Scenes are consumed in seed order, so the
    build is the same whatever runs it."""
    out = Path(out)
    if seed < 0:
        raise DatasetError(f"the build seed must be >= 0, got {seed}")
    if workers < 1:
        raise DatasetError(f"workers must be >= 1, got {workers}")
    config = config or GenerationConfig()
    want = quotas(n_scenarios)
    got: dict[tuple[str, bool], list[tuple[int, dict[str, Any]]]] = {c: [] for c in CATEGORIES}
    from scenes.class_ids import CLASS_IDS
    from scenes.environment import machine_description, package_versions, physics_differences
    from scenes.pose_digest import DIGESTS_KEY, build_digests

    meta = {"seed": seed, "scenarios": n_scenarios, "config": config.__dict__,
            "class_ids": CLASS_IDS, "packages": package_versions(),
            "machine": machine_description()}
    meta_path = out / "dataset.json"
    if meta_path.exists():
        try:
            old = json.loads(meta_path.read_bytes())
        except ValueError as err:
            raise DatasetError(f"{meta_path}: not valid JSON ({err}); this folder holds a "
                               "damaged build: remove it or use another --out") from err
        if not isinstance(old, dict):
            raise DatasetError(f"{meta_path}: not a FreeGrasp build description; remove it or "
                               "use another --out")
        if old.get("class_ids", CLASS_IDS) != CLASS_IDS:
            raise DatasetError(f"{meta_path}: written with other class ids than today's "
                               "catalog (scenes/class_ids.py); use another --out")
        if old.get("seed") != seed or old.get("config") != meta["config"]:
            raise DatasetError(f"{out}: holds a build with seed {old.get('seed')} and config "
                               f"{old.get('config')}; use another --out or the same settings")
        changed = physics_differences(old.get("packages"))
        if changed:
            raise DatasetError(f"{out}: was built with other physics packages "
                               f"({'; '.join(changed)}): resumed scenes would not be the "
                               "seed's; use another --out, or install the recorded versions "
                               "(make install uses constraints.txt)")
    atomic_write_json(meta_path, meta)
    max_scenes = MAX_SCENES_PER_SCENARIO * n_scenarios
    t0 = time.perf_counter()
    scenes = resumed = failed = 0

    def full() -> bool:
        return all(len(got[c]) >= want[c] for c in CATEGORIES)

    def consume(res: dict[str, Any]) -> None:
        nonlocal scenes, resumed, failed
        scenes += 1
        resumed += bool(res.get("resumed"))
        failed += "failed" in res
        for cand in res["scenarios"]:
            c = (cand["difficulty"], bool(cand["ambiguous"]))
            if len(got[c]) < want[c]:
                got[c].append((res["scene_id"], cand))
        if progress:
            cells = " ".join(f"{d[0]}{'A' if a else ''} {len(got[(d, a)])}/{want[(d, a)]}"
                             for d, a in CATEGORIES)
            progress(f"scenes {scenes} ({resumed} resumed, {failed} failed) | {cells} | "
                     f"{time.perf_counter() - t0:.0f} s")

    jobs = (SceneJob(str(out), k, scene_seed(seed, k), config) for k in range(max_scenes))
    if ray is not None:
        from scenes.distributed import cluster_cpus, connect

        r = connect(ray)
        remote = r.remote(num_cpus=1)(build_scene)
        window = 2 * cluster_cpus(r)
        refs: deque = deque()
        for job in jobs:
            refs.append(remote.remote(job))
            if len(refs) < window:
                continue
            consume(r.get(refs.popleft()))
            if full():
                break
        while refs and not full():
            consume(r.get(refs.popleft()))
        for ref in refs:
            r.cancel(ref)
    elif workers <= 1:
        for job in jobs:
            consume(build_scene(job))
            if full():
                break
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            pending: deque = deque()
            for job in jobs:
                pending.append(pool.apply_async(build_scene, (job,)))
                if len(pending) < 2 * workers:
                    continue
                consume(pending.popleft().get())
                if full():
                    break
            while pending and not full():
                consume(pending.popleft().get())
            pool.terminate()
    if not full():
        missing = {category_name(*c): want[c] - len(got[c]) for c in CATEGORIES if len(got[c]) < want[c]}
        raise DatasetError(f"{out}: after {scenes} scenes still missing scenarios {missing}")

    rows = []
    for c in CATEGORIES:
        for scene_id, cand in got[c]:
            png = (out / "scenes" / f"scene{scene_id}" / "0_rgb.png").read_bytes()
            for split, text in enumerate(cand["instructions"]):
                rows.append(Scenario(png, scene_id, cand["target"] - 1, text,
                                     tuple(i - 1 for i in cand["first_picks"]), c[0], c[1], str(split)))
    write_parquet(out / PARQUET_NAME, rows)
    # which scenes settled otherwise elsewhere; the scenes consumed, not those a worker
    # had started when the quotas filled
    meta[DIGESTS_KEY] = build_digests(out, range(scenes))
    atomic_write_json(meta_path, meta)
    counts = {category_name(*c): len(got[c]) for c in CATEGORIES}
    return BuildReport(scenes, resumed, failed, len(rows) // 3, time.perf_counter() - t0, counts)

