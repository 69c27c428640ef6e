"""Which of several instance masks is the decided object: the released FreeGrasp code's
rule (``get_goal_mask_with_index`` and its caller), as a pure function.

Given the masks of every box the detector found for the class name, most confident first:

1. ``"contains"``: the first mask that contains the mark's point (the pixel under it);
2. ``"nearest"``: else the mask with a pixel nearest to the point (Euclidean [px]; a tie
   goes to the more confident box);
3. ``"best_score"``: when there is no point (the reasoner's id is not a drawn mark), the
   most confident box's mask;
4. ``"none"``: no box, or every mask empty.

Empty masks never win (the released code would crash on them). The released code walks
the boxes in the detector's output order; here they are walked by score, which makes the
rule independent of query order and picks the more confident of two overlapping masks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

ChoiceRule = Literal["contains", "nearest", "best_score", "none"]


@dataclass(frozen=True)
class InstanceChoice:
    """``index`` of the chosen mask (None: none), the ``rule`` that chose it,
    ``distance_px`` from the point to the chosen mask [px] (0 when it contains the point,
    NaN without a point or a choice) and a one-line ``reason``."""

    index: int | None
    rule: ChoiceRule
    distance_px: float
    reason: str


def score_order(scores: np.ndarray) -> np.ndarray:
    """Indices of ``scores`` (N,) from the highest down; ties keep their given order."""
    return np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")


def choose_instance(masks: np.ndarray, scores: np.ndarray,
                    point_uv: tuple[float, float] | None) -> InstanceChoice:
    """The instance for ``point_uv`` (pixel (column, row), None when the decided id is not
    a drawn mark) among ``masks`` (N, H, W) bool with detector ``scores`` (N,); see the
    module docstring for the rule."""
    masks = np.asarray(masks, dtype=bool)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    if masks.ndim != 3 or masks.shape[0] != scores.shape[0]:
        raise ValueError(f"masks must be (N, H, W) with one score each; got masks "
                         f"{masks.shape} and {scores.shape[0]} scores")
    order = [int(i) for i in score_order(scores) if masks[i].any()]
    if not order:
        why = "no box was found" if masks.shape[0] == 0 else (
            f"all {masks.shape[0]} masks are empty")
        return InstanceChoice(None, "none", math.nan, why)
    if point_uv is None:
        best = order[0]
        return InstanceChoice(best, "best_score", math.nan,
                              f"no mark point: the most confident of {len(order)} masks "
                              f"(score {scores[best]:.2f})")
    H, W = masks.shape[1:]
    u, v = float(point_uv[0]), float(point_uv[1])
    col, row = int(round(u)), int(round(v))
    if 0 <= row < H and 0 <= col < W:
        for i in order:
            if masks[i, row, col]:
                return InstanceChoice(i, "contains", 0.0,
                                      f"mask {i} (score {scores[i]:.2f}) contains the point "
                                      f"({col}, {row})")
    best, best_d = order[0], math.inf
    for i in order:
        rows, cols = np.nonzero(masks[i])
        d = float(np.sqrt(np.min((cols - u) ** 2 + (rows - v) ** 2)))
        if d < best_d:
            best, best_d = i, d
    return InstanceChoice(best, "nearest", best_d,
                          f"no mask contains the point ({col}, {row}); mask {best} "
                          f"(score {scores[best]:.2f}) is nearest, {best_d:.1f} px away")
