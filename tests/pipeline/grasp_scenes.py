"""Helpers for the grasping tests: hand-built bin scenes and an independent gripper check."""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial import Delaunay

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


@functools.cache
def gripper_hulls(width: float) -> tuple[tuple[str, Delaunay], ...]:
    """The convex hulls (what PyBullet collides) of the gripper's and wrist's collision
    meshes in the TCP frame at pad opening ``width`` [m]: (kind, hull) with kind
    "fingers" (pads, inner fingers), "linkage" (the rest) or "pad". Forward kinematics by
    yourdfpy on the URDF, independent of the banded envelope the planner uses."""
    import yourdfpy

    from robots.assets import TCP_LINK, combined_urdf_path, gripper_joint_positions
    from robots.gripper_geometry import angle_for_width

    urdf = yourdfpy.URDF.load(str(combined_urdf_path()), build_scene_graph=False,
                              load_meshes=False, build_collision_scene_graph=True,
                              load_collision_meshes=True)
    joints = {j: 0.0 for j in urdf.actuated_joint_names}
    joints.update({k: v for k, v in gripper_joint_positions(angle_for_width(width)).items()
                   if k in joints})
    urdf.update_cfg(joints)
    scene = urdf.collision_scene
    T_tcp = np.linalg.inv(urdf.get_transform(TCP_LINK, collision_geometry=True))
    below_wrist = {"wrist_3_link", "flange", "tool0", "robotiq_coupling"}
    out = []
    for node in scene.graph.nodes_geometry:
        link = scene.graph.transforms.parents.get(node, "")
        if link not in below_wrist and not link.startswith(("gripper_", "left_", "right_")):
            continue
        T, geom = scene.graph[node]
        v = np.asarray(scene.geometry[geom].convex_hull.vertices)
        v = v @ (T_tcp @ T)[:3, :3].T + (T_tcp @ T)[:3, 3]
        kind = ("pad" if link.endswith("_pad") else "fingers" if "inner_finger" in link
                else "linkage")
        out.append((kind, Delaunay(v)))
    return tuple(out)


def gripper_hits(g: GraspCandidate, points: np.ndarray) -> dict[str, int]:
    """Points of ``points`` (M, 3) world [m] inside the executor's gripper at grasp ``g``:
    in a finger (pads, inner fingers), in the linkage (knuckles, outer fingers, base,
    coupling, wrist), and in the closing region (the convex hull of both pads, outside the
    pads themselves). Written from the URDF's meshes, independently of
    ``GripperModel.part_masks``."""
    hulls = _gripper_hits_hulls(g)
    T = np.linalg.inv(g.T_world_tcp)
    local = points @ T[:3, :3].T + T[:3, 3]
    corners = np.vstack([h.points for _, h in hulls])
    near = np.all((local >= corners.min(axis=0)) & (local <= corners.max(axis=0)), axis=1)
    local = local[near]  # only points inside the hulls' bounding box can be inside one
    inside = {kind: np.zeros(len(local), dtype=bool) for kind in ("fingers", "linkage", "pad")}
    for kind, hull in hulls:
        inside[kind] |= hull.find_simplex(local) >= 0
    pads = np.vstack([h.points for kind, h in hulls if kind == "pad"])
    closing = (Delaunay(pads).find_simplex(local) >= 0) & ~inside["pad"]
    return {"fingers": int((inside["fingers"] | inside["pad"]).sum()),
            "linkage": int(inside["linkage"].sum()), "closing": int(closing.sum())}


def _gripper_hits_hulls(g: GraspCandidate) -> tuple[tuple[str, Delaunay], ...]:
    return gripper_hulls(round(float(g.width), 4))


def angle_deg(u: np.ndarray, v: np.ndarray, unsigned: bool = True) -> float:
    c = float(np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v)))
    if unsigned:
        c = abs(c)
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
