"""RGB-D rendering and per-object ray ground truth by ray casting (open3d / Embree).

One ray per pixel from the optical centre through the pixel centre, with direction
``R_world_cam @ [(u - cx) / fx, (v - cy) / fy, 1]``: the hit parameter ``t`` is then the
depth (z in the camera frame) [m]. The first hit gives colour, depth and the modal
instance map; all hits along the ray give every object's own nearest depth per pixel,
from which amodal masks and pairwise occlusion follow exactly (see ``ground_truth``).

Shading: Lambert with one directional light and ambient term, hard shadows from a second
ray cast towards the light. Colours are per face (sRGB).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import trimesh

from scenes.camera import Camera
from scenes.o3d import open3d as o3d

LIGHT_DIR_WORLD = np.array([0.25, 0.35, 1.0]) / np.linalg.norm([0.25, 0.35, 1.0])
AMBIENT = 0.45
DIFFUSE = 0.6
SHADOW = 0.55  # fraction of the diffuse light that remains in shadow (soft fill light)


@dataclass(frozen=True)
class RenderItem:
    """A mesh to render. ``instance`` 0 is scenery; objects use their 1-based instance id.
    ``vertices_world`` (V, 3) [m], ``faces`` (F, 3), ``face_rgb`` (F, 3) uint8."""

    instance: int
    vertices_world: np.ndarray
    faces: np.ndarray
    face_rgb: np.ndarray

    @classmethod
    def from_mesh(cls, instance: int, mesh: trimesh.Trimesh, rgb: np.ndarray | Sequence[int],
                  T_world_obj: np.ndarray | None = None) -> RenderItem:
        v = np.asarray(mesh.vertices, dtype=float)
        if T_world_obj is not None:
            v = v @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]
        f = np.asarray(mesh.faces, dtype=np.int64)
        rgb_arr = np.asarray(rgb, dtype=np.uint8)
        if rgb_arr.ndim == 1:
            rgb_arr = np.tile(rgb_arr, (len(f), 1))
        return cls(instance, v, f, rgb_arr)


@dataclass(frozen=True)
class Render:
    """What the camera sees. ``rgb`` (H, W, 3) uint8; ``depth`` (H, W) float32 [m], NaN
    where nothing was hit; ``instances`` (H, W) int32 modal instance map (0 = scenery or
    nothing); ``object_depth`` (N, H, W) float32 nearest depth of each object along each
    pixel ray, +inf where the object does not cover the pixel (None unless requested);
    ``object_ids`` (N,) the instance id of each row of ``object_depth``."""

    rgb: np.ndarray
    depth: np.ndarray
    instances: np.ndarray
    object_depth: np.ndarray | None
    object_ids: np.ndarray

    def amodal(self) -> np.ndarray:
        """(N, H, W) bool: each object's full silhouette, ignoring what is in front."""
        if self.object_depth is None:
            raise ValueError("render with layers=True to get amodal masks")
        return np.isfinite(self.object_depth)


def render(camera: Camera, items: Sequence[RenderItem], layers: bool = False) -> Render:
    """Ray-cast ``items`` through ``camera``; ``layers`` also returns per-object depths."""
    k = camera.intrinsics
    H, W = k.height, k.width
    scene = o3d.t.geometry.RaycastingScene()
    geom_instance, face_offsets, colours = [], [0], []
    for it in items:
        scene.add_triangles(o3d.core.Tensor(it.vertices_world.astype(np.float32)),
                            o3d.core.Tensor(it.faces.astype(np.uint32)))
        geom_instance.append(it.instance)
        face_offsets.append(face_offsets[-1] + len(it.faces))
        colours.append(it.face_rgb)
    geom_instance_arr = np.asarray(geom_instance + [0], dtype=np.int32)  # last: miss
    offsets = np.asarray(face_offsets[:-1] + [0], dtype=np.int64)
    all_rgb = np.concatenate(colours + [np.zeros((1, 3), np.uint8)]).astype(np.float32)

    R = camera.T_world_cam[:3, :3]
    dirs = camera.ray_directions_cam().reshape(-1, 3) @ R.T
    origin = np.broadcast_to(camera.position, dirs.shape)
    rays = o3d.core.Tensor(np.hstack([origin, dirs]).astype(np.float32))
    hit = scene.cast_rays(rays)
    t = hit["t_hit"].numpy()
    gid = hit["geometry_ids"].numpy().astype(np.int64)
    miss = ~np.isfinite(t)
    gid = np.where(miss, len(items), gid)
    prim = np.where(miss, 0, hit["primitive_ids"].numpy().astype(np.int64))

    # Shading: normal turned towards the camera, Lambert + shadow ray.
    n = hit["primitive_normals"].numpy().astype(np.float64)
    n_norm = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, n_norm, out=np.zeros_like(n), where=n_norm > 0)
    flip = np.sum(n * dirs, axis=1) > 0
    n[flip] *= -1
    lambert = np.clip(n @ LIGHT_DIR_WORLD, 0.0, 1.0)
    p_hit = origin + dirs * np.where(miss, 0.0, t)[:, None]
    shadow_rays = np.hstack([p_hit + 1e-4 * n, np.broadcast_to(LIGHT_DIR_WORLD, p_hit.shape)])
    lit_idx = np.nonzero(~miss & (lambert > 0))[0]
    in_shadow = np.zeros(len(t), dtype=bool)
    if len(lit_idx):
        occ = scene.test_occlusions(o3d.core.Tensor(shadow_rays[lit_idx].astype(np.float32)))
        in_shadow[lit_idx] = occ.numpy().astype(bool)
    light = AMBIENT + DIFFUSE * lambert * np.where(in_shadow, 1.0 - SHADOW, 1.0)
    base = all_rgb[offsets[gid] + prim]
    rgb = np.clip(base * light[:, None], 0, 255)
    rgb[miss] = 0
    depth = np.where(miss, np.nan, t).astype(np.float32)
    instances = geom_instance_arr[gid]

    object_ids = np.array(sorted({it.instance for it in items if it.instance > 0}), dtype=np.int32)
    object_depth = None
    if layers:
        candidates = _object_pixels(camera, [it for it in items if it.instance > 0])
        object_depth = _object_depths(scene, rays, candidates, geom_instance_arr[:-1],
                                      object_ids, H * W).reshape(len(object_ids), H, W)
    return Render(
        rgb=rgb.reshape(H, W, 3).astype(np.uint8),
        depth=depth.reshape(H, W),
        instances=instances.reshape(H, W).astype(np.int32),
        object_depth=object_depth,
        object_ids=object_ids,
    )


def _object_pixels(camera: Camera, items: Sequence[RenderItem]) -> np.ndarray:
    """Flat indices of the pixels inside any object's projected bounding box."""
    k = camera.intrinsics
    inside = np.zeros((k.height, k.width), dtype=bool)
    for it in items:
        uv, z = camera.project(it.vertices_world)
        if not np.any(z > 0):
            continue
        uv = uv[z > 0]
        u0, v0 = np.floor(uv.min(axis=0)).astype(int) - 1
        u1, v1 = np.ceil(uv.max(axis=0)).astype(int) + 2
        inside[max(v0, 0):max(v1, 0), max(u0, 0):max(u1, 0)] = True
    return np.flatnonzero(inside)


def _object_depths(scene, rays, candidates: np.ndarray, geom_instance: np.ndarray,
                   object_ids: np.ndarray, n_rays: int) -> np.ndarray:
    """(N, n_rays) nearest hit depth of each object along every ray, +inf if none; only
    the ``candidates`` rays (flat indices) are traced."""
    out = np.full((len(object_ids), n_rays), np.inf, dtype=np.float32)
    if len(object_ids) == 0 or len(candidates) == 0:
        return out
    li = scene.list_intersections(rays[o3d.core.Tensor(candidates)])
    ray_ids = candidates[li["ray_ids"].numpy().astype(np.int64)]
    inst = geom_instance[li["geometry_ids"].numpy().astype(np.int64)]
    t = li["t_hit"].numpy().astype(np.float32)
    keep = inst > 0
    row_of = np.full(int(object_ids.max()) + 1, -1, dtype=np.int64)
    row_of[object_ids] = np.arange(len(object_ids))
    flat = row_of[inst[keep]] * n_rays + ray_ids[keep]
    np.minimum.at(out.reshape(-1), flat, t[keep])
    return out
