"""The recognizer's training crops on disk, and their split into train, calibration and
test scenes, for a run on one seed's scenes or on several seeds' together.

A seed's crops are cached once per (scenes, seed) in the ``--data`` folder
(``crops-<scenes>-seed<seed>.npz``, beside a ``.json`` record of how long they took to
render and which recognizer joined their depth parts). A run on several seeds reads each
seed's cache and numbers the scenes of the ``i``-th seed from ``i * scenes``, so scene ids
stay apart; each seed keeps its own split, the one a run on that seed alone draws, so a
seed's test scenes are the same whichever seeds it is trained beside.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pipeline.recognize.training_data import CropSet, build_crops
from pipeline.recognize.weights import RecognizerError, file_sha256, weights_file


@dataclass(frozen=True)
class RenderRecord:
    """How one seed's crops were made: rendering time [s] (0 if not recorded) and the
    sha256 of the recognizer that joined their depth parts ("" if not recorded)."""

    seed: int
    render_s: float
    joined_by: str


def crop_cache(data_dir: Path, scenes: int, seed: int) -> Path:
    """Where the rendered crops of ``scenes`` training scenes of ``seed`` are cached."""
    return data_dir / f"crops-{scenes}-seed{seed}.npz"


def load_or_render(data_dir: Path, scenes: int, seed: int, workers: int,
                   progress: Callable[[int, int], None] | None = None
                   ) -> tuple[CropSet, RenderRecord]:
    """One seed's crops from its cache in ``data_dir``, rendered into it first if absent
    (``workers`` processes; ``progress(done, total)`` per scene)."""
    from scenes.files import atomic_write_json

    cache = crop_cache(data_dir, scenes, seed)
    record_file = cache.with_suffix(".json")
    if not cache.exists():
        t0 = time.perf_counter()
        shipped = weights_file()  # what CROPS_MERGE's recognizer loads
        joining = file_sha256(shipped) if shipped.exists() else ""
        data = build_crops(scenes, seed, workers, progress=progress)
        tmp = cache.with_name(cache.stem + ".partial.npz")
        data.save(tmp)
        tmp.replace(cache)
        atomic_write_json(record_file, {"render_s": round(time.perf_counter() - t0, 1),
                                        "joined_by_sha256": joining})
    else:
        data = CropSet.load(cache)
    try:
        rec = json.loads(record_file.read_bytes())
        record = RenderRecord(seed, float(rec["render_s"]), str(rec.get("joined_by_sha256", "")))
    except (OSError, ValueError, KeyError, TypeError):
        record = RenderRecord(seed, 0.0, "")
    return data, record


def join_seeds(parts: Sequence[CropSet], scenes: int) -> CropSet:
    """The crops of several seeds as one set, the ``i``-th seed's scene ids moved up by
    ``i * scenes``; one seed's crops come back as they are. A part holding a scene index
    of ``scenes`` or more (a cache made for another scene count under this name) is a
    :class:`~pipeline.recognize.weights.RecognizerError`."""
    if len(parts) == 1:
        return parts[0]
    moved = []
    for i, p in enumerate(parts):
        if len(p) and int(p.scene.max()) >= scenes:
            raise RecognizerError(f"crops of scene {int(p.scene.max())} in the cache of "
                                  f"{scenes} scenes of the run's seed number {i + 1}: a cache "
                                  "made with another --scenes under this name; delete it to "
                                  "render it again")
        moved.append(replace(p, scene=(p.scene + i * scenes).astype(np.int32)))
    return CropSet.concat(moved)


def split_scenes(scenes: np.ndarray, held_out: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Masks (train, calibration, test) over crops, by scene: a scene is in one only."""
    ids = np.unique(scenes)
    rng = np.random.default_rng([seed, 3])
    order = rng.permutation(ids)
    n_out = max(2, int(round(held_out * len(ids)))) if len(ids) >= 4 else 0
    cal, test = set(order[: n_out // 2].tolist()), set(order[n_out // 2: n_out].tolist())
    is_cal = np.isin(scenes, list(cal))
    is_test = np.isin(scenes, list(test))
    return ~(is_cal | is_test), is_cal, is_test


def split_seeds(scene: np.ndarray, scenes: int, seeds: Sequence[int], held_out: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Masks (train, calibration, test) over the crops of :func:`join_seeds`: each seed's
    scenes split as :func:`split_scenes` splits that seed's alone."""
    if len(seeds) == 1:
        return split_scenes(scene, held_out, seeds[0])
    masks = [np.zeros(len(scene), bool) for _ in range(3)]
    for i, seed in enumerate(seeds):
        mine = (scene >= i * scenes) & (scene < (i + 1) * scenes)
        for m, part in zip(masks, split_scenes(scene[mine] - i * scenes, held_out, seed)):
            m[mine] = part
    return masks[0], masks[1], masks[2]
