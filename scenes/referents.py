"""How a referent picks out an object in a top-down view: regions, directions, extremes,
ordinals and spatial relations, with their thresholds.

The one home of this geometry: the instruction generator (:mod:`scenes.instructions`)
decides with it whether an instruction singles out its target, and the reasoner
(:mod:`pipeline.reasoning.grounding`) resolves parsed instructions with the same
functions, and limits as strict or looser (``*_LOOSE``: the reasoner measures positions
on perceived regions). Positions are normalised to the bin's floor in the image: x 0..1
left to right, y 0..1 top to bottom.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TypeVar

from scenes.errors import FreeGraspError

T = TypeVar("T")

REGIONS: tuple[str, ...] = (
    "top_left", "top", "top_right", "left", "middle", "right", "bottom_left", "bottom",
    "bottom_right",
)
"""Region keys of the 3x3 grid over the bin's image region."""

DIRECTIONS: tuple[str, ...] = ("left", "right", "top", "bottom")
"""Image directions for extremes ("leftmost") and ordinals ("second from the left")."""

RELATIONS: tuple[str, ...] = (
    "left_of", "right_of", "above", "below", "next_to", "under", "on_top_of",
)
"""Relations of the target to an anchor object. "above"/"below" are image directions;
"under"/"on_top_of" come from the occlusion graph."""

GEOMETRIC_RELATIONS: tuple[str, ...] = ("left_of", "right_of", "above", "below", "next_to")
"""The relations decided by image geometry (:func:`geometric_relation`)."""

REGION_MARGIN = 0.05
"""How far [normalised] a region's thirds are widened beyond their strict boundaries."""
EXTREME_MARGIN = 0.15
"""Lead [normalised] the extreme object needs over the runner-up ("the leftmost mug")."""
ORDINAL_GAP = 0.08
"""Gap [normalised] an ordinal's object needs to its neighbours in rank."""
EXTREME_MARGIN_LOOSE = 0.10
"""Lead [normalised] the extreme object needs over the runner-up when resolving: positions
the reasoner measures on perceived regions move by a few hundredths of the bin from the
true ones the generator describes with (:data:`EXTREME_MARGIN`)."""
ORDINAL_GAP_LOOSE = 0.05
"""Gap [normalised] an ordinal's object needs to its neighbours in rank when resolving
(describing needs :data:`ORDINAL_GAP`)."""
NEAR = 0.3
"""Centroid distance [normalised] at most for a target to be described next to an anchor."""
NEAR_LOOSE = 0.35
"""Centroid distance [normalised] at most for a relation to be matched (resolving)."""
CONE_LOOSE = 0.6
"""A displacement counts as e.g. "right of" when resolving if ``dx > 0 and dx >=
CONE_LOOSE * |dy|`` (describing needs ``dx >= |dy|``: :data:`CONE`)."""
CONE = 1.0
"""The cone ratio for describing a relation (strict)."""

_AXIS_BANDS: dict[str, tuple[str | None, str | None]] = {
    "top_left": ("low", "low"), "top": (None, "low"), "top_right": ("high", "low"),
    "left": ("low", None), "middle": ("mid", "mid"), "right": ("high", None),
    "bottom_left": ("low", "high"), "bottom": (None, "high"), "bottom_right": ("high", "high"),
}


def _band(v: float, band: str, margin: float) -> bool:
    if band == "low":
        return v < 1 / 3 + margin
    if band == "high":
        return v > 2 / 3 - margin
    return 1 / 3 - margin <= v <= 2 / 3 + margin


def in_region(c: tuple[float, float], region: str, margin: float = REGION_MARGIN) -> bool:
    """Whether a bin-normalised position lies in ``region`` (a 3x3 cell; edge words
    constrain one axis), each third widened by ``margin``."""
    if region not in _AXIS_BANDS:
        raise FreeGraspError(f"unknown region {region!r}; valid: {', '.join(REGIONS)}")
    bx, by = _AXIS_BANDS[region]
    return (bx is None or _band(c[0], bx, margin)) and (by is None or _band(c[1], by, margin))


def direction_key(c: tuple[float, float], direction: str) -> float:
    """A coordinate that grows away from ``direction`` (smallest = closest to it)."""
    if direction == "left":
        return c[0]
    if direction == "right":
        return -c[0]
    if direction == "top":
        return c[1]
    if direction == "bottom":
        return -c[1]
    raise FreeGraspError(f"unknown direction {direction!r}; valid: {', '.join(DIRECTIONS)}")


def furthest_towards(items: Sequence[T], pos: Callable[[T], tuple[float, float]],
                     direction: str, margin: float) -> list[T]:
    """The items (in their order) within ``margin`` of the one furthest towards
    ``direction``: "the leftmost", with a tie for those not clearly behind it."""
    keys = [direction_key(pos(o), direction) for o in items]
    best = min(keys, default=0.0)
    return [o for o, k in zip(items, keys, strict=True) if k - best < margin]


def ranked_towards(items: Sequence[T], pos: Callable[[T], tuple[float, float]],
                   direction: str, tie: Callable[[T], int]) -> list[T]:
    """The items counted from ``direction`` (the nearest first; ``tie`` orders equals)."""
    return sorted(items, key=lambda o: (direction_key(pos(o), direction), tie(o)))


def at_rank(ranked: Sequence[T], pos: Callable[[T], tuple[float, float]], rank: int,
            direction: str, gap: float) -> list[T]:
    """Of ``ranked`` (:func:`ranked_towards`), the ``rank``-th (1-based) and those within
    ``gap`` of it, in rank order: "the second from the left", with a tie for the
    neighbours it is not clearly apart from; empty when there is no such rank."""
    if rank < 1 or rank > len(ranked):
        return []
    k = direction_key(pos(ranked[rank - 1]), direction)
    return [o for o in ranked if abs(direction_key(pos(o), direction) - k) < gap]


def geometric_relation(c: tuple[float, float], anchor: tuple[float, float], relation: str,
                       near: float = NEAR_LOOSE, cone: float = CONE_LOOSE) -> bool:
    """Whether the object at ``c`` stands in ``relation`` (one of
    :data:`GEOMETRIC_RELATIONS`) to the anchor at ``anchor``: within ``near`` of it and,
    for a direction, inside the cone ``|along| >= cone * |across|``."""
    dx, dy = c[0] - anchor[0], c[1] - anchor[1]
    if math.hypot(dx, dy) > near:
        return False
    if relation == "next_to":
        return True
    if relation == "left_of":
        return dx < 0 and -dx >= cone * abs(dy)
    if relation == "right_of":
        return dx > 0 and dx >= cone * abs(dy)
    if relation == "above":
        return dy < 0 and -dy >= cone * abs(dx)
    if relation == "below":
        return dy > 0 and dy >= cone * abs(dx)
    raise FreeGraspError(f"{relation!r} is not an image relation; valid: "
                         f"{', '.join(GEOMETRIC_RELATIONS)}")
