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
from scenes.catalog import get_class
from scenes.errors import DatasetError
from scenes.generate import ObjectSpec, Pose, Scene
from scenes.ground_truth import support_graph
from scenes.metagraspnet import atomic_write_json, write_view
from scenes.physics import Contact
from scenes.scene_schema import SCENE_JSON_VERSION, SceneDocument, validate_scene_json
from scenes.views import SceneView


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


def scene_from_json(d: Any, source: str = "scene.json") -> Scene:
    """The Scene described by a parsed ``scene.json``, checked first
    (:func:`scenes.scene_schema.validate_scene_json`: a :class:`DatasetError` names the
    file, the object and the field that is wrong)."""
    return scene_from_document(validate_scene_json(d, source))


def scene_from_document(doc: SceneDocument) -> Scene:
    objects = tuple(ObjectSpec(o.id, get_class(o.class_name).name, o.colour, o.size_m)
                    for o in doc.objects)
    poses = {o.id: Pose(o.position_m, o.unit_quaternion) for o in doc.objects}
    contacts = tuple(Contact(c.upper, c.lower, c.normal_z, c.force_n) for c in doc.contacts)
    return Scene(doc.seed, objects, poses, contacts, doc.attempts, doc.settle_time_s)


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
        return json.loads(path.read_bytes())
    except ValueError as err:  # JSONDecodeError and UnicodeDecodeError
        raise DatasetError(f"{path}: not valid JSON ({err}); regenerate the scene") from err
    except OSError as err:
        raise DatasetError(f"{path}: cannot be read ({err.strerror})") from err


def load_scene(folder: Path) -> tuple[Scene, list[Camera]]:
    """The Scene (for rebuilding in simulation) and view cameras stored in ``folder``."""
    doc = validate_scene_json(read_scene_json(folder), str(Path(folder) / "scene.json"))
    cams = [Camera.from_json(v.camera.model_dump()) for v in doc.views]
    return scene_from_document(doc), cams


def load_view(folder: Path, index: int = 0) -> SceneView:
    """The SceneView of viewpoint ``index`` as stored (no re-rendering): images, masks,
    camera and the unpruned fractions from ``scene.json``."""
    import numpy as np

    from scenes.metagraspnet import read_view

    folder = Path(folder)
    doc = validate_scene_json(read_scene_json(folder), str(folder / "scene.json"))
    scene = scene_from_document(doc)
    v = read_view(folder, index)
    stored = [sv for sv in doc.views if sv.index == index]
    if not stored or v.amodal is None or v.rgb is None or v.camera is None:
        raise DatasetError(f"{folder}: viewpoint {index} lacks what a FreeGrasp scene stores "
                           "(scene.json view entry, amodal masks, rgb, camera)")
    fractions = np.asarray(stored[0].occlusion_fractions, dtype=float)
    if fractions.shape != (len(v.object_ids),) * 2:
        raise DatasetError(f"{folder / 'scene.json'}: views[{index}] has fractions over "
                           f"{fractions.shape[0]} objects, {index}.npz over {len(v.object_ids)}")
    return SceneView(scene, v.camera, v.rgb, v.depth, v.instances, v.amodal, v.object_ids,
                     fractions, {})
