"""MetaGraspNetV2 viewpoint files: write ours, read ours and the real dataset's.

Per viewpoint ``V`` in a scene folder ``scene{S}/``:

- ``{V}_rgb.png``
- ``{V}.npz``: ``depth`` [cm] float32 (NaN = none), ``instances_objects`` (H, W) modal ids
  (0 = background), ``instances_semantic`` (H, W) class ids, ``occlusion_objects``
  (N, H, W) amodal masks; ours add ``object_ids`` (N,), the id of each amodal row (without
  it, row k is object k + 1).
- ``{V}_order.csv``: N x N; ``M[i, j] == -1`` means object j + 1 occludes object i + 1.
- ``{V}_order.json``: per object ``id``, ``occlusion`` (hidden fraction 0-1), ``children``
  it occludes and ``parents`` occluding it, each ``{id, depth_diff [cm], edge_size [px]}``
  (parent id 0 = none), ``total_covered_edge`` and ``layer``. Ours: ``edge_size`` is the
  area where the parent hides the child, ``depth_diff`` the mean depth gap there,
  ``layer`` the longest occluder chain above the object.
- ``{V}_camera_params.json``: ``fx``, ``fy`` (real data adds ``cx``, ``cy``); ours add
  ``cx``, ``cy``, ``width``, ``height`` and ``T_world_cam``.

The order files hold the pruned graph. Every file is written atomically.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from scenes.camera import Camera, Intrinsics
from scenes.errors import DatasetError
from scenes.files import atomic_write_bytes, atomic_write_json
from scenes.ground_truth import OcclusionGraph
from scenes.views import SceneView

# ----------------------------------------------------------------------------- atomic IO


def encode_png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise DatasetError("PNG encoding failed")
    return buf.tobytes()


def decode_png(data: bytes, source: str) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise DatasetError(f"{source}: not a readable image")
    return img[..., ::-1].copy()


# ----------------------------------------------------------------------------- writing


def order_matrix(ids: list[int], graph: OcclusionGraph) -> np.ndarray:
    """MetaGraspNet order matrix over objects 1..max(ids): M[i, j] = -1 if j+1 occludes i+1."""
    n = max(ids, default=0)
    M = np.zeros((n, n))
    for a, b, _ in graph.edges():
        M[b - 1, a - 1] = -1.0
    return M


def order_json(view: SceneView) -> dict[str, Any]:
    g = view.graph
    out: dict[str, Any] = {}
    for i in view.object_ids.tolist():
        def rel(a: int, b: int) -> dict[str, float]:
            px, gap = view.edge_stats.get((a, b), (0, 0.0))
            return {"depth_diff": gap * 100.0, "edge_size": float(px)}

        children = [{"id": c, **rel(i, c)} for c in g.occluded_by(i)]
        parents = [{"id": p, **rel(p, i)} for p in g.occluders(i)]
        out[str(i)] = {
            "id": i,
            "occlusion": round(1.0 - view.visible_fraction(i), 6),
            "children": children,
            "parents": parents or [{"id": 0, "depth_diff": 0.0, "edge_size": 0.0}],
            "total_covered_edge": float(sum(c["edge_size"] for c in children)),
            "layer": g.depth(i),
        }
    return out


def write_view(folder: Path, view: SceneView, index: int = 0) -> None:
    """Write viewpoint ``index`` of ``view`` into ``folder`` as MetaGraspNetV2 files."""
    folder = Path(folder)
    ids = view.object_ids.tolist()
    atomic_write_bytes(folder / f"{index}_rgb.png", encode_png(view.rgb))
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        depth=(view.depth * 100.0).astype(np.float32),
        instances_objects=view.instances.astype(np.uint8 if max(ids, default=0) < 256 else np.int32),
        instances_semantic=view.semantic,
        occlusion_objects=view.amodal.astype(bool),
        object_ids=np.asarray(ids, dtype=np.int32),
    )
    atomic_write_bytes(folder / f"{index}.npz", buf.getvalue())
    csv = io.StringIO()
    np.savetxt(csv, order_matrix(ids, view.graph), delimiter=",", fmt="%.18e")
    atomic_write_bytes(folder / f"{index}_order.csv", csv.getvalue().encode())
    atomic_write_json(folder / f"{index}_order.json", order_json(view))
    k = view.camera.intrinsics
    atomic_write_json(folder / f"{index}_camera_params.json", {
        "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width, "height": k.height,
        "T_world_cam": view.camera.T_world_cam.tolist(),
    })


# ----------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class ViewData:
    """A viewpoint read back from disk (ours or the real dataset's).

    ``depth`` (H, W) [m], NaN = none; ``instances`` (H, W) modal ids; ``semantic`` class
    ids or None; ``amodal`` (N, H, W) bool or None (real scenes may lack it) with
    ``object_ids`` naming its rows; ``graph`` from the order file; ``occlusion`` the
    hidden fraction per object from the order JSON (None without one); ``camera`` is
    posed when the file has ``T_world_cam``, else at the identity."""

    folder: Path
    view: str
    rgb: np.ndarray | None
    depth: np.ndarray
    instances: np.ndarray
    semantic: np.ndarray | None
    amodal: np.ndarray | None
    object_ids: np.ndarray
    graph: OcclusionGraph
    occlusion: dict[int, float] | None
    camera: Camera | None

    def visible_fraction(self, instance: int) -> float:
        """Modal over amodal area when amodal masks exist, else 1 - order-file occlusion."""
        if self.amodal is not None:
            row = int(np.flatnonzero(self.object_ids == instance)[0])
            area = int(self.amodal[row].sum())
            return float((self.instances == instance).sum()) / area if area else 0.0
        if self.occlusion is not None:
            return 1.0 - self.occlusion.get(instance, 0.0)
        return 1.0


def read_order(folder: Path, view: str) -> tuple[OcclusionGraph, dict[int, float] | None]:
    """The occlusion graph of viewpoint ``view`` from its order CSV (and JSON if present);
    the two must agree."""
    folder = Path(folder)
    csv_path, json_path = folder / f"{view}_order.csv", folder / f"{view}_order.json"
    csv_edges: set[tuple[int, int]] | None = None
    n = 0
    if csv_path.exists():
        try:
            M = np.loadtxt(csv_path, delimiter=",", ndmin=2)
        except ValueError as err:
            raise DatasetError(f"{csv_path}: not a numeric CSV matrix ({err})") from err
        if M.size and M.shape[0] != M.shape[1]:
            raise DatasetError(f"{csv_path}: order matrix must be square, got {M.shape}")
        n = M.shape[0] if M.size else 0
        csv_edges = {(int(j + 1), int(i + 1)) for i, j in zip(*np.nonzero(M == -1))}
    occlusion = None
    json_edges: set[tuple[int, int]] | None = None
    ids: set[int] = set(range(1, n + 1))
    if json_path.exists():
        try:
            d = json.loads(json_path.read_text())
            occlusion = {int(k): float(v.get("occlusion", 0.0)) for k, v in d.items()}
            json_edges = {(int(p["id"]), int(k)) for k, v in d.items() for p in v["parents"]
                          if int(p["id"]) != 0}
        except (ValueError, KeyError, TypeError, AttributeError) as err:
            raise DatasetError(f"{json_path}: not a MetaGraspNet order file ({err!r})") from err
        ids |= set(occlusion)
    if csv_edges is None and json_edges is None:
        raise DatasetError(f"{folder}: viewpoint {view} has no {csv_path.name} or {json_path.name}")
    if csv_edges is not None and json_edges is not None and csv_edges != json_edges:
        diff = sorted(csv_edges ^ json_edges)
        raise DatasetError(f"{folder}: {csv_path.name} and {json_path.name} disagree on edges {diff}")
    edges = csv_edges if csv_edges is not None else json_edges
    assert edges is not None
    return OcclusionGraph.from_edges(sorted(ids), sorted(edges)), occlusion


def load_npz(path: Path, required: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Load an npz fully, with errors naming the file and what is wrong."""
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path}: file is missing")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as err:
        raise DatasetError(f"{path}: corrupt or not an npz archive ({err}); rebuild or re-download it") from err
    missing = [k for k in required if k not in data]
    if missing:
        raise DatasetError(f"{path}: missing arrays {missing} (has {sorted(data)})")
    return data


def read_view(folder: Path, view: str | int = 0) -> ViewData:
    """Read viewpoint ``view`` of a MetaGraspNetV2-style scene folder."""
    folder, view = Path(folder), str(view)
    data = load_npz(folder / f"{view}.npz", ("depth", "instances_objects"))
    depth = data["depth"].astype(np.float32) / 100.0
    instances = data["instances_objects"].astype(np.int32)
    if depth.shape != instances.shape:
        raise DatasetError(f"{folder / f'{view}.npz'}: depth {depth.shape} and "
                           f"instances_objects {instances.shape} differ in shape")
    amodal = data.get("occlusion_objects")
    if amodal is not None:
        amodal = amodal.astype(bool)
        if amodal.ndim != 3 or amodal.shape[1:] != instances.shape:
            raise DatasetError(f"{folder / f'{view}.npz'}: occlusion_objects has shape "
                               f"{amodal.shape}, expected (N, {instances.shape[0]}, {instances.shape[1]})")
    if "object_ids" in data:
        object_ids = data["object_ids"].astype(np.int32)
    else:
        n = amodal.shape[0] if amodal is not None else int(instances.max(initial=0))
        object_ids = np.arange(1, n + 1, dtype=np.int32)
    graph, occlusion = read_order(folder, view)
    mask_ids = set(np.unique(instances).tolist()) - {0}
    if amodal is not None:
        mask_ids |= {int(i) for i, a in zip(object_ids, amodal) if a.any()}
    order_ids = set(graph.ids)
    if not mask_ids <= order_ids or (amodal is not None and set(object_ids.tolist()) != order_ids):
        raise DatasetError(
            f"{folder}: object ids in {view}_order files {sorted(order_ids)} don't match the "
            f"masks in {view}.npz {sorted(mask_ids)}")
    rgb = None
    rgb_path = folder / f"{view}_rgb.png"
    if rgb_path.exists():
        rgb = decode_png(rgb_path.read_bytes(), str(rgb_path))
    camera = _read_camera(folder / f"{view}_camera_params.json", instances.shape)
    return ViewData(folder, view, rgb, depth, instances, data.get("instances_semantic"), amodal,
                    object_ids, graph, occlusion, camera)


def _read_camera(path: Path, shape: tuple[int, ...]) -> Camera | None:
    if not path.exists():
        return None
    try:
        d = json.loads(path.read_text())
        h, w = int(d.get("height", shape[0])), int(d.get("width", shape[1]))
        k = Intrinsics(w, h, float(d["fx"]), float(d["fy"]), float(d.get("cx", w / 2)),
                       float(d.get("cy", h / 2)))
        return Camera(k, np.asarray(d.get("T_world_cam", np.eye(4)), dtype=float))
    except (ValueError, KeyError, TypeError) as err:
        raise DatasetError(f"{path}: not a camera parameter file ({err!r})") from err


def scene_folders(root: Path) -> list[Path]:
    """Complete-looking ``scene{S}`` folders under ``root`` (sorted by S); half-written
    ``scene{S}.partial-*`` folders are skipped."""
    root = Path(root)
    out = [p for p in root.iterdir() if p.is_dir() and p.name.startswith("scene")
           and p.name[5:].isdigit()]
    return sorted(out, key=lambda p: int(p.name[5:]))


def viewpoints(folder: Path) -> list[str]:
    """Viewpoint names that have an order file in ``folder``."""
    names = {p.name.split("_order")[0] for p in Path(folder).glob("*_order.*")}
    return sorted(names, key=lambda s: (not s.isdigit(), int(s) if s.isdigit() else 0, s))
