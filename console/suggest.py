"""A demo-ready scene: the target of a wished difficulty in a generated scene, and an
instruction to try, chosen as the dataset builder chooses its scenarios
(:func:`scenes.dataset_build.scenario_candidates`, seeded by the scene's seed).

This reads the simulator's truth, which is what a scenario is made of; the suggestion
becomes the console's scenario target and instruction hint (for the operator, the truth
display and the failure attribution), never an input of a decision backend.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

DIFFICULTIES = ("Easy", "Medium", "Hard")
"""The difficulty wishes (the paper's categories); "any" wishes none."""


@dataclass(frozen=True)
class Suggestion:
    """A scenario of a generated scene: its ``target`` instance, ``difficulty``, whether
    the instruction must resolve an ``ambiguous`` class, and ``instructions`` to try."""

    target: int
    difficulty: str
    ambiguous: bool
    instructions: tuple[str, ...]


def suggest(view: Any, wish: str | None, seed: int) -> Suggestion | None:
    """The scenario of ``view`` (a :class:`scenes.views.SceneView`) with a target of
    difficulty ``wish`` (one of :data:`DIFFICULTIES`; None: the hardest there is), an
    unambiguous one first; None when the scene has no such target."""
    from scenes.dataset_build import scenario_candidates

    if wish is not None and wish not in DIFFICULTIES:
        raise ValueError(f"unknown difficulty {wish!r}; one of {', '.join(DIFFICULTIES)}")
    cands = scenario_candidates(view, np.random.default_rng([seed, 1]))
    if wish is not None:
        cands = [c for c in cands if c["difficulty"] == wish]
    if not cands:
        return None
    rank = {d: k for k, d in enumerate(DIFFICULTIES)}
    best = min(cands, key=lambda c: (-rank[c["difficulty"]] if wish is None else 0,
                                     c["ambiguous"]))
    return Suggestion(int(best["target"]), best["difficulty"], bool(best["ambiguous"]),
                      tuple(best["instructions"]))
