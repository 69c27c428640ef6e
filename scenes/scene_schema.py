"""The schema of ``scene.json``, checked whenever a scene is loaded.

A scene file comes from our generator, but it may have been edited, truncated or written
by someone else; what the simulator builds from it must be physically meaningful. The
checks, each failing with a :class:`~scenes.errors.DatasetError` that names the file, the
object and the field:

* ``seed``: an integer >= 0; ``version``: at most :data:`SCENE_JSON_VERSION`;
* ``objects``: 1 to :data:`MAX_SCENE_OBJECTS` entries, each with a unique integer
  ``id`` >= 1, a catalog ``class_name`` and one of its ``colour`` names, a ``size_m``
  inside the class's size range [m], a finite ``position_m`` (x, y, z) [m] within
  :data:`MAX_COORDINATE_M` of the robot base, and a unit ``quaternion_wxyz``;
* ``contacts``: instance ids of the scene (0 is the workcell), finite normal and force;
* ``views``: a camera (positive sizes and focal lengths, a rigid ``T_world_cam``), object
  ids of the scene, and a square matrix of occlusion fractions in [0, 1] over them;
* ``scenarios`` (dataset builds): targets and first picks among the scene's objects.

Unknown keys are ignored, so files written by an older FreeGrasp still load.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictStr,
    ValidationError,
    model_validator,
)

from scenes.catalog import get_class
from scenes.errors import CatalogError, DatasetError
from scenes.limits import MAX_SCENE_OBJECTS

SCENE_JSON_VERSION = 1
MAX_COORDINATE_M = 5.0  # |x|, |y|, |z| of an object in the world frame [m]
SIZE_TOLERANCE_M = 1e-4  # sizes are stored rounded to 0.1 mm
UNIT_TOLERANCE = 1e-3  # |1 - |q|| accepted (stored quaternions are rounded), then normalised
RIGID_TOLERANCE = 1e-4  # |R^T R - I| of a camera rotation

Finite = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Coordinate = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-MAX_COORDINATE_M,
                                    le=MAX_COORDINATE_M)]
Fraction = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0, le=1.0)]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0.0)]
InstanceId = Annotated[int, Field(strict=True, ge=1)]


class _Entry(BaseModel):
    model_config = ConfigDict(extra="ignore", frozen=True)


class ObjectEntry(_Entry):
    """One object: instance id, catalog class and colour, longest extent [m], world pose."""

    id: InstanceId
    class_name: StrictStr
    colour: StrictStr
    size_m: Positive
    position_m: tuple[Coordinate, Coordinate, Coordinate]
    quaternion_wxyz: tuple[Finite, Finite, Finite, Finite]

    @model_validator(mode="after")
    def _physical(self) -> ObjectEntry:
        try:
            cls = get_class(self.class_name)
            cls.colour(self.colour)
        except CatalogError as err:
            raise ValueError(str(err)) from None
        lo, hi = cls.size_range
        if not lo - SIZE_TOLERANCE_M <= self.size_m <= hi + SIZE_TOLERANCE_M:
            raise ValueError(f"size_m {self.size_m} m is outside the {cls.name!r} class's "
                             f"range {lo:.3f}..{hi:.3f} m")
        norm = math.hypot(*self.quaternion_wxyz)  # no overflow warning for 1e308
        if abs(norm - 1.0) > UNIT_TOLERANCE:
            raise ValueError(f"quaternion_wxyz {list(self.quaternion_wxyz)} has norm {norm:.4g}; "
                             "a rotation needs a unit quaternion (w, x, y, z)")
        return self

    @property
    def unit_quaternion(self) -> tuple[float, float, float, float]:
        n = math.hypot(*self.quaternion_wxyz)
        w, x, y, z = (c / n for c in self.quaternion_wxyz)
        return (w, x, y, z)


class ContactEntry(_Entry):
    """``upper`` rests on ``lower`` (instance ids, 0 = the workcell)."""

    upper: Annotated[int, Field(strict=True, ge=0)]
    lower: Annotated[int, Field(strict=True, ge=0)]
    normal_z: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-1.0, le=1.0)]
    force_n: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0)]


class CameraEntry(_Entry):
    """Pinhole intrinsics [px] and ``T_world_cam`` (4x4, camera to world, a rigid motion)."""

    width: Annotated[int, Field(strict=True, ge=1, le=16384)]
    height: Annotated[int, Field(strict=True, ge=1, le=16384)]
    fx: Positive
    fy: Positive
    cx: Finite
    cy: Finite
    T_world_cam: tuple[tuple[Finite, Finite, Finite, Finite], tuple[Finite, Finite, Finite, Finite],
                       tuple[Finite, Finite, Finite, Finite], tuple[Finite, Finite, Finite, Finite]]

    @model_validator(mode="after")
    def _rigid(self) -> CameraEntry:
        T = np.asarray(self.T_world_cam, dtype=float)
        R = T[:3, :3]
        with np.errstate(all="ignore"):  # 1e308 entries overflow: not rigid either way
            rigid = bool(np.abs(R.T @ R - np.eye(3)).max() <= RIGID_TOLERANCE
                         and np.linalg.det(R) > 0
                         and np.abs(T[3] - [0, 0, 0, 1]).max() <= RIGID_TOLERANCE)
        if not rigid:
            raise ValueError("T_world_cam is not a rigid transform (rotation must be "
                             "orthonormal with determinant +1, last row 0 0 0 1)")
        return self


class ViewEntry(_Entry):
    """One viewpoint: its camera, the objects it holds, fractions ``F[a, b]`` over them."""

    index: Annotated[int, Field(strict=True, ge=0)]
    camera: CameraEntry
    object_ids: list[InstanceId]
    occlusion_fractions: list[list[Fraction]]

    @model_validator(mode="after")
    def _square(self) -> ViewEntry:
        n = len(self.object_ids)
        if len(set(self.object_ids)) != n:
            raise ValueError(f"object_ids {self.object_ids} repeat an id")
        if len(self.occlusion_fractions) != n or any(len(r) != n for r in self.occlusion_fractions):
            raise ValueError(f"occlusion_fractions must be {n}x{n} (one row and column per "
                             "object id)")
        return self


class ScenarioEntry(_Entry):
    """A candidate scenario of a dataset build: target, first picks, three instructions."""

    target: InstanceId
    difficulty: Literal["Easy", "Medium", "Hard"]
    ambiguous: StrictBool
    first_picks: list[InstanceId] = Field(min_length=1)
    grasp_sequence: list[InstanceId] = Field(default_factory=list)
    instructions: list[StrictStr] = Field(min_length=1)
    styles: list[StrictStr] = Field(default_factory=list)


class SceneDocument(_Entry):
    """A whole ``scene.json`` (see the module docstring for what is checked)."""

    version: Annotated[int, Field(strict=True, ge=1, le=SCENE_JSON_VERSION)] = SCENE_JSON_VERSION
    seed: Annotated[int, Field(strict=True, ge=0)]
    attempts: Annotated[int, Field(strict=True, ge=1)] = 1
    settle_time_s: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0)] = 0.0
    objects: list[ObjectEntry] = Field(min_length=1, max_length=MAX_SCENE_OBJECTS)
    contacts: list[ContactEntry] = Field(default_factory=list)
    views: list[ViewEntry] = Field(default_factory=list)
    scenarios: list[ScenarioEntry] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> SceneDocument:
        ids = [o.id for o in self.objects]
        seen: set[int] = set()
        for k, i in enumerate(ids):
            if i in seen:
                raise ValueError(f"objects[{k}]: id {i} is used by another object; ids must "
                                 "be unique")
            seen.add(i)
        for k, c in enumerate(self.contacts):
            for end in (c.upper, c.lower):
                if end and end not in seen:
                    raise ValueError(f"contacts[{k}]: object {end} is not in the scene "
                                     f"(ids {sorted(seen)})")
        for k, v in enumerate(self.views):
            extra = sorted(set(v.object_ids) - seen)
            if extra:
                raise ValueError(f"views[{k}].object_ids: {extra} are not objects of the scene")
        for k, s in enumerate(self.scenarios or ()):
            extra = sorted({s.target, *s.first_picks, *s.grasp_sequence} - seen)
            if extra:
                raise ValueError(f"scenarios[{k}]: objects {extra} are not in the scene")
        return self


def validate_scene_json(d: Any, source: str = "scene.json") -> SceneDocument:
    """Check a parsed ``scene.json``; raise :class:`DatasetError` naming ``source``, the
    object (by list index and id) and the field that is wrong."""
    if not isinstance(d, Mapping):
        raise DatasetError(f"{source}: not a FreeGrasp scene description (the top level must "
                           f"be a JSON object, got {type(d).__name__})")
    objects = d.get("objects")
    if isinstance(objects, list) and len(objects) > MAX_SCENE_OBJECTS:
        raise DatasetError(f"{source}: {len(objects)} objects; a scene holds at most "
                           f"{MAX_SCENE_OBJECTS}")
    try:
        return SceneDocument.model_validate(d)
    except ValidationError as err:
        raise DatasetError(f"{source}: {describe_errors(err, d)}") from None


def describe_errors(err: ValidationError, doc: Mapping[str, Any], limit: int = 3) -> str:
    """The first ``limit`` problems of ``err`` as "objects[3] (id 4).position_m[1]: ..."."""
    parts = []
    for e in err.errors()[:limit]:
        where = _where(e["loc"], doc)
        parts.append(f"{where}: {_message(e)}" if where else _message(e))
    more = err.error_count() - limit
    return "; ".join(parts) + (f" (and {more} more)" if more > 0 else "")


def _message(e: Any) -> str:
    msg = str(e["msg"]).removeprefix("Value error, ")
    if e["type"] in ("missing", "extra_forbidden"):
        return msg.lower()
    value = e.get("input")
    shown = repr(value)
    if len(shown) > 60:
        shown = shown[:57] + "..."
    return f"{msg} (got {shown})" if e["type"] != "value_error" else msg


def _where(loc: tuple[Any, ...], doc: Mapping[str, Any]) -> str:
    """``('objects', 3, 'position_m', 1)`` -> ``objects[3] (id 4).position_m[1]``."""
    if not loc:
        return ""
    out = str(loc[0])
    for k, part in enumerate(loc[1:], 1):
        out += f"[{part}]" if isinstance(part, int) else f".{part}"
        if k == 1 and loc[0] == "objects" and isinstance(part, int):
            objects = doc.get("objects")
            entry = objects[part] if isinstance(objects, list) and part < len(objects) else None
            if isinstance(entry, Mapping) and "id" in entry:
                out += f" (id {entry['id']!r})"
    return out
