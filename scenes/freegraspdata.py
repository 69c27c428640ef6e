"""FreeGraspData scenarios: the parquet of the paper's dataset, written and read.

Columns (exact names of the published data, ``ambiguious`` misspelled there):
``image`` (PNG bytes; the published files may hold a ``{"bytes": ...}`` struct),
``sceneId`` (int), ``queryObjId`` (0-based target id), ``annotation`` (the instruction),
``groundTruthObjIds`` (comma-separated 0-based ids of the acceptable first picks),
``difficulty`` ("Easy"/"Medium"/"Hard"), ``ambiguious`` (bool), ``split`` ("0"/"1"/"2",
which of the three instructions).

A dataset folder holds the parquet and ``npz_file/{sceneId}.npz`` (``instances_objects``
1-based modal ids, ``instances_semantic``, ``occlusion``, ``occlusion_objects``). Ours
also has ``scenes/scene{S}/`` with MetaGraspNetV2 viewpoint files and ``scene.json``.
"""

from __future__ import annotations

import io
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from scenes.errors import DatasetError
from scenes.metagraspnet import atomic_write_bytes, decode_png, load_npz

COLUMNS = ("image", "sceneId", "queryObjId", "annotation", "groundTruthObjIds", "difficulty",
           "ambiguious", "split")
PARQUET_NAME = "freegraspdata.parquet"
DIFFICULTIES = ("Easy", "Medium", "Hard")


class RowOutOfRange(DatasetError, IndexError):
    """A row index past the end of a dataset; the message gives the valid range."""


@dataclass(frozen=True)
class Scenario:
    """One evaluation row. Ids here are 0-based as in the parquet; ``target_instance`` and
    ``first_pick_instances`` give the 1-based ids of ``instances_objects``."""

    image_png: bytes
    scene_id: int
    target: int
    annotation: str
    ground_truth: tuple[int, ...]
    difficulty: str
    ambiguous: bool
    split: str

    @property
    def target_instance(self) -> int:
        return self.target + 1

    @property
    def first_pick_instances(self) -> tuple[int, ...]:
        return tuple(i + 1 for i in self.ground_truth)

    @property
    def category(self) -> str:
        return f"{self.difficulty} {'with' if self.ambiguous else 'without'} ambiguity"

    def image(self) -> np.ndarray:
        return decode_png(self.image_png, f"scene {self.scene_id} image")


def write_parquet(path: Path, rows: Sequence[Scenario]) -> None:
    """Write scenarios as a FreeGraspData parquet, atomically."""
    table = pa.table({
        "image": pa.array([r.image_png for r in rows], type=pa.binary()),
        "sceneId": pa.array([r.scene_id for r in rows], type=pa.int64()),
        "queryObjId": pa.array([r.target for r in rows], type=pa.int64()),
        "annotation": pa.array([r.annotation for r in rows], type=pa.string()),
        "groundTruthObjIds": pa.array([",".join(map(str, r.ground_truth)) for r in rows], type=pa.string()),
        "difficulty": pa.array([r.difficulty for r in rows], type=pa.string()),
        "ambiguious": pa.array([r.ambiguous for r in rows], type=pa.bool_()),
        "split": pa.array([r.split for r in rows], type=pa.string()),
    })
    buf = io.BytesIO()
    pq.write_table(table, buf)
    atomic_write_bytes(path, buf.getvalue())


def read_parquet(path: Path) -> list[Scenario]:
    """Read a FreeGraspData parquet (ours or the published one)."""
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path}: file is missing")
    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as err:
        raise DatasetError(f"{path}: not a readable parquet file ({err})") from err
    missing = [c for c in COLUMNS if c not in table.column_names]
    if missing:
        raise DatasetError(f"{path}: missing columns {missing}; a FreeGraspData parquet has "
                           f"{list(COLUMNS)} (found {table.column_names})")
    cols = {c: table.column(c).to_pylist() for c in COLUMNS}
    rows = []
    for k in range(table.num_rows):
        try:
            img = cols["image"][k]
            if isinstance(img, dict):
                img = img.get("bytes")
            gt = str(cols["groundTruthObjIds"][k]).strip()
            annotation = cols["annotation"][k]
            if not isinstance(annotation, str) or not annotation.strip():
                raise ValueError(f"annotation (the instruction) is {annotation!r}; every row "
                                 "needs one")
            rows.append(Scenario(
                image_png=bytes(img or b""),
                scene_id=int(cols["sceneId"][k]),
                target=int(cols["queryObjId"][k]),
                annotation=annotation,
                ground_truth=tuple(int(float(x)) for x in gt.replace(" ", "").split(",") if x),
                difficulty=str(cols["difficulty"][k]),
                ambiguous=_as_bool(cols["ambiguious"][k]),
                split=str(cols["split"][k]),
            ))
        except (TypeError, ValueError) as err:
            raise DatasetError(f"{path}: row {k} is malformed ({err})") from err
        r = rows[-1]
        if r.target < 0 or any(i < 0 for i in r.ground_truth) or not r.ground_truth:
            raise DatasetError(f"{path}: row {k} has queryObjId {r.target} and "
                               f"groundTruthObjIds {cols['groundTruthObjIds'][k]!r}; both are "
                               "0-based object ids, at least one first pick")
        if r.difficulty not in DIFFICULTIES:
            raise DatasetError(f"{path}: row {k} has difficulty {rows[-1].difficulty!r}; "
                               f"expected one of {DIFFICULTIES}")
    return rows


def _as_bool(v: object) -> bool:
    if isinstance(v, str):
        return v.strip().lower() in ("true", "1", "yes")
    return bool(v)


@dataclass(frozen=True)
class SceneMasks:
    """Per-scene arrays of ``npz_file/{sceneId}.npz``: modal ids (H, W), semantic (H, W) or
    None, amodal (N, H, W) or None, ``occlusion`` as stored (or None)."""

    instances: np.ndarray
    semantic: np.ndarray | None
    amodal: np.ndarray | None
    occlusion: np.ndarray | None

    def mask(self, instance: int) -> np.ndarray:
        return self.instances == instance


class FreeGraspDataset:
    """A FreeGraspData folder: the parquet (``freegraspdata.parquet`` or any ``*.parquet``
    found under the folder) and ``npz_file/``. Works for ours and for the published data."""

    def __init__(self, root: Path):
        self.root = Path(root)
        if not self.root.exists():
            raise DatasetError(f"{self.root}: dataset folder does not exist")
        self.parquet_paths = self._find_parquets()
        self.rows: list[Scenario] = [r for p in self.parquet_paths for r in read_parquet(p)]
        if not self.rows:
            raise DatasetError(f"{self.root}: {', '.join(p.name for p in self.parquet_paths)} "
                               "holds no rows; nothing to evaluate or show")

    def _find_parquets(self) -> list[Path]:
        own = self.root / PARQUET_NAME
        if own.exists():
            return [own]
        found = sorted(self.root.rglob("*.parquet"))
        if not found:
            raise DatasetError(f"{self.root}: no FreeGraspData parquet found "
                               f"(expected {PARQUET_NAME} or data/*.parquet)")
        return found

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, k: int) -> Scenario:
        if not -len(self.rows) <= k < len(self.rows):
            raise RowOutOfRange(f"{self.root}: row {k} out of range; the dataset has "
                                f"{len(self.rows)} rows (0..{len(self.rows) - 1})")
        return self.rows[k]

    def __iter__(self) -> Iterator[Scenario]:
        return iter(self.rows)

    @cached_property
    def scene_ids(self) -> list[int]:
        return sorted({r.scene_id for r in self.rows})

    def masks(self, scene_id: int) -> SceneMasks:
        """The arrays of ``npz_file/{scene_id}.npz``."""
        d = load_npz(self.root / "npz_file" / f"{scene_id}.npz", ("instances_objects",))
        return SceneMasks(d["instances_objects"].astype(np.int32), d.get("instances_semantic"),
                          d["occlusion_objects"].astype(bool) if "occlusion_objects" in d else None,
                          d.get("occlusion"))

    def object_ids(self, scene_id: int) -> set[int]:
        """1-based ids of the objects of scene ``scene_id`` in ``npz_file/``: those of the
        modal map, and every amodal row (an object may be hidden entirely)."""
        m = self.masks(scene_id)
        ids = set(np.unique(m.instances).tolist()) - {0}
        if m.amodal is not None:
            ids |= set(range(1, len(m.amodal) + 1))
        return {int(i) for i in ids}

    def check_rows(self, indices: Sequence[int] | None = None, limit: int = 5) -> None:
        """Every row's (or the rows ``indices``') target and first picks are objects of its
        scene (``npz_file/``); else a DatasetError listing the first ``limit`` bad rows."""
        bad: list[str] = []
        ids: dict[int, set[int]] = {}
        for k in range(len(self.rows)) if indices is None else indices:
            r = self[k]
            if r.scene_id not in ids:
                ids[r.scene_id] = self.object_ids(r.scene_id)
            known = ids[r.scene_id]
            missing = sorted({r.target_instance, *r.first_pick_instances} - known)
            if missing:
                bad.append(f"row {k} (scene {r.scene_id}): objects {[i - 1 for i in missing]} "
                           f"(0-based) are not in the scene, which has 0..{max(known, default=0) - 1}")
        if bad:
            more = f" and {len(bad) - limit} more" if len(bad) > limit else ""
            raise DatasetError(f"{self.root}: " + "; ".join(bad[:limit]) + more)

    def counts(self) -> dict[str, int]:
        """Rows per category ("Easy without ambiguity", ...)."""
        out: dict[str, int] = {}
        for r in self.rows:
            out[r.category] = out.get(r.category, 0) + 1
        return out
