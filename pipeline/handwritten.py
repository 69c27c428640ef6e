"""Grounding on the hand-written, held-out instructions (``freegrasp bench grounding``).

``pipeline/data/handwritten_instructions.json`` holds free-form instructions written by
a person looking at rendered images of generated scenes (never at the instruction
generator's templates), with the instance each one means. It was frozen before anything
was tuned on it: it measures, it does not train.

Grounding of one instruction: the scene is regenerated from its seed and observed, the
pipeline perceives it (marks, regions, recognitions) and decides; the instruction is
grounded when the mark the reasoner takes for the target (``Decision.target_id``, or the
chosen mark when it is the target) lies on the intended instance.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.backends import BackendChoice
from pipeline.records import Decision, Mark
from scenes.errors import DatasetError

HANDWRITTEN = Path(__file__).resolve().parent / "data" / "handwritten_instructions.json"


@dataclass(frozen=True)
class Handwritten:
    scene: int
    target: int
    target_class: str
    text: str


def load_handwritten(path: Path = HANDWRITTEN) -> tuple[dict[int, int], list[Handwritten]]:
    """(object count per scene seed, the instructions)."""
    try:
        doc = json.loads(Path(path).read_text())
        scenes = {int(s["seed"]): int(s["objects"]) for s in doc["scenes"]}
        items = [Handwritten(int(d["scene"]), int(d["target"]), str(d["target_class"]),
                             str(d["text"])) for d in doc["instructions"]]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise DatasetError(f"{path}: not the hand-written instruction set ({err})") from err
    return scenes, items


def instance_under(mark: Mark, instances: np.ndarray) -> int:
    h, w = instances.shape
    u = int(np.clip(round(mark.uv[0]), 0, w - 1))
    v = int(np.clip(round(mark.uv[1]), 0, h - 1))
    return int(instances[v, u])


def believed_target(d: Decision) -> int | None:
    if d.target_id is not None:
        return d.target_id
    return d.mark_id if d.is_target else None


@dataclass
class GroundingReport:
    backends: dict[str, str]
    labels: str
    rows: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def grounding(self) -> float:
        return float(np.mean([r["grounded"] for r in self.rows])) if self.rows else 0.0

    def to_json(self) -> dict[str, Any]:
        by_status: dict[str, int] = {}
        for r in self.rows:
            by_status[r["status"]] = by_status.get(r["status"], 0) + 1
        return {"backends": self.backends, "labels": self.labels, "instructions": len(self.rows),
                "grounding": round(self.grounding, 4), "statuses": by_status,
                "seconds": round(self.seconds, 1)}


def grounding_report(choice: BackendChoice | None = None, path: Path = HANDWRITTEN) -> GroundingReport:
    """Ground every hand-written instruction with ``choice`` (default: the truth-free
    default backends)."""
    from pipeline.stages import ReasonContext
    from scenes.generate import generate_scene
    from scenes.views import Observation, observe

    choice = choice or BackendChoice()
    pipeline = choice.build()
    scenes, items = load_handwritten(path)
    report = GroundingReport(pipeline.backends, choice.labels)
    t0 = time.perf_counter()
    for seed, n in scenes.items():
        view = observe(generate_scene(seed, n_objects=n))
        obs = Observation.from_view(view)
        names = view.scene.class_names
        seen = pipeline.perceive(obs)
        for it in (i for i in items if i.scene == seed):
            if names.get(it.target) != it.target_class:
                raise DatasetError(f"{path}: scene {seed} object {it.target} is now a "
                                   f"{names.get(it.target)!r}, written for a {it.target_class!r}: "
                                   "the scene generator changed; the set must be rewritten")
            d = pipeline.decide(obs, seen, it.text, ReasonContext())
            tid = believed_target(d)
            mark = next((m for m in seen.marks if m.id == tid), None)
            got = instance_under(mark, view.instances) if mark is not None else None
            report.rows.append({"scene": seed, "text": it.text, "target": it.target,
                                "believed": got, "grounded": got == it.target,
                                "status": d.status, "rationale": d.rationale})
    report.seconds = time.perf_counter() - t0
    return report
