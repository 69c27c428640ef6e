"""Training crops for the recognizer, cut from scenes our generator renders.

Scene ``k`` of a set seeded ``S`` uses ``SeedSequence([S, k, RECOGNIZER_STREAM])``, a
stream no dataset build draws from (a build's scene ``k`` is ``SeedSequence([S, k])``), so
a recognizer never trains on a scene it is later evaluated on. Each scene:

* 4-20 objects, random classes, colour variants, sizes and resting poses (the generator);
* a camera preset drawn per scene (640x480, or the D415's 1280x720) and depth noise on
  (``DEPTH_NOISE`` [m at 1 m] and a dropout fraction, both drawn);
* the marks of two localizers, each with the watershed regions seeded by all its marks:
  the ``oracle`` points, and the ``depth`` localizer's, its parts joined by
  ``merge_parts.CROPS_MERGE`` (which asks the recognizer shipped when the crops are cut,
  so a retrain's crops depend on the weights it replaces: the model card names them);
  plus the true visible mask of every marked object, its box jittered. Occluded and partial
  views are included as they come (the oracle marks objects from 5 % visible).

A crop's label is the simulator's instance under the region (its class and colour
variant); a region that no instance covers by half is skipped.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from pipeline.recognize.crops import CropInput, floor_depth_of, make_crop
from pipeline.recognize.labels import COLOURS, class_list

if TYPE_CHECKING:
    from scenes.views import SceneView

RECOGNIZER_STREAM = 0x5EC0  # "reco": keeps training scenes apart from dataset builds
DEPTH_NOISE = (0.0, 0.002)  # [m at 1 m], drawn per scene
DROPOUT = (0.0, 0.01)
D415_SHARE = 0.35
SOURCES = ("oracle", "depth", "truth")
T = TypeVar("T")


def training_scene_seed(seed: int, k: int) -> int:
    return int(np.random.SeedSequence([seed, k, RECOGNIZER_STREAM]).generate_state(1)[0])


@dataclass
class CropSet:
    """Crops with labels: ``images`` (N, C, S, S) uint8, ``scalars`` (N, 4) float32,
    ``classes`` / ``colours`` (N,) indices into the class and colour lists, ``scene`` (N,)
    the scene index ``k`` (for held-out splits by scene), ``source`` (N,) index into
    :data:`SOURCES`, ``visible`` (N,) the object's visible fraction."""

    images: np.ndarray
    scalars: np.ndarray
    classes: np.ndarray
    colours: np.ndarray
    scene: np.ndarray
    source: np.ndarray
    visible: np.ndarray
    class_names: tuple[str, ...]
    colour_names: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.classes)

    def subset(self, keep: np.ndarray) -> CropSet:
        return CropSet(self.images[keep], self.scalars[keep], self.classes[keep],
                       self.colours[keep], self.scene[keep], self.source[keep],
                       self.visible[keep], self.class_names, self.colour_names)

    def save(self, path: Path) -> None:
        np.savez(path, images=self.images, scalars=self.scalars, classes=self.classes,
                 colours=self.colours, scene=self.scene, source=self.source,
                 visible=self.visible, class_names=np.array(self.class_names),
                 colour_names=np.array(self.colour_names))

    @classmethod
    def load(cls, path: Path) -> CropSet:
        with np.load(path, allow_pickle=False) as z:
            return cls(z["images"], z["scalars"], z["classes"], z["colours"], z["scene"],
                       z["source"], z["visible"], tuple(z["class_names"].tolist()),
                       tuple(z["colour_names"].tolist()))

    @classmethod
    def concat(cls, parts: list[CropSet]) -> CropSet:
        first = parts[0]
        return cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                     ("images", "scalars", "classes", "colours", "scene", "source", "visible")),
                   first.class_names, first.colour_names)


def scene_crops(seed: int, k: int) -> CropSet | None:
    """All crops of training scene ``k`` of set ``seed`` (None if the scene failed)."""
    from scenes.camera import Intrinsics
    from scenes.errors import SceneGenerationError
    from scenes.generate import generate_scene
    from scenes.views import default_camera, observe

    s = training_scene_seed(seed, k)
    rng = np.random.default_rng([s, 7])
    try:
        scene = generate_scene(s)
    except SceneGenerationError:
        return None
    preset = "d415" if rng.random() < D415_SHARE else "640x480"
    camera = default_camera(scene.workcell, Intrinsics.preset(preset))
    view = observe(scene, camera, rng=rng, depth_noise=float(rng.uniform(*DEPTH_NOISE)),
                   dropout=float(rng.uniform(*DROPOUT)))
    return view_crops(view, k, rng)


def view_crops(view: SceneView, k: int, rng: np.random.Generator) -> CropSet | None:
    """The crops of one rendered view (see the module docstring), tagged with scene ``k``."""
    from pipeline.localize import DepthLocalizer, OracleLocalizer
    from pipeline.localize.merge_parts import CROPS_MERGE
    from pipeline.segment.watershed import watershed_regions
    from scenes.views import Observation

    obs = Observation.from_view(view)
    fx = view.camera.intrinsics.fx
    floor = floor_depth_of(obs.depth)
    classes = {c: i for i, c in enumerate(class_list())}
    spec = {o.instance: o for o in view.scene.objects}
    rows: list[tuple[CropInput, int, int, int, float]] = []  # crop, class, colour, source, visible

    def add(region: np.ndarray, source: int, jitter: np.random.Generator | None) -> None:
        inst, share = _owner(region, view.instances)
        if inst == 0 or share < 0.5:
            return
        crop = make_crop(obs.rgb, obs.depth, region, fx, floor, jitter=jitter)
        if crop is not None:
            o = spec[inst]
            rows.append((crop, classes[o.class_name], COLOURS.index(o.colour), source,
                         view.visible_fraction(inst)))

    oracle = OracleLocalizer()
    marks = oracle.locate(obs)
    if marks:
        for region in watershed_regions(obs, marks).values():
            add(region, 0, None)
    for inst in oracle.last_instances.values():
        add(view.instances == inst, 2, rng)
    depth_marks = DepthLocalizer(merge=CROPS_MERGE).locate(obs)
    if depth_marks:
        for region in watershed_regions(obs, depth_marks).values():
            add(region, 1, None)
    if not rows:
        return None
    return CropSet(np.stack([r[0].image for r in rows]), np.stack([r[0].scalars for r in rows]),
                   np.array([r[1] for r in rows], np.int16), np.array([r[2] for r in rows], np.int8),
                   np.full(len(rows), k, np.int32), np.array([r[3] for r in rows], np.int8),
                   np.array([r[4] for r in rows], np.float32), class_list(), COLOURS)


def _owner(region: np.ndarray, instances: np.ndarray) -> tuple[int, float]:
    """The instance covering most of ``region`` and the share it covers."""
    ids, counts = np.unique(instances[region], return_counts=True)
    if not len(ids):
        return 0, 0.0
    j = int(np.argmax(counts))
    return int(ids[j]), float(counts[j] / counts.sum())


def _job(args: tuple[int, int]) -> CropSet | None:
    return scene_crops(*args)


def render_scenes(job: Callable[[tuple[int, int]], T | None], jobs: list[tuple[int, int]],
                  workers: int = 1, progress: Callable[[int, int], None] | None = None
                  ) -> list[T]:
    """``job`` of each (seed, k) of ``jobs``, in order (the same for any worker count),
    in ``workers`` spawned processes; the Nones (failed scenes) left out. ``job`` must be
    a module-level function (it is pickled to the workers)."""
    parts: list[T] = []

    def collect(results: Iterator[T | None]) -> None:
        if progress:
            progress(0, len(jobs))
        for done, part in enumerate(results, 1):
            if part is not None:
                parts.append(part)
            if progress:
                progress(done, len(jobs))

    if workers <= 1:
        collect(map(job, jobs))
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            collect(pool.imap(job, jobs, chunksize=2))
    return parts


def build_crops(n_scenes: int, seed: int, workers: int = 1,
                progress: Callable[[int, int], None] | None = None) -> CropSet:
    """Crops of ``n_scenes`` training scenes, in scene order (the same for any worker
    count)."""
    parts = render_scenes(_job, [(seed, k) for k in range(n_scenes)], workers, progress)
    if not parts:
        from scenes.errors import FreeGraspError

        raise FreeGraspError(f"no crops from {n_scenes} training scenes")
    return CropSet.concat(parts)
