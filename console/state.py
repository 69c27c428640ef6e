"""The console's data: what a view is told (:class:`ConsoleState`, :class:`ConsoleView`),
where a scene came from, and the operator's annotation of a step. Pure Python."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from pipeline.backends import BackendChoice
from pipeline.records import Outcome, StepRecord
from pipeline.step import Proposal
from scenes.errors import FreeGraspError
from scenes.views import Observation

FAILURE_KINDS = ("S", "P", "M", "wrong target", "other")
"""What an operator may tick when annotating a step."""


class ConsoleError(FreeGraspError):
    """An action that cannot run now (nothing to approve, no world...); the message says why."""


# ----------------------------------------------------------------------------- data


@dataclass(frozen=True)
class SceneSource:
    """Where the current scene came from: ``kind`` "generated" (``seed``, ``n_objects``),
    "dataset" (a simulated scene of one of our builds: ``dataset``, ``row``, ``scenario``)
    or "image" (a real FreeGraspData row: no simulation, image and ground truth only)."""

    kind: str
    seed: int | None = None
    n_objects: int | None = None
    dataset: Path | None = None
    row: int | None = None
    scenario: Any = None  # scenes.freegraspdata.Scenario

    @property
    def scene_id(self) -> int:
        if self.scenario is not None:
            return int(self.scenario.scene_id)
        return int(self.seed or 0)

    @property
    def label(self) -> str:
        if self.kind == "generated":
            n = f", {self.n_objects} objects" if self.n_objects else ""
            return f"generated scene, seed {self.seed}{n}"
        s = self.scenario
        where = "real image, no simulation" if self.kind == "image" else "simulated"
        return (f"{self.dataset} row {self.row}: scene {s.scene_id}, {s.category} ({where})")


@dataclass(frozen=True)
class ImageScenario:
    """A real FreeGraspData row: its image, instance map and occlusion graph (1-based ids)."""

    rgb: np.ndarray
    instances: np.ndarray
    graph: Any  # scenes.ground_truth.OcclusionGraph


@dataclass(frozen=True)
class Annotation:
    """The operator's verdict on a step: ``failures`` (any of :data:`FAILURE_KINDS`), a
    free-text ``note``, the ``correct_mark`` that should have been picked and the
    ``correct_grasp`` (0-based candidate index), and the ``target_mark`` the instruction
    means (all mark ids of that step; None = not given)."""

    failures: tuple[str, ...] = ()
    note: str = ""
    correct_mark: int | None = None
    correct_grasp: int | None = None
    target_mark: int | None = None

    def __post_init__(self) -> None:
        bad = [f for f in self.failures if f not in FAILURE_KINDS]
        if bad:
            raise ConsoleError(f"unknown failure kind(s) {bad}; valid: {', '.join(FAILURE_KINDS)}")


@dataclass(frozen=True)
class PlanShown:
    """The motion previewed for an approved step: ``preview`` (a
    :class:`robots.pick_preview.PickPreview`), its timed ``samples``
    (:class:`robots.pick_preview.PreviewSamples`) and the 0-based ``grasp_index`` it is of."""

    preview: Any
    samples: Any
    grasp_index: int

    @property
    def ok(self) -> bool:
        return bool(self.preview.ok)

    @property
    def summary(self) -> str:
        return f"Grasp {self.grasp_index + 1}: {self.preview.summary(self.samples)}."


@dataclass(frozen=True)
class ConsoleState:
    """A snapshot of everything a view shows."""

    busy: str | None
    source: SceneSource | None
    obs: Observation | None
    proposal: Proposal | None
    grasp_index: int
    approved: bool
    executed: bool
    operator: str
    auto: bool
    instruction: str
    instruction_hint: str | None
    episode: int
    episode_step: int
    step_id: int | None
    last_outcome: Outcome | None
    last_record: StepRecord | None
    target: int | None
    choice: BackendChoice
    backends: dict[str, str]
    dataset_root: Path | None
    dataset_rows: int
    image_only: ImageScenario | None
    session: Path | None
    session_steps: tuple[tuple[int, str], ...]
    speed: float
    objects_out: dict[int, np.ndarray] = field(default_factory=dict)
    plan: PlanShown | None = None

    @property
    def can_run(self) -> bool:
        return self.busy is None and self.obs is not None

    @property
    def pending(self) -> bool:
        """A proposal is shown and has not been executed."""
        return self.proposal is not None and not self.executed

    @property
    def can_approve(self) -> bool:
        return (self.busy is None and self.pending and not self.approved
                and self.proposal is not None and self.proposal.decision.ok)

    @property
    def can_execute(self) -> bool:
        return self.busy is None and self.pending and self.approved


class ConsoleView(Protocol):
    """What the controller tells a view. Called from the worker thread; must not block."""

    def update(self, state: ConsoleState, changed: frozenset[str]) -> None: ...

    def joint_state(self, js: Any, objects: dict[int, np.ndarray]) -> None: ...

    def notify(self, level: str, title: str, body: str) -> None: ...

    def progress(self, text: str | None) -> None: ...
