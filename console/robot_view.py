"""The UR5e + 2F-85 in the viser scene, animated from the executor's joint states.

The combined URDF (:func:`robots.assets.combined_urdf_path`) is loaded with yourdfpy;
:class:`viser.extras.ViserUrdf` draws it under ``/robot`` (base at the world origin). Its
actuated joints are the six arm joints and the gripper's ``finger_joint``; yourdfpy moves
the mimic joints (``robots.assets.GRIPPER_MIMIC``) with the driver, so the fingers stay
consistent with PyBullet's gear constraints.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import viser

from robots.assets import (
    ARM_JOINT_NAMES,
    GRIPPER_DRIVER_JOINT,
    combined_urdf_path,
    default_cache_dir,
)
from scenes.files import atomic_write_bytes


def cfg_from_joint_state(actuated: tuple[str, ...], q: np.ndarray, gripper: float,
                         names: tuple[str, ...] = ARM_JOINT_NAMES) -> np.ndarray:
    """The URDF configuration (in ``actuated`` order) of arm joints ``q`` (in ``names``
    order) [rad] and gripper driver angle ``gripper`` [rad]; unknown joints stay 0."""
    by_name = dict(zip(names, np.asarray(q, float).tolist()))
    by_name[GRIPPER_DRIVER_JOINT] = float(gripper)
    return np.array([by_name.get(n, 0.0) for n in actuated])


MESH_KEEP = 0.2
"""Share of each visual mesh's triangles the browser gets (open3d quadric decimation): the
UR5e + 2F-85 visuals have 145k triangles (6.3 MB per copy sent to every tab); a fifth of
them looks the same at the console's scale."""
MIN_TRIANGLES = 120


def _colour_of(mesh: Any) -> np.ndarray:
    """The RGBA (uint8) a mesh is drawn in: its material's main colour, else its visual's."""
    visual = getattr(mesh, "visual", None)
    material = getattr(visual, "material", None)
    for source in (material, visual):
        c = getattr(source, "main_color", None)
        if c is not None:
            return np.asarray(c, np.uint8)
    return np.array([180, 180, 180, 255], np.uint8)


def simplify_meshes(urdf: Any, keep: float = MESH_KEEP, cache_dir: Path | None = None) -> int:
    """Replace ``urdf``'s visual meshes (its yourdfpy scene) by decimated copies holding
    ``keep`` of their triangles (at least :data:`MIN_TRIANGLES`), in one flat colour each;
    primitives stay. Returns the triangle count after.

    The decimation (about 0.8 s of every console start) is kept in ``cache_dir`` (default
    :func:`robots.assets.default_cache_dir`) under a name that carries the combined URDF's
    content hash, ``keep`` and open3d's version, so a later start reads it instead; a cache
    file that cannot be read, or that names other meshes, is decimated again and rewritten."""
    import trimesh

    meshes = {name: mesh for name, mesh in urdf.scene.geometry.items()
              if not isinstance(mesh, trimesh.primitives.Primitive) and hasattr(mesh, "faces")}
    path = _cache_path(keep, cache_dir)
    decimated = _read_decimated(path)
    if decimated is None or set(decimated) != set(meshes):
        decimated = {name: (*_decimate(mesh, keep), _colour_of(mesh))
                     for name, mesh in meshes.items()}
        _write_decimated(path, decimated)
    total = 0
    for name, (vertices, faces, rgba) in decimated.items():
        plain = trimesh.Trimesh(vertices, faces, process=False)
        plain.visual = trimesh.visual.ColorVisuals(
            plain, face_colors=np.tile(rgba, (len(faces), 1)))
        urdf.scene.geometry[name] = plain
        total += len(faces)
    return total


def _decimate(mesh: Any, keep: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices [m] and triangles of ``mesh`` decimated to ``keep`` of its triangles."""
    import open3d as o3d
    import trimesh

    plain = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), process=True)
    target = max(MIN_TRIANGLES, int(len(plain.faces) * keep))
    if len(plain.faces) <= target:
        return np.asarray(plain.vertices, float), np.asarray(plain.faces, np.int64)
    o = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(plain.vertices),
                                  o3d.utility.Vector3iVector(plain.faces))
    o = o.simplify_quadric_decimation(target)
    return np.asarray(o.vertices, float), np.asarray(o.triangles, np.int64)


def _cache_path(keep: float, cache_dir: Path | None) -> Path:
    from importlib.metadata import version  # importing open3d itself takes 0.8 s

    key = f"{combined_urdf_path().stem}-{keep:g}-{MIN_TRIANGLES}-o3d{version('open3d')}"
    return (cache_dir or default_cache_dir()) / f"visuals-{key}.npz"


Decimated = dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]
"""Mesh name -> (vertices (n, 3) [m], triangles (m, 3), RGBA uint8)."""


def _read_decimated(path: Path) -> Decimated | None:
    """The meshes cached in ``path``; None when it is missing or unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            names = [str(n) for n in z["names"]]
            return {n: (z[f"v{k}"], z[f"f{k}"], z[f"c{k}"]) for k, n in enumerate(names)}
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def _write_decimated(path: Path, meshes: Decimated) -> None:
    arrays: dict[str, np.ndarray] = {"names": np.array(list(meshes))}
    for k, (v, f, c) in enumerate(meshes.values()):
        arrays.update({f"v{k}": v, f"f{k}": f, f"c{k}": c})
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    with contextlib.suppress(OSError):  # a read-only cache folder: decimate again next time
        atomic_write_bytes(path, buf.getvalue())


class RobotView:
    """The robot model in ``server``'s scene; :meth:`show` moves it."""

    def __init__(self, server: viser.ViserServer, root: str = "/robot",
                 colour: tuple[float, float, float, float] | None = None,
                 keep: float = MESH_KEEP) -> None:
        """``colour``: one RGBA (0..1) for every mesh instead of the URDF's (a ghost);
        ``keep``: the share of the meshes' triangles sent (1: the full meshes)."""
        import yourdfpy
        from viser.extras import ViserUrdf

        urdf = yourdfpy.URDF.load(str(combined_urdf_path()), load_meshes=True,
                                  build_scene_graph=True, load_collision_meshes=False,
                                  build_collision_scene_graph=False)
        self.triangles = simplify_meshes(urdf, keep) if keep < 1.0 else None
        self.urdf = ViserUrdf(server, urdf_or_path=urdf, root_node_name=root,
                              mesh_color_override=colour)
        self.actuated = tuple(self.urdf.get_actuated_joint_names())
        self._lock = threading.Lock()
        self.updates = 0
        self.last_update = 0.0
        self.times: list[float] = []

    def show(self, q: np.ndarray, gripper: float, names: tuple[str, ...] = ARM_JOINT_NAMES) -> None:
        """Pose the model: arm joints ``q`` [rad] (``names`` order), driver ``gripper`` [rad]."""
        cfg = cfg_from_joint_state(self.actuated, q, gripper, names)
        with self._lock:
            self.urdf.update_cfg(cfg)
            self.updates += 1
            self.last_update = time.perf_counter()
            if len(self.times) < 100_000:
                self.times.append(self.last_update)
