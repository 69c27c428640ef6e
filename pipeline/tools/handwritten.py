"""Grounding on the hand-written, held-out instructions (``freegrasp bench grounding``).

``pipeline/data/handwritten_instructions.json`` holds free-form instructions written by
a person looking at rendered images of generated scenes (never at the instruction
generator's templates), with the instance each one means. It was frozen before anything
was tuned on it: it measures, it does not train.

Grounding of one instruction: the scene is regenerated from its seed and observed, the
pipeline perceives it (marks, regions, recognitions) and decides; the instruction is
grounded when the mark the reasoner takes for the target (``Decision.target_id``, or the
chosen mark when it is the target) lies on the intended instance.

Because the scenes are regenerated, physics that settles them otherwise (another machine,
another PyBullet) would move the objects the instructions' positions name.
``pipeline/data/handwritten_settled.json`` holds each object's settled position as
recorded (:func:`record_settled`), and the report names every scene whose objects now lie
more than ``SETTLED_TOLERANCE_M`` from it.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.backends import BackendChoice
from pipeline.records import Decision, Mark
from scenes.errors import DatasetError

if TYPE_CHECKING:
    from scenes.generate import Scene

HANDWRITTEN = Path(__file__).resolve().parents[1] / "data" / "handwritten_instructions.json"
SETTLED = Path(__file__).resolve().parents[1] / "data" / "handwritten_settled.json"
SETTLED_TOLERANCE_M = 0.01
"""How far [m] an object may lie from its recorded settled position before its scene is
reported as settled otherwise."""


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
    return int(instances[mark.pixel(instances.shape)])


def believed_target(d: Decision) -> int | None:
    if d.target_id is not None:
        return d.target_id
    return d.mark_id if d.is_target else None


def settled_positions(scene: Scene) -> dict[int, tuple[float, float, float]]:
    """Each object's settled world position [m] (instance -> x, y, z)."""
    return {int(i): tuple(float(c) for c in p.position)  # type: ignore[misc]
            for i, p in scene.poses.items()}


def moved_objects(scene: Scene, recorded: Mapping[int, Sequence[float]],
                  tolerance: float = SETTLED_TOLERANCE_M) -> dict[int, float]:
    """Objects of ``scene`` farther than ``tolerance`` [m] from their ``recorded`` position
    (instance -> distance [m]; inf for an object that is in one and not the other)."""
    now = settled_positions(scene)
    moved = {i: float("inf") for i in set(now) ^ {int(k) for k in recorded}}
    for i, xyz in recorded.items():
        if int(i) in now:
            d = float(np.linalg.norm(np.subtract(now[int(i)], xyz)))
            if d > tolerance:
                moved[int(i)] = d
    return moved


def load_settled(path: Path = SETTLED) -> dict[int, dict[int, list[float]]]:
    """Recorded settled positions: scene seed -> instance -> [x, y, z] m ({} when the file
    is absent)."""
    if not Path(path).exists():
        return {}
    try:
        doc = json.loads(Path(path).read_text())
        return {int(seed): {int(i): [float(c) for c in xyz] for i, xyz in objs.items()}
                for seed, objs in doc["scenes"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise DatasetError(f"{path}: not a settled-positions file ({err}); rewrite it with "
                           "`freegrasp bench grounding --record-settled` "
                           "(pipeline.tools.handwritten.record_settled)") from err


def record_settled(path: Path = SETTLED, instructions: Path = HANDWRITTEN) -> Path:
    """Write the settled positions of the set's scenes as this machine generates them."""
    from scenes.files import atomic_write_bytes
    from scenes.generate import generate_scene

    scenes, _ = load_handwritten(instructions)
    doc = {"about": "Settled object positions [m, world frame] of the hand-written set's "
                    "scenes, as generate_scene(seed, n_objects) gave them when recorded; "
                    "freegrasp bench grounding names every scene that settles otherwise.",
           "recorded": time.strftime("%Y-%m-%d"),
           "scenes": {str(seed): {str(i): [round(c, 5) for c in xyz] for i, xyz in
                                  sorted(settled_positions(generate_scene(seed, n_objects=n)).items())}
                      for seed, n in scenes.items()}}
    text = re.sub(r"\[\s+([^\[\]]*?)\s+\]",  # one object's [x, y, z] on one line
                  lambda m: "[" + ", ".join(c.strip() for c in m.group(1).split(",")) + "]",
                  json.dumps(doc, indent=1))
    atomic_write_bytes(Path(path), (text + "\n").encode())
    return Path(path)


@dataclass
class GroundingReport:
    backends: dict[str, str]
    labels: str
    rows: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0
    settled_otherwise: dict[int, dict[int, float]] = field(default_factory=dict)
    """Scenes whose objects lie away from their recorded positions: seed -> instance ->
    distance [m]."""

    @property
    def grounding(self) -> float:
        return float(np.mean([r["grounded"] for r in self.rows])) if self.rows else 0.0

    def to_json(self) -> dict[str, Any]:
        by_status: dict[str, int] = {}
        for r in self.rows:
            by_status[r["status"]] = by_status.get(r["status"], 0) + 1
        return {"backends": self.backends, "labels": self.labels, "instructions": len(self.rows),
                "grounding": round(self.grounding, 4), "statuses": by_status,
                "scenes_settled_otherwise": sorted(self.settled_otherwise),
                "seconds": round(self.seconds, 1)}


def grounding_report(choice: BackendChoice | None = None, path: Path = HANDWRITTEN,
                     settled: Path = SETTLED) -> GroundingReport:
    """Ground every hand-written instruction with ``choice`` (default: the truth-free
    default backends); scenes that settle away from ``settled`` are listed in the report."""
    from pipeline.stages import ReasonContext
    from scenes.generate import generate_scene
    from scenes.views import Observation, observe

    choice = choice or BackendChoice()
    pipeline = choice.build()
    scenes, items = load_handwritten(path)
    recorded = load_settled(settled)
    report = GroundingReport(pipeline.backends, choice.labels)
    t0 = time.perf_counter()
    for seed, n in scenes.items():
        view = observe(generate_scene(seed, n_objects=n))
        if seed in recorded and (moved := moved_objects(view.scene, recorded[seed])):
            report.settled_otherwise[seed] = moved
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
