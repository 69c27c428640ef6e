"""Records that flow through one FreeGrasp step. Frozen; they serialise to JSON, with
arrays written beside them (``pipeline.storage``).

Frames: ``T_world_cam`` maps camera to world coordinates (``p_world = T_world_cam @
p_cam``). A grasp pose follows graspnetAPI's axes: rotation column 0 is the approach axis
(from the gripper into the object), column 1 the jaw-closing axis; its origin is the
executor's TCP, the centre between the finger pads, with the fingertips ``depth`` further
along the approach; lengths in [m]. The executor's TCP frame has z = approach and
x = closing: ``GraspCandidate.T_world_tcp`` converts.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from scenes.errors import FreeGraspError

# graspnet (approach, closing, binormal) axes -> tcp (x = closing, y = ..., z = approach)
R_GRASPNET_TCP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class Mark:
    """A numbered point on an object: ``id`` 1..N (the number drawn), ``uv`` pixel
    (column, row), ``label`` what the localizer called it ("" if nothing)."""

    id: int
    uv: tuple[float, float]
    label: str = ""

    def pixel(self, shape: tuple[int, ...]) -> tuple[int, int]:
        """(row, column) of the point in an image of ``shape`` (H, W, ...): rounded, and
        clipped to the image."""
        return (int(min(max(round(self.uv[1]), 0), shape[0] - 1)),
                int(min(max(round(self.uv[0]), 0), shape[1] - 1)))


@dataclass(frozen=True)
class Recognition:
    """What the recognizer makes of one mark: ``classes`` the catalog classes it may be,
    with calibrated probabilities, most likely first (those of at least 1 %), likewise
    ``colours``; ``known`` False when there is nothing to recognise or the object is unlike
    any it was trained on (``reason`` says which). ``sure`` is whether the best class is
    known and at least ``MIN_SURE`` likely."""

    mark_id: int
    classes: tuple[tuple[str, float], ...]
    colours: tuple[tuple[str, float], ...]
    known: bool = True
    reason: str = ""

    MIN_SURE = 0.5

    @property
    def class_name(self) -> str | None:
        return self.classes[0][0] if self.known and self.classes else None

    @property
    def confidence(self) -> float:
        return self.classes[0][1] if self.known and self.classes else 0.0

    @property
    def sure(self) -> bool:
        return self.confidence >= self.MIN_SURE

    @property
    def colour(self) -> str | None:
        return self.colours[0][0] if self.known and self.colours else None

    def describe(self) -> str:
        """``"mug 0.93, blue 0.88"`` or ``"not sure (unlike any trained object)"``."""
        if not self.known or not self.classes:
            return f"not sure ({self.reason or 'nothing to see'})"
        best = ", ".join(f"{c} {p:.2f}" for c, p in self.classes[:2])
        col = f"; {self.colours[0][0]} {self.colours[0][1]:.2f}" if self.colours else ""
        return best + col


@dataclass(frozen=True)
class Decision:
    """The reasoner's answer for one step.

    ``mark_id`` is None when nothing may be grasped (``status`` says why: "not_found",
    "ambiguous", "invalid_instruction", "unparseable"). ``is_target`` is whether the
    chosen object is the one the instruction asked for (else it is an obstacle on it).
    ``target_id`` is the mark the reasoner believes is the target; ``tied`` lists marks that
    fitted equally; ``raw`` is the model's raw answer (text or JSON) for audit."""

    mark_id: int | None
    class_name: str
    is_target: bool
    rationale: str
    raw: str = ""
    status: str = "ok"
    target_id: int | None = None
    tied: tuple[int, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status == "ok" and self.mark_id is not None


@dataclass(frozen=True)
class Mask:
    """A segmentation: ``mask`` (H, W) bool, ``mark_id`` it was asked for, ``score`` 0..1."""

    mask: np.ndarray
    mark_id: int | None
    score: float = 1.0

    @property
    def area(self) -> int:
        return int(self.mask.sum())


@dataclass(frozen=True)
class GraspCandidate:
    """A parallel-jaw grasp. ``T_world_grasp`` / ``T_cam_grasp`` (4, 4) in graspnetAPI's
    axes (column 0 approach, column 1 closing), origin at the TCP between the pads;
    ``width`` opening to command [m]; ``depth`` TCP-to-fingertip distance along the
    approach [m]; ``height`` pad width [m]; ``score`` higher is better."""

    T_world_grasp: np.ndarray
    T_cam_grasp: np.ndarray
    width: float
    depth: float
    score: float
    height: float = 0.02
    object_id: int = -1

    @property
    def T_world_tcp(self) -> np.ndarray:
        """The executor's TCP pose: z = approach, x = closing, same origin."""
        T = self.T_world_grasp.copy()
        T[:3, :3] = self.T_world_grasp[:3, :3] @ R_GRASPNET_TCP
        return T

    @property
    def approach_world(self) -> np.ndarray:
        return self.T_world_grasp[:3, 0].copy()

    def to_graspnet_row(self) -> np.ndarray:
        """graspnetAPI GraspGroup row (17,): score, width, height, depth, R (row-major),
        translation, object_id — in the camera frame."""
        R, t = self.T_cam_grasp[:3, :3], self.T_cam_grasp[:3, 3]
        return np.concatenate([[self.score, self.width, self.height, self.depth],
                               R.reshape(-1), t, [self.object_id]])

    @classmethod
    def from_graspnet_row(cls, row: np.ndarray, T_world_cam: np.ndarray) -> GraspCandidate:
        row = np.asarray(row, dtype=float).reshape(-1)
        if row.shape != (17,):
            raise FreeGraspError(f"a graspnetAPI grasp row has 17 values, got {row.shape[0]}")
        T_cam = np.eye(4)
        T_cam[:3, :3] = row[4:13].reshape(3, 3)
        T_cam[:3, 3] = row[13:16]
        return cls(T_world_cam @ T_cam, T_cam, float(row[1]), float(row[3]), float(row[0]),
                   float(row[2]), int(row[16]))


@dataclass(frozen=True)
class Outcome:
    """What execution did: ``held`` object (mark id or instance, per executor), ``placed``
    in the blue bin, ``failure`` "S", "P", "M" or None, ``reason`` text; ``pushed``: no
    grasp reached the object, and the arm dragged it into the open instead of picking it
    (``pipeline.grasping.push``)."""

    executed: bool
    held: int | None = None
    placed: bool = False
    failure: str | None = None
    reason: str = ""
    stopped: bool = False
    pushed: bool = False


@dataclass(frozen=True)
class StageTimes:
    """Seconds spent per stage of a step."""

    localize: float = 0.0
    mark: float = 0.0
    recognize: float = 0.0
    reason: float = 0.0
    segment: float = 0.0
    grasp: float = 0.0
    execute: float = 0.0

    @property
    def decision(self) -> float:
        """Perception and reasoning: everything before execution [s]."""
        return (self.localize + self.mark + self.recognize + self.reason + self.segment
                + self.grasp)


@dataclass(frozen=True)
class StepRecord:
    """One step of an episode: inputs, outputs, timings, operator action, outcome.
    Arrays (images, masks) are stored by ``pipeline.storage`` next to the JSON."""

    index: int
    instruction: str
    marks: tuple[Mark, ...]
    decision: Decision
    mask: Mask | None
    grasps: tuple[GraspCandidate, ...]
    chosen_grasp: int | None
    outcome: Outcome
    times: StageTimes
    operator: str = "auto"  # "auto", "approved", "overridden", "rejected"
    target_instance: int | None = None  # simulator truth, when known
    chosen_instance: int | None = None
    failure: str | None = None  # S, P, M attribution against ground truth
    notes: dict[str, Any] = field(default_factory=dict)
    recognitions: tuple[Recognition, ...] = ()
    model_calls: tuple[dict[str, Any], ...] = ()  # ModelCall.to_json() of each model call
    grasp_funnel: dict[str, Any] | None = None  # GraspFunnel.to_json(): what removed grasps


@dataclass(frozen=True)
class EpisodeRecord:
    instruction: str
    steps: tuple[StepRecord, ...]
    success: bool
    stop_reason: str
    target_instance: int | None = None
    oracle_steps: int | None = None
    scene_seed: int | None = None
    backends: dict[str, str] = field(default_factory=dict)


def to_jsonable(obj: Any) -> Any:
    """Dataclasses -> dicts with arrays as lists, except (H, W) masks which callers store."""
    if hasattr(obj, "__dataclass_fields__"):
        return {k: to_jsonable(v) for k, v in asdict(obj).items()}
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj
