"""Helpers for the grasping tests: hand-built bin scenes and an independent gripper check."""

from __future__ import annotations

import numpy as np

from pipeline.grasping import GripperModel
from pipeline.records import GraspCandidate, Mask
from scenes.catalog import get_class
from scenes.generate import ObjectSpec, Pose, Scene
from scenes.views import Observation, SceneView, default_camera, observe
from scenes.workcell import Workcell

BIN = Workcell.default().red_bin


def resting(instance: int, cls: str, size: float, xy: tuple[float, float], yaw_deg: float,
            ) -> tuple[ObjectSpec, Pose]:
    """Object ``instance`` of class ``cls`` lying on the red bin's floor, at ``xy`` offset
    [m] from the bin centre, turned ``yaw_deg`` about world z (its builder's pose)."""
    c = get_class(cls)
    model = c.build(size, c.colours[0])
    z = BIN.floor_z - float(model.mesh.bounds[0][2]) + 1e-4
    yaw = np.radians(yaw_deg)
    pos = (BIN.centre[0] + xy[0], BIN.centre[1] + xy[1], z)
    return ObjectSpec(instance, cls, c.colours[0].name, size), Pose(pos, (np.cos(yaw / 2), 0.0, 0.0,
                                                                           np.sin(yaw / 2)))


def extents(cls: str, size: float) -> np.ndarray:
    """Axis-aligned extents (3,) [m] of a built object in its own frame."""
    c = get_class(cls)
    return c.build(size, c.colours[0]).extents


def view_of(*objects: tuple[ObjectSpec, Pose], rng: np.random.Generator | None = None,
            depth_noise: float = 0.0, dropout: float = 0.0) -> SceneView:
    scene = Scene(0, tuple(o for o, _ in objects), {o.instance: p for o, p in objects})
    return observe(scene, default_camera(scene.workcell), rng, depth_noise, dropout)


def observation_and_mask(view: SceneView, instance: int = 1) -> tuple[Observation, Mask]:
    return Observation.from_view(view), Mask(view.instances == instance, instance)


def world_points(view: SceneView, instances: tuple[int, ...] | None = None) -> np.ndarray:
    """Full-resolution world points of the view, optionally only of some instances."""
    pts, uv = view.camera.depth_to_points(view.depth)
    if instances is None:
        return pts
    ids = view.instances[uv[:, 1], uv[:, 0]]
    return pts[np.isin(ids, instances)]


def gripper_hits(g: GraspCandidate, points: np.ndarray, gripper: GripperModel) -> dict[str, int]:
    """Points inside the exact (ungrown) finger boxes, linkage box and closing region of
    grasp ``g``, written out independently of ``GripperModel.part_masks``."""
    R, o = g.T_world_grasp[:3, :3], g.T_world_grasp[:3, 3]
    local = (points - o) @ R
    x, y, z = local[:, 0], np.abs(local[:, 1]), np.abs(local[:, 2])
    tip, back = g.depth, g.depth - gripper.finger_length
    half = g.width / 2
    fingers = ((x >= back) & (x <= tip) & (y >= half) & (y <= half + gripper.finger_thickness)
               & (z <= gripper.pad_width / 2))
    linkage = ((x < back) & (x >= back - gripper.palm_length)
               & (y <= half + gripper.linkage_thickness) & (z <= gripper.palm_width / 2))
    closing = (x >= back) & (x <= tip) & (y < half) & (z <= gripper.pad_width / 2)
    return {"fingers": int(fingers.sum()), "linkage": int(linkage.sum()),
            "closing": int(closing.sum())}


def angle_deg(u: np.ndarray, v: np.ndarray, unsigned: bool = True) -> float:
    c = float(np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v)))
    if unsigned:
        c = abs(c)
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
