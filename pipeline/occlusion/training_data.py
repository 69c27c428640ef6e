"""Training pairs for the learned occlusion estimator, from scenes our generator renders.

Scene ``k`` of a set seeded ``S`` uses ``SeedSequence([S, k, OCCLUSION_STREAM])``, a stream
no dataset build (``SeedSequence([S, k])``), recognizer training (its own stream) or
benchmark draws from. Each scene:

* half the time 20 objects (the full bins the targets are about), else the generator's
  4-20; random classes, sizes and resting poses;
* the default camera, depth noise on a third of the scenes (``DEPTH_NOISE`` [m at 1 m]);
* perceived as a step is, without truth, by the default pipeline (watershed regions, the
  shipped recognizer) with each of :data:`SOURCES`' localizers: the ``oracle`` points (the
  paper's GT localization) and the ``depth`` marks; the pairs of each
  (:func:`pipeline.occlusion.pairs.pair_inputs`).

A pair's label is read after perception, from the simulator: ``fraction`` is the share of
b's silhouette that a hides, ``F[a, b]``, for the objects under the two marks' points (0
when either mark is on no object or both are on the same one).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.occlusion.pairs import pair_inputs

if TYPE_CHECKING:
    from pipeline.step import Pipeline
    from scenes.views import SceneView

OCCLUSION_STREAM = 0x0CC1  # "occl": keeps these scenes apart from builds and other training
DEPTH_NOISE = (0.0, 0.002)  # [m at 1 m], drawn per noisy scene
NOISY_SHARE = 1 / 3
FULL_SHARE = 0.5
SOURCES = ("oracle", "depth")
POSITIVE = 0.02  # a pair is an edge to learn when a hides at least this share of b
RIGHT = 0.0  # an estimated edge is right when a hides more than this (bench occlusion)
DUE = 0.05  # recall counts the edges hiding at least this (bench occlusion)


def training_scene_seed(seed: int, k: int) -> int:
    return int(np.random.SeedSequence([seed, k, OCCLUSION_STREAM]).generate_state(1)[0])


@dataclass
class PairSet:
    """Labelled ordered pairs: ``images`` (N, C, S, S) uint8, ``scalars`` (N, n) float32,
    ``fraction`` (N,) float32 (the label, see the module docstring), ``scene`` (N,) the
    scene index ``k`` (splits are by scene), ``source`` (N,) index into :data:`SOURCES`,
    ``view`` (N,) a running index of the (scene, source) view the pair is from."""

    images: np.ndarray
    scalars: np.ndarray
    fraction: np.ndarray
    scene: np.ndarray
    source: np.ndarray
    view: np.ndarray

    def __len__(self) -> int:
        return len(self.fraction)

    def subset(self, keep: np.ndarray) -> PairSet:
        return PairSet(*(getattr(self, f.name)[keep] for f in fields(self)))

    def save(self, path: Path) -> None:
        np.savez(path, **{f.name: getattr(self, f.name) for f in fields(self)})

    @classmethod
    def load(cls, path: Path) -> PairSet:
        with np.load(path, allow_pickle=False) as z:
            return cls(*(z[f.name] for f in fields(cls)))

    @classmethod
    def concat(cls, parts: list[PairSet]) -> PairSet:
        return cls(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)))


@lru_cache(maxsize=len(SOURCES))
def _pipeline(localizer: str) -> Pipeline:
    from pipeline.backends import BackendChoice

    return BackendChoice(localizer=localizer).build(grasper=False)


def view_pairs(view: SceneView, k: int, sources: tuple[str, ...] = SOURCES,
               pipelines: Callable[[str], Any] = _pipeline) -> PairSet | None:
    """The labelled pairs of one rendered view, tagged with scene ``k`` (None if none)."""
    from pipeline.evaluation.localization import mark_owners
    from scenes.views import Observation

    obs = Observation.from_view(view)
    ids = [int(i) for i in view.object_ids.tolist()]
    index = {o: j for j, o in enumerate(ids)}
    parts = []
    for s, name in enumerate(sources):
        seen = pipelines(name).perceive(obs)
        if len(seen.marks) < 2:
            continue
        blind = obs.without_truth()
        inputs = pair_inputs(blind.rgb, blind.depth, seen.regions, obs.camera.intrinsics.fx)
        if not len(inputs):
            continue
        owner = mark_owners(view, seen.marks)  # truth, read only for the labels
        frac = np.zeros(len(inputs), np.float32)
        for j, (a, b) in enumerate(inputs.pairs.tolist()):
            oa, ob = owner.get(a, 0), owner.get(b, 0)
            if oa and ob and oa != ob and oa in index and ob in index:
                frac[j] = view.fractions[index[oa], index[ob]]
        n = len(inputs)
        parts.append(PairSet(inputs.images, inputs.scalars, frac, np.full(n, k, np.int32),
                             np.full(n, s, np.int8), np.full(n, 2 * k + s, np.int32)))
    return PairSet.concat(parts) if parts else None


def scene_pairs(seed: int, k: int) -> PairSet | None:
    """The pairs of training scene ``k`` of set ``seed`` (None if the scene failed)."""
    from scenes.errors import SceneGenerationError
    from scenes.generate import generate_scene
    from scenes.views import observe

    s = training_scene_seed(seed, k)
    rng = np.random.default_rng([s, 11])
    full = rng.random() < FULL_SHARE
    try:
        scene = generate_scene(s, n_objects=20 if full else None)
    except SceneGenerationError:
        return None
    noisy = rng.random() < NOISY_SHARE
    view = observe(scene, rng=rng, depth_noise=float(rng.uniform(*DEPTH_NOISE)) if noisy else 0.0)
    return view_pairs(view, k)


def _job(args: tuple[int, int]) -> PairSet | None:
    import torch

    torch.set_num_threads(1)
    return scene_pairs(*args)


def build_pairs(n_scenes: int, seed: int, workers: int = 1, first: int = 0,
                progress: Callable[[int, int], None] | None = None) -> PairSet:
    """Pairs of training scenes ``first`` .. ``first + n_scenes - 1``, in scene order (the
    same for any worker count)."""
    from pipeline.recognize.training_data import render_scenes

    parts = render_scenes(_job, [(seed, k) for k in range(first, first + n_scenes)],
                          workers, progress)
    if not parts:
        from scenes.errors import FreeGraspError

        raise FreeGraspError(f"no occlusion pairs from {n_scenes} training scenes")
    return PairSet.concat(parts)
