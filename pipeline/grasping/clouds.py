"""Point clouds and height maps for grasp planning, from one RGB-D view and a mask.

``object`` points come from the depth pixels inside the mask; ``scene`` points from every
valid depth pixel in an image crop around the mask, grown by a margin in metres (bins and
neighbours included): the paper's "crop the cloud around the mask (box + margin)". All in
the world frame [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from scenes.camera import Camera
from scenes.errors import FreeGraspError
from scenes.workcell import Bin


@dataclass(frozen=True)
class GraspClouds:
    """``object_points`` (N, 3) inside the mask; ``scene_points`` (M, 3) of the crop with
    ``scene_in_mask`` (exact mask) and ``scene_near_mask`` (mask dilated by a few pixels:
    points that may belong to the target when the mask is a little off); ``pixel_size``
    [m] the footprint of one pixel at the object's median depth. The scene crop is
    subsampled in the image (``build_clouds``); the object cloud is not."""

    object_points: np.ndarray
    scene_points: np.ndarray
    scene_in_mask: np.ndarray
    scene_near_mask: np.ndarray
    pixel_size: float


def build_clouds(depth: np.ndarray, camera: Camera, mask: np.ndarray, margin: float,
                 dilate_px: int = 3, scene_spacing: float = 0.002) -> GraspClouds | None:
    """Object and cropped scene clouds; None when the mask holds no valid depth.

    The object cloud keeps every masked pixel; the scene crop keeps every ``stride``-th
    pixel in both directions, the largest stride whose spacing at the object's median
    depth stays within ``scene_spacing`` [m] (1 at 640x480, 3 at 1280x720 from 0.55 m)."""
    k = camera.intrinsics
    if depth.shape != (k.height, k.width) or mask.shape != depth.shape:
        raise FreeGraspError(f"depth {depth.shape} and mask {mask.shape} must both be "
                             f"{(k.height, k.width)} for this camera")
    mask = mask.astype(bool)
    v, u = np.nonzero(mask)
    if len(v) == 0:
        return None
    z_obj = depth[v, u]
    good = np.isfinite(z_obj) & (z_obj > 0)
    v, u, z_obj = v[good], u[good], z_obj[good].astype(float)
    if len(v) == 0:
        return None
    f = max(k.fx, k.fy)
    pixel = float(np.median(z_obj)) / f
    stride = max(1, int(scene_spacing / pixel))
    pad = int(np.ceil(margin * f / float(z_obj.min())))
    v0, v1 = max(int(v.min()) - pad, 0), min(int(v.max()) + pad + 1, k.height)
    u0, u1 = max(int(u.min()) - pad, 0), min(int(u.max()) + pad + 1, k.width)
    sub = depth[v0:v1:stride, u0:u1:stride]
    vv, uu = np.nonzero(np.isfinite(sub) & (sub > 0))
    zz = sub[vv, uu].astype(float)
    vv, uu = vv * stride + v0, uu * stride + u0
    sub_mask = mask[v0:v1, u0:u1].astype(np.uint8)
    if dilate_px > 0:
        kernel = np.ones((2 * dilate_px + 1, 2 * dilate_px + 1), np.uint8)
        near = cv2.dilate(sub_mask, kernel) > 0
    else:
        near = sub_mask > 0
    in_mask = sub_mask[vv - v0, uu - u0] > 0
    near_mask = near[vv - v0, uu - u0]
    scene = _deproject(camera, uu, vv, zz)
    return GraspClouds(_deproject(camera, u, v, z_obj), scene, in_mask, near_mask, pixel)


def _deproject(camera: Camera, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
    """World points (N, 3) of pixels (u, v) at depths z [m]."""
    k = camera.intrinsics
    p_cam = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=1)
    R, t = camera.T_world_cam[:3, :3], camera.T_world_cam[:3, 3]
    return np.einsum("nk,jk->nj", p_cam, R) + t  # no BLAS threads for 3-wide products


def voxel_representatives(points: np.ndarray, voxel: float) -> np.ndarray:
    """Indices of one point per occupied voxel of size ``voxel`` [m] (the first in scan
    order): a downsampled cloud whose points are real measurements, not centroids."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    q = np.floor(points / voxel).astype(np.int64)
    q -= q.min(axis=0)
    dims = q.max(axis=0) + 1
    keys = (q[:, 0] * dims[1] + q[:, 1]) * dims[2] + q[:, 2]
    _, first = np.unique(keys, return_index=True)
    return np.sort(first)


@dataclass(frozen=True)
class HeightMap:
    """Highest surface [m] per cell of a world xy grid: ``heights[i, j]`` covers
    x in [x0 + i c, x0 + (i+1) c), y in [y0 + j c, ...), c = ``cell``. Cells without points
    hold ``EMPTY`` (unknown space is treated as free, as a model-free collision check does);
    single empty cells inside observed surfaces are filled from their neighbours."""

    x0: float
    y0: float
    cell: float
    heights: np.ndarray

    EMPTY = -1.0e3

    @classmethod
    def build(cls, points: np.ndarray, lo: np.ndarray, hi: np.ndarray, cell: float) -> HeightMap:
        n = np.maximum(np.ceil((hi - lo) / cell).astype(int), 1)
        ij = np.floor((points[:, :2] - lo) / cell).astype(np.int64)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < n[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < n[1])
        flat = np.full(int(n[0] * n[1]), cls.EMPTY)
        np.maximum.at(flat, ij[ok, 0] * n[1] + ij[ok, 1], points[ok, 2])
        h = flat.reshape(int(n[0]), int(n[1])).astype(np.float32)
        grown = cv2.dilate(h, np.ones((3, 3), np.uint8))
        h = np.where(h <= cls.EMPTY, grown, h)
        return cls(float(lo[0]), float(lo[1]), cell, h)

    def lookup(self, xy: np.ndarray) -> np.ndarray:
        """Heights at world points ``xy`` (..., 2); EMPTY outside the grid."""
        i = np.floor((xy[..., 0] - self.x0) / self.cell).astype(np.int64)
        j = np.floor((xy[..., 1] - self.y0) / self.cell).astype(np.int64)
        n0, n1 = self.heights.shape
        inside = (i >= 0) & (i < n0) & (j >= 0) & (j < n1)
        out = np.full(i.shape, self.EMPTY, dtype=np.float32)
        out[inside] = self.heights[i[inside], j[inside]]
        return out


def bin_wall_points(bin_: Bin, lo: np.ndarray, hi: np.ndarray, spacing: float) -> np.ndarray:
    """World points (N, 3) [m] ``spacing`` apart on the inner faces and the top of the
    walls of ``bin_`` (the cell's known geometry) whose xy lies in the box ``lo``..``hi``.

    A camera above the bin sees an inner wall at a grazing angle, or not at all where an
    object stands against it; these points let a model-free check treat the wall as the
    solid it is."""
    cx, cy = bin_.centre
    hx, hy = 0.5 * bin_.inner_x, 0.5 * bin_.inner_y
    z0, z1 = bin_.floor_z, bin_.floor_z + bin_.wall_height
    zs = np.arange(z0, z1 + 1e-9, spacing)
    out = []

    def grid(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        aa, bb = np.meshgrid(a, b, indexing="ij")
        return aa.ravel(), bb.ravel()

    def span(c0: float, c1: float, lo_k: float, hi_k: float) -> np.ndarray:
        a, b = max(c0, lo_k), min(c1, hi_k)
        return np.arange(a, b + 1e-9, spacing) if a <= b else np.zeros(0)

    thick = np.arange(0.0, bin_.wall + 1e-9, spacing)
    for axis, (c, h, oc, oh) in enumerate(((cx, hx, cy, hy), (cy, hy, cx, hx))):
        along = span(oc - oh - bin_.wall, oc + oh + bin_.wall, lo[1 - axis], hi[1 - axis])
        for side in (-1.0, 1.0):
            face = c + side * h
            if not lo[axis] - bin_.wall <= face <= hi[axis] + bin_.wall:
                continue
            t, z = grid(along, zs)  # the inner face
            w, top = grid(along, face + side * thick)  # the top of the wall
            pts = np.concatenate([np.column_stack([np.full(len(t), face), t, z]),
                                  np.column_stack([top, w, np.full(len(w), z1)])])
            if axis == 1:
                pts = pts[:, [1, 0, 2]]
            out.append(pts)
    return np.concatenate(out) if out else np.zeros((0, 3))


def collision_points(clouds: GraspClouds, voxel: float, walls: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What a collision check tests: one scene point per ``voxel`` [m] cell and the
    bin's known ``walls`` (:func:`bin_wall_points`). Returns the points (K, 3), which of
    them are near the mask and inside it (no wall point is either), and the indices of
    the scene points kept (for their labels)."""
    vox = voxel_representatives(clouds.scene_points, voxel)
    unseen = np.zeros(len(walls), dtype=bool)
    return (np.concatenate([clouds.scene_points[vox], walls]),
            np.concatenate([clouds.scene_near_mask[vox], unseen]),
            np.concatenate([clouds.scene_in_mask[vox], unseen]), vox)
