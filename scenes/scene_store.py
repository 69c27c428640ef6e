"""A generated scene on disk: MetaGraspNetV2 viewpoint files plus ``scene.json``.

``scene.json`` holds what the simulator needs to rebuild the scene (catalog names,
colours, sizes, world poses, seed), the physical support graph, and the unpruned
per-pair occlusion fractions of each viewpoint. A scene folder is first written as
``scene{S}.partial-{pid}`` and renamed when complete, so readers (which only accept
``scene{S}``) never see half a scene.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

from scenes.camera import Camera
from scenes.errors import DatasetError
from scenes.generate import ObjectSpec, Pose, Scene
from scenes.ground_truth import support_graph
from scenes.metagraspnet import atomic_write_json, write_view
from scenes.physics import Contact
from scenes.views import SceneView

SCENE_JSON_VERSION = 1


def scene_to_json(scene: Scene) -> dict[str, Any]:
    support = support_graph((c.upper, c.lower, c.normal_z) for c in scene.contacts)
    return {
        "version": SCENE_JSON_VERSION,
        "seed": scene.seed,
        "attempts": scene.attempts,
        "settle_time_s": scene.settle_time,
        "objects": [
            {"id": o.instance, "class_name": o.class_name, "colour": o.colour, "size_m": o.size,
             "position_m": list(scene.poses[o.instance].position),
             "quaternion_wxyz": list(scene.poses[o.instance].quaternion)}
            for o in scene.objects
        ],
        "contacts": [{"upper": c.upper, "lower": c.lower, "normal_z": c.normal_z, "force_n": c.force}
                     for c in scene.contacts],
        "support": sorted([int(a), int(b)] for a, b in support.edges),
    }


def scene_from_json(d: dict[str, Any], source: str = "scene.json") -> Scene:
    try:
        objects = tuple(ObjectSpec(int(o["id"]), o["class_name"], o["colour"], float(o["size_m"]))
                        for o in d["objects"])
        poses = {int(o["id"]): Pose(tuple(o["position_m"]), tuple(o["quaternion_wxyz"]))
                 for o in d["objects"]}
        contacts = tuple(Contact(int(c["upper"]), int(c["lower"]), float(c["normal_z"]),
                                 float(c["force_n"])) for c in d.get("contacts", []))
        return Scene(int(d["seed"]), objects, poses, contacts, int(d.get("attempts", 1)),
                     float(d.get("settle_time_s", 0.0)))
    except (KeyError, TypeError, ValueError) as err:
        raise DatasetError(f"{source}: not a FreeGrasp scene description ({err!r})") from err


def write_scene_folder(root: Path, scene_id: int, scene: Scene, views: list[SceneView],
                       extra: dict[str, Any] | None = None) -> Path:
    """Write ``root/scene{scene_id}`` atomically (all files, then one rename)."""
    root = Path(root)
    final = root / f"scene{scene_id}"
    tmp = root / f"scene{scene_id}.partial-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    doc = scene_to_json(scene)
    doc["scene_id"] = scene_id
    doc["views"] = []
    for k, view in enumerate(views):
        write_view(tmp, view, k)
        doc["views"].append({
            "index": k,
            "camera": view.camera.to_json(),
            "object_ids": view.object_ids.tolist(),
            "occlusion_fractions": view.fractions.round(6).tolist(),
        })
    if extra:
        doc.update(extra)
    atomic_write_json(tmp / "scene.json", doc)
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    return final


def read_scene_json(folder: Path) -> dict[str, Any]:
    path = Path(folder) / "scene.json"
    if not path.exists():
        raise DatasetError(f"{path}: file is missing; the scene folder is incomplete")
    try:
        return json.loads(path.read_text())
    except ValueError as err:
        raise DatasetError(f"{path}: not valid JSON ({err})") from err


def load_scene(folder: Path) -> tuple[Scene, list[Camera]]:
    """The Scene (for rebuilding in simulation) and view cameras stored in ``folder``."""
    d = read_scene_json(folder)
    scene = scene_from_json(d, str(Path(folder) / "scene.json"))
    cams = [Camera.from_json(v["camera"]) for v in d.get("views", [])]
    return scene, cams


def load_view(folder: Path, index: int = 0) -> SceneView:
    """The SceneView of viewpoint ``index`` as stored (no re-rendering): images, masks,
    camera and the unpruned fractions from ``scene.json``."""
    import numpy as np

    from scenes.metagraspnet import read_view

    folder = Path(folder)
    d = read_scene_json(folder)
    scene = scene_from_json(d, str(folder / "scene.json"))
    v = read_view(folder, index)
    stored = [sv for sv in d.get("views", []) if int(sv["index"]) == index]
    if not stored or v.amodal is None or v.rgb is None or v.camera is None:
        raise DatasetError(f"{folder}: viewpoint {index} lacks what a FreeGrasp scene stores "
                           "(scene.json view entry, amodal masks, rgb, camera)")
    fractions = np.asarray(stored[0]["occlusion_fractions"], dtype=float)
    return SceneView(scene, v.camera, v.rgb, v.depth, v.instances, v.amodal, v.object_ids,
                     fractions, {})
