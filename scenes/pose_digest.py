"""Which scenes of two builds settled otherwise: per-scene digests of the settled poses.

Two machines with the same package pins can settle one seed's objects in other places
(PyBullet's contact solver is chaotic, and a CPU's float rounding is enough to tip it),
and then every figure measured on the build moves. The parquet's sha256 says *that* two
builds differ; the digests say *which* scenes do, without the other build's folder:
:func:`build_dataset` records one per scene in ``dataset.json`` (``scene_digests``), and
``freegrasp scenes compare A B`` lists the scenes whose digests differ, with how far their
objects moved where both folders hold the scene files.

A digest is the sha256 (first :data:`DIGEST_HEX` hex digits) of every object's id, class,
colour and position rounded to :data:`ROUND_MM` millimetres (world frame), in id order.
Float noise far below a millimetre leaves it alone; a position within noise of a
rounding boundary can flip it, which the displacement (when both folders are there) shows
as a scene that "differs" by well under a millimetre.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from scenes.errors import DatasetError

ROUND_MM = 1.0
"""Positions are rounded to this many millimetres before hashing."""
DIGEST_HEX = 12
DIGESTS_KEY = "scene_digests"


def scene_pose_digest(objects: Iterable[Mapping[str, Any]]) -> str:
    """The digest of one scene's settled objects (``scene.json``'s ``objects`` entries:
    ``id``, ``class_name``, ``colour``, ``position_m``)."""
    rows = []
    for o in sorted(objects, key=lambda o: int(o["id"])):
        mm = np.round(np.asarray(o["position_m"], float) * 1000.0 / ROUND_MM).astype(int)
        rows.append(f"{int(o['id'])} {o['class_name']} {o.get('colour', '')} "
                    f"{mm[0]} {mm[1]} {mm[2]}")
    return hashlib.sha256("\n".join(rows).encode()).hexdigest()[:DIGEST_HEX]


def _scene_folders(build: Path) -> dict[int, Path]:
    root = Path(build) / "scenes"
    out = {}
    for folder in root.glob("scene*") if root.is_dir() else ():
        suffix = folder.name[len("scene"):]
        if suffix.isdigit() and (folder / "scene.json").is_file():
            out[int(suffix)] = folder
    return dict(sorted(out.items()))


def _objects(folder: Path) -> list[dict[str, Any]]:
    from scenes.scene_store import read_scene_json

    doc = read_scene_json(folder)
    try:
        return list(doc["objects"])
    except (KeyError, TypeError) as err:
        raise DatasetError(f"{folder / 'scene.json'}: has no objects list; regenerate the "
                           "scene") from err


def build_digests(build: Path, scene_ids: Iterable[int] | None = None) -> dict[str, str]:
    """Digest of every scene folder under ``build/scenes``, or of those of ``scene_ids``
    that have one (keys: scene ids as strings, JSON's object keys)."""
    folders = _scene_folders(build)
    keep = folders.keys() if scene_ids is None else set(scene_ids) & folders.keys()
    return {str(k): scene_pose_digest(_objects(folders[k])) for k in sorted(keep)}


def _read_meta(build: Path) -> tuple[Path, dict[str, Any]]:
    build = Path(build)
    meta_path = build if build.suffix == ".json" else build / "dataset.json"
    if not meta_path.is_file():
        raise DatasetError(f"{meta_path}: missing; give a build folder made by "
                           "`freegrasp scenes build` or its dataset.json")
    try:
        meta = json.loads(meta_path.read_bytes())
    except ValueError as err:
        raise DatasetError(f"{meta_path}: not valid JSON ({err})") from err
    if not isinstance(meta, dict):
        raise DatasetError(f"{meta_path}: not a FreeGrasp build description")
    return meta_path, meta


def recorded_digests(build: Path) -> dict[str, str]:
    """The digests a build recorded in its ``dataset.json`` (``build`` is the folder or the
    file), or, for a build made before they were recorded, those of its scene folders."""
    return _digests(*_read_meta(build))


def _digests(meta_path: Path, meta: dict[str, Any]) -> dict[str, str]:
    digests = meta.get(DIGESTS_KEY)
    if digests is None:  # a build made before they were recorded: its folders say
        folders = build_digests(meta_path.parent)
        if not folders:
            raise DatasetError(f"{meta_path}: records no {DIGESTS_KEY} (a build made before "
                               "they were) and no scene folders lie beside it; compare the "
                               "build folders instead")
        return folders
    if not isinstance(digests, dict) or not all(isinstance(v, str) for v in digests.values()):
        raise DatasetError(f"{meta_path}: {DIGESTS_KEY} is not a map of scene id to digest")
    return {str(k): v for k, v in digests.items()}


@dataclass
class SceneDifference:
    """A scene whose digests differ; ``max_mm`` (the largest displacement of an object,
    millimetres) and ``moved`` (objects displaced more than :data:`ROUND_MM`) are known
    only when both builds' folders hold the scene (else None)."""

    scene_id: int
    max_mm: float | None = None
    moved: int | None = None
    objects: int | None = None


@dataclass
class BuildComparison:
    common: int
    only_a: list[int] = field(default_factory=list)
    only_b: list[int] = field(default_factory=list)
    differ: list[SceneDifference] = field(default_factory=list)

    @property
    def same(self) -> bool:
        return not self.differ

    def to_json(self) -> dict[str, Any]:
        return {"common": self.common, "differ": len(self.differ),
                "only_a": len(self.only_a), "only_b": len(self.only_b),
                "scenes": [d.__dict__ for d in self.differ]}


def displacement(a: list[Mapping[str, Any]], b: list[Mapping[str, Any]]
                 ) -> tuple[float, int, int]:
    """(largest displacement [mm], objects moved more than ROUND_MM, objects) between the
    same scene's objects in two builds, matched by id; an object in one only counts as
    moved by infinity."""
    pa = {int(o["id"]): np.asarray(o["position_m"], float) for o in a}
    pb = {int(o["id"]): np.asarray(o["position_m"], float) for o in b}
    d = [float(np.linalg.norm(pa[k] - pb[k])) * 1000.0 if k in pa and k in pb else float("inf")
         for k in sorted(pa.keys() | pb.keys())]
    return max(d, default=0.0), sum(x > ROUND_MM for x in d), len(d)


def compare_builds(a: Path, b: Path) -> BuildComparison:
    """Scene by scene, which of two builds' scenes settled otherwise (``a``, ``b``: build
    folders or their ``dataset.json``, built with the same seed and generator settings)."""
    (pa, ma), (pb, mb) = _read_meta(a), _read_meta(b)
    for key in ("seed", "config"):
        if key in ma and key in mb and ma[key] != mb[key]:
            raise DatasetError(f"{pa} and {pb}: built with other {key}s ({ma[key]} and "
                               f"{mb[key]}), so their scenes are other scenes; compare two "
                               "builds of one seed and settings")
    da, db = _digests(pa, ma), _digests(pb, mb)
    common = sorted(da.keys() & db.keys(), key=int)
    out = BuildComparison(len(common), sorted(int(k) for k in da.keys() - db.keys()),
                          sorted(int(k) for k in db.keys() - da.keys()))
    fa = _scene_folders(Path(a)) if Path(a).is_dir() else {}
    fb = _scene_folders(Path(b)) if Path(b).is_dir() else {}
    for k in common:
        if da[k] == db[k]:
            continue
        sid = int(k)
        diff = SceneDifference(sid)
        if sid in fa and sid in fb:
            diff.max_mm, diff.moved, diff.objects = displacement(_objects(fa[sid]),
                                                                 _objects(fb[sid]))
        out.differ.append(diff)
    return out
