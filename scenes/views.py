"""A camera view of a scene with its exact ground truth.

``observe(scene)`` renders the top-down RGB-D image and derives from the same rays:
modal masks (``instances``), amodal masks, the unpruned pairwise occlusion fractions,
the pruned acyclic occlusion graph and, per object, visibility and image position.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from scenes.camera import Camera, Intrinsics, add_depth_noise
from scenes.catalog import class_index
from scenes.generate import Scene, scene_render_items
from scenes.ground_truth import (
    PRUNE_FRACTION,
    OcclusionGraph,
    occlusion_fractions,
    occlusion_pixels,
)
from scenes.render import render
from scenes.workcell import Workcell

CAMERA_HEIGHT = 0.55  # optical centre above the table top [m]


def default_camera(workcell: Workcell | None = None, intrinsics: Intrinsics | None = None,
                   height: float = CAMERA_HEIGHT) -> Camera:
    """Top-down camera centred over the red bin, ``height`` [m] above the table.

    The D415 preset's wider field of view needs no other height: the bin then fills
    less of the frame, as in the paper's real setup."""
    workcell = workcell or Workcell.default()
    cx, cy = workcell.red_bin.centre
    return Camera.looking_down(intrinsics or Intrinsics.default_640x480(),
                               np.array([cx, cy, 0.0]), height)


@dataclass(frozen=True)
class SceneView:
    """One RGB-D view with ground truth. Arrays: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W)
    float32 [m] (NaN = none), ``instances`` (H, W) int32 modal ids (0 = background),
    ``amodal`` (N, H, W) bool, ``object_ids`` (N,) ids of the amodal rows, ``fractions``
    (N, N) unpruned F[a, b] (rows/cols in ``object_ids`` order), ``edge_stats`` maps
    (a, b) -> (pixels where a hides b, mean depth gap [m])."""

    scene: Scene
    camera: Camera
    rgb: np.ndarray
    depth: np.ndarray
    instances: np.ndarray
    amodal: np.ndarray
    object_ids: np.ndarray
    fractions: np.ndarray
    edge_stats: dict[tuple[int, int], tuple[int, float]]

    @cached_property
    def graph(self) -> OcclusionGraph:
        return OcclusionGraph.from_fractions(self.object_ids.tolist(), self.fractions)

    @cached_property
    def semantic(self) -> np.ndarray:
        """(H, W) uint16 class index map (``catalog.class_index``; 0 = background)."""
        lut = np.zeros(int(self.instances.max(initial=0)) + 1, dtype=np.uint16)
        for o in self.scene.objects:
            if o.instance < len(lut):
                lut[o.instance] = class_index(o.class_name)
        return lut[self.instances]

    def modal_area(self, instance: int) -> int:
        return int((self.instances == instance).sum())

    def amodal_area(self, instance: int) -> int:
        return int(self.amodal[self._row(instance)].sum())

    def visible_fraction(self, instance: int) -> float:
        a = self.amodal_area(instance)
        return self.modal_area(instance) / a if a else 0.0

    def _row(self, instance: int) -> int:
        rows = np.flatnonzero(self.object_ids == instance)
        if len(rows) == 0:
            raise KeyError(f"object {instance} is not in this view")
        return int(rows[0])


def observe(scene: Scene, camera: Camera | None = None, rng: np.random.Generator | None = None,
            depth_noise: float = 0.0, dropout: float = 0.0) -> SceneView:
    """Render ``scene`` and compute its ground truth. Depth noise (``depth_noise`` [m] at 1 m,
    growing with depth squared) needs ``rng``; the masks and graph stay exact."""
    camera = camera or default_camera(scene.workcell)
    r = render(camera, scene_render_items(scene), layers=True)
    assert r.object_depth is not None
    keep = np.isfinite(r.object_depth).any(axis=(1, 2))  # objects the camera can see at all
    object_depth = r.object_depth[keep]
    ids = r.object_ids[keep]
    F = occlusion_fractions(object_depth)
    stats = {}
    for ia, ib in zip(*np.nonzero(F >= PRUNE_FRACTION)):
        stats[(int(ids[ia]), int(ids[ib]))] = occlusion_pixels(object_depth, int(ia), int(ib))
    depth = r.depth
    if depth_noise > 0 or dropout > 0:
        if rng is None:
            raise ValueError("depth noise needs an rng (np.random.Generator)")
        depth = add_depth_noise(depth, rng, depth_noise, dropout)
    return SceneView(scene, camera, r.rgb, depth, r.instances, np.isfinite(object_depth), ids, F, stats)


@dataclass(frozen=True)
class Observation:
    """What a perception pipeline receives from a world (simulated or a real camera).

    ``rgb`` (H, W, 3) uint8; ``depth`` (H, W) float32 [m], NaN = none; ``camera`` with
    ``T_world_cam``; ``truth`` the exact ground truth when the world is simulated, else
    None (real cameras). Backends that need truth (the ``oracle`` ones) must check it.
    """

    rgb: np.ndarray
    depth: np.ndarray
    camera: Camera
    truth: SceneView | None = None

    @property
    def K(self) -> np.ndarray:
        return self.camera.intrinsics.K

    @property
    def T_world_cam(self) -> np.ndarray:
        return self.camera.T_world_cam

    @classmethod
    def from_view(cls, view: SceneView) -> Observation:
        return cls(view.rgb, view.depth, view.camera, view)

    def without_truth(self) -> Observation:
        """The same images and camera, no ground truth: what a real camera gives."""
        return self if self.truth is None else Observation(self.rgb, self.depth, self.camera)
