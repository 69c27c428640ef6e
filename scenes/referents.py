"""What a referent is (:class:`Referent`) and how it picks out an object in a top-down
view: regions, directions, extremes, ordinals and spatial relations, with their thresholds.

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
from dataclasses import dataclass, field
from typing import Any, TypeVar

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


@dataclass(frozen=True)
class Referent:
    """What an instruction (or its anchor phrase) refers to; a conjunction of the set fields.
    The one type of both sides: the parser (:func:`pipeline.reasoning.parse.parse_instruction`)
    reads it from words, the generator states it (``scenes.instructions.Instruction.referent``).

    ``noun`` the noun phrase left after the modifiers ("banana", "thing you drink from"),
    None when generic ("the red one"); ``noun_full`` the same with its colour and size
    words ("curved yellow fruit") when they differ; ``lexical`` catalog classes named in it, with 1.0
    for the whole phrase being a class name or synonym and 0.9 for one inside it;
    ``colour`` a measured-colour name (keys of the colour classifier); ``size`` "large" or
    "small"; ``region`` a key of :data:`REGIONS`; ``extreme`` and ``ordinal_from``
    directions (:data:`DIRECTIONS`); ``ordinal`` 1-based; ``relation`` a key of
    :data:`RELATIONS` with its ``anchor``.
    ``problem`` says why the instruction cannot be acted on ("" when it can);
    ``notes`` what the parser ignored or assumed.
    """

    text: str
    noun: str | None = None
    noun_full: str | None = None
    lexical: tuple[tuple[str, float], ...] = ()
    colour: str | None = None
    size: str | None = None
    region: str | None = None
    extreme: str | None = None
    ordinal: int | None = None
    ordinal_from: str | None = None
    relation: str | None = None
    anchor: Referent | None = None
    problem: str = ""
    notes: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        return not self.problem

    @property
    def has_constraints(self) -> bool:
        """Whether anything besides a class singles objects out."""
        return any(v is not None for v in (self.colour, self.size, self.region, self.extreme,
                                           self.ordinal, self.relation))

    def describe(self) -> str:
        """A short phrase of the parse: "yellow banana, left, under [book]"."""
        bits = [" ".join(b for b in (self.size, self.colour, self.noun or "thing") if b)]
        if self.region:
            bits.append(self.region.replace("_", " "))
        if self.extreme:
            bits.append(f"{self.extreme}most")
        if self.ordinal:
            bits.append(f"#{self.ordinal} from the {self.ordinal_from}")
        if self.relation and self.anchor is not None:
            bits.append(f"{self.relation.replace('_', ' ')} [{self.anchor.describe()}]")
        return ", ".join(bits)

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"text": self.text}
        for k in ("noun", "noun_full", "colour", "size", "region", "extreme", "ordinal", "ordinal_from",
                  "relation", "problem"):
            v = getattr(self, k)
            if v not in (None, ""):
                d[k] = v
        if self.lexical:
            d["lexical"] = [list(x) for x in self.lexical]
        if self.anchor is not None:
            d["anchor"] = self.anchor.to_json()
        if self.notes:
            d["notes"] = list(self.notes)
        return d
