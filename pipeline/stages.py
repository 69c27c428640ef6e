"""The stages of one step, as protocols. Each has embedded offline backends and slots
for the real models (Molmo, GPT-4o / any OpenAI-compatible VLM, LangSAM, GraspNet),
chosen by name in ``pipeline.backends``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from pipeline.records import Decision, GraspCandidate, Mark, Mask, Recognition
from scenes.views import Observation


@dataclass(frozen=True)
class ReasonContext:
    """What the episode tells the reasoner beyond the image: the step index, marks of
    objects removed so far, the target remembered from earlier steps (its last 3D
    position in the world [m] and class), so a relation to a removed object still works,
    and what the recognizer made of each mark (``recognitions``, by mark id).

    ``regions``: the perception's region of each mark ((H, W) bool, by mark id), which the
    pipeline hands the reasoner with each step. ``occlusion_graph``: an occlusion graph a
    caller already has, as (occluder mark, occluded mark) pairs or a ``networkx.DiGraph``
    (edge a -> b: a lies on b), for a reasoner's occlusion hint. ``target_instance`` is
    simulator truth (the requested object's instance) and reaches only ``oracle``
    backends (:mod:`pipeline.firewall`)."""

    step: int = 0
    remembered_target: tuple[float, float, float] | None = None
    remembered_class: str | None = None
    removed: tuple[str, ...] = ()
    recognitions: Mapping[int, Recognition] = field(default_factory=dict)
    regions: Mapping[int, np.ndarray] | None = None
    occlusion_graph: object | None = None
    target_instance: int | None = None


@runtime_checkable
class Localizer(Protocol):
    """Points at every object: marks numbered 1..N."""

    name: str

    def locate(self, obs: Observation) -> list[Mark]: ...


@runtime_checkable
class SegmentingLocalizer(Localizer, Protocol):
    """A localizer that also knows each mark's segment (the ``depth`` localizer): the
    pipeline grows the marks' regions from those segments instead of from their points."""

    def locate_regions(self, obs: Observation) -> tuple[list[Mark], dict[int, np.ndarray]]:
        """The marks and each one's segment (mark id -> (H, W) bool)."""
        ...


@runtime_checkable
class Recognizer(Protocol):
    """Names the object under each mark (class and colour, with confidence) from its
    region; a mark it cannot tell gets ``known=False``."""

    name: str

    def recognize(self, obs: Observation, marks: Sequence[Mark],
                  regions: Mapping[int, np.ndarray]) -> dict[int, Recognition]: ...


@runtime_checkable
class Reasoner(Protocol):
    """Chooses the next object to grasp from the marked image and the instruction."""

    name: str

    def decide(self, obs: Observation, marked: np.ndarray, marks: Sequence[Mark], instruction: str,
               context: ReasonContext) -> Decision: ...


@runtime_checkable
class Segmenter(Protocol):
    """Segments the decided object; all marks are given so neighbours can compete."""

    name: str

    def segment(self, obs: Observation, decision: Decision, marks: Sequence[Mark]) -> Mask: ...


@runtime_checkable
class RegionSegmenter(Segmenter, Protocol):
    """A segmenter whose mask of a mark is the region perception already grew for it
    (``regions``: mark id -> (H, W) bool, :meth:`pipeline.step.Pipeline.perceive`), so one
    region per mark serves recognition, reasoning and the grasp."""

    def segment_in(self, obs: Observation, decision: Decision, marks: Sequence[Mark],
                   regions: Mapping[int, np.ndarray]) -> Mask: ...


@runtime_checkable
class GraspEstimator(Protocol):
    """Grasp candidates on the masked object, best first (possibly none)."""

    name: str

    def estimate(self, obs: Observation, mask: Mask) -> list[GraspCandidate]: ...
