"""Where a pick's wall time goes: physics stepping, motion planning, collision checks,
waking frozen objects.

A :class:`CycleClock` belongs to a world; the executor, the collision checker and the
planner calls of a pick add to it. ``freegrasp bench clutter`` reads it.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, fields


@dataclass
class CycleClock:
    """Wall seconds [s] per kind of work, and counts. ``planning`` includes the collision
    checks made while planning (``checks`` counts every check, planned or not); ``waking``
    is the freezer's work after each tick (:mod:`robots.freeze`)."""

    physics: float = 0.0
    planning: float = 0.0
    checks: float = 0.0
    waking: float = 0.0
    ticks: int = 0
    check_calls: int = 0

    @contextmanager
    def measure(self, what: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            setattr(self, what, getattr(self, what) + time.perf_counter() - t0)

    def snapshot(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def since(self, before: dict[str, float]) -> dict[str, float]:
        """What was added since ``before`` (a :meth:`snapshot`)."""
        return {k: getattr(self, k) - v for k, v in before.items()}
