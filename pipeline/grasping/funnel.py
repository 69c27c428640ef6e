"""Why a grasp plan kept what it kept: how many candidates each generator made and how
many each filter removed, in order, collisions by gripper part and by obstacle.

A grasp stage that returns nothing says why in one line (:meth:`GraspFunnel.line`), in
the step record (``StepRecord.grasp_funnel``), the console's Grasps panel and the episode
contact sheet::

    0 of 212: 180 fingers hit the bin wall, 32 too few object points between the jaws
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

OBSTACLES = ("the bin wall", "the bin floor", "another object")
"""What a gripper part can hit, as :func:`obstacle_labels` numbers them (0, 1, 2)."""


@dataclass(frozen=True)
class GraspFunnel:
    """``generated``: (generator, candidates) pairs; ``removed``: (reason, count) pairs in
    the order the filters ran (a reason may name an obstacle: "fingers hit the bin wall");
    ``kept``: what was returned; ``object_points``: the masked cloud's size (0: no
    depth under the mask)."""

    generated: tuple[tuple[str, int], ...] = ()
    removed: tuple[tuple[str, int], ...] = ()
    kept: int = 0
    object_points: int = 0

    @property
    def total(self) -> int:
        return sum(n for _, n in self.generated)

    def line(self) -> str:
        """``"0 of 212: 180 fingers hit the bin wall, 32 too few object points between the
        jaws"``: what was kept of how many, then the filters that removed most."""
        if self.total == 0:
            why = ("no depth under the mask" if self.object_points == 0 else
                   f"no candidate on {self.object_points} object points")
            return f"0 candidates: {why}"
        biggest = sorted((r for r in self.removed if r[1]), key=lambda r: -r[1])
        parts = [f"{n} {reason}" for reason, n in biggest[:4]]
        rest = sum(n for _, n in biggest[4:])
        if rest:
            parts.append(f"{rest} for other reasons")
        return f"{self.kept} of {self.total}" + (f": {', '.join(parts)}" if parts else "")

    def to_json(self) -> dict[str, Any]:
        return {"generated": dict(self.generated), "removed": [list(r) for r in self.removed],
                "kept": self.kept, "object_points": self.object_points, "line": self.line()}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> GraspFunnel:
        return cls(tuple((str(k), int(v)) for k, v in dict(d.get("generated", {})).items()),
                   tuple((str(r), int(n)) for r, n in d.get("removed", [])),
                   int(d.get("kept", 0)), int(d.get("object_points", 0)))


@dataclass
class FunnelBuilder:
    """Collects a funnel while a plan runs: :meth:`made` per generator, :meth:`drop` per
    filter (zero counts are kept out), :meth:`finish` with what is left."""

    generated: dict[str, int] = field(default_factory=dict)
    removed: Counter[str] = field(default_factory=Counter)
    order: list[str] = field(default_factory=list)
    object_points: int = 0

    def made(self, generator: str, n: int) -> None:
        self.generated[generator] = self.generated.get(generator, 0) + int(n)

    def drop(self, reason: str, n: int) -> None:
        if n <= 0:
            return
        if reason not in self.removed:
            self.order.append(reason)
        self.removed[reason] += int(n)

    def finish(self, kept: int) -> GraspFunnel:
        return GraspFunnel(tuple(self.generated.items()),
                           tuple((r, self.removed[r]) for r in self.order), int(kept),
                           self.object_points)
