"""Hand-placed scenes for the robot tests (objects set upright on the red bin floor)."""

from __future__ import annotations

import numpy as np

from scenes.catalog import get_class
from scenes.generate import ObjectSpec, Pose, Scene
from scenes.transforms import matrix_to_quat_wxyz, rot_z
from scenes.workcell import Workcell


def placed_scene(objects: list[tuple[str, float, tuple[float, float], float]],
                 workcell: Workcell | None = None) -> Scene:
    """Objects (class, size [m], (x, y) [m], yaw [rad]) standing in their catalog
    orientation on the red bin floor (1 mm above it; the world settles them)."""
    wc = workcell or Workcell.default()
    specs, poses = [], {}
    for k, (cls_name, size, (x, y), yaw) in enumerate(objects, start=1):
        cls = get_class(cls_name)
        spec = ObjectSpec(k, cls.name, cls.colours[0].name, size)
        R = rot_z(yaw)[:3, :3]
        low = float((spec.model().mesh.vertices @ R.T)[:, 2].min())
        specs.append(spec)
        poses[k] = Pose((x, y, wc.red_bin.floor_z - low + 0.001),
                        tuple(float(v) for v in matrix_to_quat_wxyz(R)))
    return Scene(0, tuple(specs), poses, workcell=wc)


def top_grasp(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    """``T_world_tcp`` pointing straight down at (x, y, z), closing direction at ``yaw``."""
    T = rot_z(yaw)
    T[:3, :3] = T[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # z down, x along yaw
    T[:3, 3] = [x, y, z]
    return T
