"""One parser for Molmo's pointing answers, both generations:

- Molmo v1 (the paper's Molmo-7B-D-0924): ``<point x="61.5" y="40.2" alt="mug">mug</point>``
  and ``<points x1="10" y1="20" x2="30.5" y2="40" alt="objects">objects</points>``,
  coordinates in percent (0-100) of the image width / height;
- Molmo2: ``<points coords="1 1 523 412 2 173 600" alt="...">label</points>``: an image
  index, then ``id x y`` triples with x, y on a 0-1000 scale; several images' groups are
  separated by ``;`` (or a tab, ``,``, ``:``).

``parse_points(text, width, height)`` -> :class:`PointParse`: the points in output order
as pixels ``uv`` = (column, row) with ``u = f_x * width``, ``v = f_y * height`` for the
fractions ``f`` of the image (clipped to the last pixel, so f = 1 stays on the image),
each with the tag's ``alt`` text (else its inner text) as ``label``. Tags may sit in any
surrounding text, attributes come in any order with double, single or no quotes, a closing
tag may be missing. Points off the image (f outside [0, 1], NaN) are dropped, points
closer than ``merge_px`` to an earlier one are merged into it; "There are none." or text
without tags gives no points. Anything that is a string parses; only a non-string text or
a bad image size is a :class:`MolmoPointsError`.
"""

from __future__ import annotations

import html
import math
import re
from dataclasses import dataclass
from typing import Literal

from scenes.errors import FreeGraspError

PointFormat = Literal["point", "points", "coords"]

MERGE_PX = 3.0
"""Points closer than this [px] are one point (Molmo sometimes repeats itself)."""
MAX_LABEL_CHARS = 80

_OPEN = re.compile(r"<\s*(points?)\b([^<>]*)>", re.IGNORECASE)
_ATTR = re.compile(r"""([A-Za-z_][\w\-]*)\s*=\s*(?:"([^"]*)"|'([^']*)'|([^\s"'<>/]+))""")
_LABEL = re.compile(r"([^<]*)<\s*/\s*points?\s*>", re.IGNORECASE)
_XN = re.compile(r"x(\d+)$", re.IGNORECASE)
_NUMBER = re.compile(r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?")
_GROUPS = re.compile(r"[;\t,:]")
_NONE = re.compile(r"\bthere\s+(?:are|is)\s+(?:none|no\b)", re.IGNORECASE)


class MolmoPointsError(FreeGraspError):
    """The parser was handed something that is not an answer to parse (not a string) or an
    image size that is not positive."""


@dataclass(frozen=True)
class MolmoPoint:
    """One point: ``uv`` pixel (column, row) [px]; ``label`` what Molmo called it (its
    ``alt`` text, else the tag's text; "" when neither: a hypothesis, not truth);
    ``source`` the tag form it came from."""

    uv: tuple[float, float]
    label: str
    source: PointFormat


@dataclass(frozen=True)
class PointParse:
    """What one answer held. ``points`` kept, in output order; ``tags`` point tags found;
    ``outside`` points dropped for lying off the image; ``merged`` points folded into an
    earlier one within ``merge_px``; ``malformed`` coordinates that could not be read (a
    missing partner, a non-number, an incomplete Molmo2 triple); ``none_said`` whether the
    answer says there is nothing ("There are none.")."""

    points: tuple[MolmoPoint, ...]
    tags: int = 0
    outside: int = 0
    merged: int = 0
    malformed: int = 0
    none_said: bool = False

    def summary(self) -> str:
        """``"5 points from 2 tags (1 off the image, 1 merged)"``."""
        notes = [f"{n} {what}" for n, what in ((self.outside, "off the image"),
                                               (self.merged, "merged"),
                                               (self.malformed, "unreadable")) if n]
        head = f"{len(self.points)} points from {self.tags} tags"
        if self.none_said and not self.tags:
            head += " (the answer says there are none)"
        return head + (f" ({', '.join(notes)})" if notes else "")


def _number(s: str) -> float | None:
    m = _NUMBER.fullmatch(s.strip().removesuffix("%"))
    if m is None:
        return None
    x = float(m.group(0))
    return x if math.isfinite(x) else None


def _label(attrs: dict[str, str], inner: str) -> str:
    text = attrs.get("alt", "").strip() or inner
    text = " ".join(html.unescape(text).split())
    return text[:MAX_LABEL_CHARS]


def _fractions(attrs: dict[str, str]) -> list[tuple[float, float] | None]:
    """The points of one tag as fractions (x, y) of the image, None for an unreadable one."""
    if "coords" in attrs:
        out: list[tuple[float, float] | None] = []
        for group in _GROUPS.split(attrs["coords"]):
            tokens = group.split()
            if not tokens:
                continue
            nums = [_number(t) for t in tokens[1:]]  # tokens[0]: the image index
            for i in range(0, len(nums) - len(nums) % 3, 3):
                _, x, y = nums[i:i + 3]
                out.append(None if x is None or y is None else (x / 1000.0, y / 1000.0))
            if len(nums) % 3:
                out.append(None)
        return out
    pairs: list[tuple[int, str, str | None]] = []
    if "x" in attrs or "y" in attrs:
        pairs.append((0, attrs.get("x", ""), attrs.get("y")))
    for k, v in attrs.items():
        m = _XN.fullmatch(k)
        if m:
            pairs.append((int(m.group(1)), v, attrs.get(f"y{m.group(1)}")))
    pairs.sort(key=lambda p: p[0])
    out = []
    for _, xs, ys in pairs:
        x, y = _number(xs), _number(ys) if ys is not None else None
        out.append(None if x is None or y is None else (x / 100.0, y / 100.0))
    return out


class _Near:
    """The earliest kept point within ``radius`` [px] of a new one, by a grid of cells one
    radius wide (a long answer stays linear). ``radius <= 0``: nothing merges."""

    def __init__(self, radius: float) -> None:
        self.radius = radius
        self.cells: dict[tuple[int, int], list[tuple[int, tuple[float, float]]]] = {}

    def _cell(self, uv: tuple[float, float]) -> tuple[int, int]:
        return int(uv[0] // self.radius), int(uv[1] // self.radius)

    def find(self, uv: tuple[float, float]) -> int | None:
        if self.radius <= 0:
            return None
        cu, cv = self._cell(uv)
        hits = [i for du in (-1, 0, 1) for dv in (-1, 0, 1)
                for i, p in self.cells.get((cu + du, cv + dv), ())
                if math.dist(p, uv) < self.radius]
        return min(hits) if hits else None

    def add(self, uv: tuple[float, float], index: int) -> None:
        if self.radius > 0:
            self.cells.setdefault(self._cell(uv), []).append((index, uv))


def parse_points(text: str, width: int, height: int, merge_px: float = MERGE_PX) -> PointParse:
    """The points in Molmo's answer ``text`` for an image of ``width`` x ``height`` [px]
    (see the module docstring)."""
    if not isinstance(text, str):
        raise MolmoPointsError(f"a Molmo answer is text; got {type(text).__name__}")
    if not (isinstance(width, int) and isinstance(height, int)) or width < 1 or height < 1:
        raise MolmoPointsError(f"the image size must be positive integers [px], got "
                               f"{width!r} x {height!r}")
    kept: list[MolmoPoint] = []
    near = _Near(merge_px)
    tags = outside = merged = malformed = 0
    for m in _OPEN.finditer(text):
        tags += 1
        attrs: dict[str, str] = {}
        for a in _ATTR.finditer(m.group(2)):
            key = a.group(1).lower()
            if key not in attrs:  # a repeated attribute: the first one counts
                attrs[key] = next(g for g in a.groups()[1:] if g is not None)
        inner = ""
        if not m.group(2).rstrip().endswith("/"):  # not self-closing: the label follows
            lm = _LABEL.match(text, m.end())
            inner = lm.group(1) if lm else ""
        label = _label(attrs, inner)
        source: PointFormat = "coords" if "coords" in attrs else (
            "points" if m.group(1).lower() == "points" else "point")
        for f in _fractions(attrs):
            if f is None:
                malformed += 1
                continue
            fx, fy = f
            if not (0.0 <= fx <= 1.0 and 0.0 <= fy <= 1.0):
                outside += 1
                continue
            uv = (min(fx * width, width - 1.0), min(fy * height, height - 1.0))
            i = near.find(uv)
            if i is not None:
                merged += 1
                if not kept[i].label and label:  # the earlier point keeps its place, gains a name
                    kept[i] = MolmoPoint(kept[i].uv, label, kept[i].source)
                continue
            near.add(uv, len(kept))
            kept.append(MolmoPoint(uv, label, source))
    return PointParse(tuple(kept), tags, outside, merged, malformed,
                      bool(_NONE.search(text)) and not kept)
