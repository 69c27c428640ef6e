"""``oracle`` localizer: simulator truth, one point per sufficiently visible object (the
paper's GT localization); ``oracle-labelled`` also names each mark's class."""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.localize.points import interior_point
from pipeline.records import Mark
from scenes.errors import FreeGraspError
from scenes.views import Observation


@dataclass
class OracleLocalizer:
    """One mark per object whose visible fraction (modal / amodal area) is at least
    ``min_visible`` and that shows ``min_pixels`` pixels, at its visible mask's interior
    point. Marks are numbered 1..N by instance id order; the mark -> instance map of the
    last call is ``last_instances``.

    Points only, like Molmo, unless ``labelled`` (the ``oracle-labelled`` backend, an
    ablation): then each mark carries its true class name."""

    min_visible: float = 0.05
    min_pixels: int = 60
    labelled: bool = False
    name: str = "oracle"

    def __post_init__(self) -> None:
        self.last_instances: dict[int, int] = {}
        if self.labelled and self.name == "oracle":
            self.name = "oracle-labelled"

    def locate(self, obs: Observation) -> list[Mark]:
        truth = obs.truth
        if truth is None:
            raise FreeGraspError("the oracle localizer needs simulator truth; this observation "
                                 "has none (a real camera?): use --localizer depth or molmo")
        marks: list[Mark] = []
        self.last_instances = {}
        names = truth.scene.class_names
        for inst in truth.object_ids.tolist():
            m = truth.instances == inst
            if m.sum() < self.min_pixels or truth.visible_fraction(inst) < self.min_visible:
                continue
            k = len(marks) + 1
            marks.append(Mark(k, interior_point(m), names.get(inst, "") if self.labelled else ""))
            self.last_instances[k] = inst
        return marks
