"""Locate a scene in any supported dataset layout and draw it with ``scenes.show``."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from scenes.errors import DatasetError
from scenes.freegraspdata import FreeGraspDataset
from scenes.ground_truth import OcclusionGraph
from scenes.metagraspnet import atomic_write_bytes, read_view
from scenes.scene_store import read_scene_json
from scenes.show import compose


def graph_from_npz_occlusion(occlusion: np.ndarray, ids: list[int]) -> OcclusionGraph:
    """The graph stored in a FreeGraspData ``occlusion`` array (N, N): a MetaGraspNet order
    matrix (values in {-1, 0, 1}; ``M[i, j] == -1``: j+1 occludes i+1) or, as ours
    writes it, occlusion fractions ``F[a, b]`` over ``ids`` (pruned at 1 %)."""
    M = np.asarray(occlusion, dtype=float)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise DatasetError(f"occlusion array has shape {M.shape}; expected a square matrix")
    if np.isin(M, (-1.0, 0.0, 1.0)).all() and (M < 0).any():
        edges = [(int(j + 1), int(i + 1)) for i, j in zip(*np.nonzero(M == -1))]
        return OcclusionGraph.from_edges(range(1, M.shape[0] + 1), edges)
    return OcclusionGraph.from_fractions(ids, M)


def show_scene(root: Path, scene_id: int, out: Path, target: int | None = None,
               view: str = "0") -> Path:
    """Draw scene ``scene_id`` of the dataset at ``root`` into the PNG ``out``."""
    root = Path(root)
    names: dict[int, str] = {}
    first: tuple[int, ...] = ()
    ours = root / "scenes" / f"scene{scene_id}"
    mgn = root / f"scene{scene_id}"
    if ours.exists() or mgn.exists():
        folder = ours if ours.exists() else mgn
        v = read_view(folder, view)
        if v.rgb is None:
            raise DatasetError(f"{folder}: {view}_rgb.png is missing; nothing to draw")
        rgb, instances, graph = v.rgb, v.instances, v.graph
        if (folder / "scene.json").exists():
            d = read_scene_json(folder)
            names = {int(o["id"]): o["class_name"] for o in d["objects"]}
            stored = [sv for sv in d.get("views", []) if str(sv["index"]) == view]
            if stored:  # label edges with the stored fractions (same pruned graph)
                graph = OcclusionGraph.from_fractions(stored[0]["object_ids"],
                                                      np.asarray(stored[0]["occlusion_fractions"]))
            if target is None and d.get("scenarios"):
                target = int(d["scenarios"][0]["target"])
    else:
        ds = FreeGraspDataset(root)
        rows = [r for r in ds if r.scene_id == scene_id]
        if not rows:
            raise DatasetError(f"{root}: no scene {scene_id}; scenes: {ds.scene_ids[:20]}...")
        masks = ds.masks(scene_id)
        rgb, instances = rows[0].image(), masks.instances
        ids = sorted(set(np.unique(instances).tolist()) - {0})
        if masks.occlusion is None:
            raise DatasetError(f"{root / 'npz_file'}/{scene_id}.npz has no occlusion array")
        graph = graph_from_npz_occlusion(masks.occlusion, ids)
        if target is None:
            target = rows[0].target_instance
            first = rows[0].first_pick_instances
    if target is not None and target not in graph.ids:
        raise DatasetError(f"scene {scene_id} has no object {target}; its objects are "
                           f"{sorted(graph.ids)}")
    if target is not None and not first:
        first = tuple(graph.first_picks(target)) if target in graph.ids else ()
    img = compose(rgb, instances, graph, names, target, first)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise DatasetError("PNG encoding failed")
    atomic_write_bytes(Path(out), buf.tobytes())
    return Path(out)
