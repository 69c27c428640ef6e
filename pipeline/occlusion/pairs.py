"""What the learned occlusion estimator sees of two neighbouring marks: an RGB-D window
around where their regions meet, and numbers measured along their shared border.

A pair of marks is scored only when their regions, each grown by :data:`NEAR_PX` pixels,
meet (the *zone*): regions farther apart than twice that cannot lie on one another in a
top-down view, whatever their depths. For each such pair, in both orders ``(a, b)``:

* a window of :data:`WINDOW` x :data:`WINDOW` pixels (at :data:`REFERENCE_FX`; scaled with
  the focal length and resized back for other cameras) centred on the zone, with
  :data:`CHANNELS` channels: height above the bin floor (``HEIGHT_SCALE`` [m] -> 1), the
  region of ``a``, the region of ``b``, every other region, and RGB. What the regions lost
  to the background (a target's low-lying pixels beside its occluder) is still in the
  height channel;
* :data:`SCALAR_NAMES`: the rules estimator's unpruned border votes in both directions
  (:func:`pipeline.reasoning.obstruction.estimate_occlusion` with ``prune=False``: border
  pixels with a depth step, the step, the share of the outline, the slope of the lower
  side), the contact without a step, the heights of both regions overall and in the zone,
  what lies unlabelled in the zone (its share and height), and the sizes.

Lengths are in pixels of the reference camera (so a D415 view reads like a 640x480 one),
heights in metres above the floor scaled by 10. Truth is never read: only depth, RGB and
the perceived regions.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import networkx as nx
import numpy as np

from pipeline.reasoning.obstruction import estimate_occlusion
from pipeline.recognize.crops import HEIGHT_SCALE, floor_depth_of

NEAR_PX = 4  # [px at REFERENCE_FX] each region is grown by this much to find its neighbours
WINDOW = 48  # [px at REFERENCE_FX] side of the window around the zone
REFERENCE_FX = 554.256  # [px] the focal length of the default 640x480 camera
CHANNELS = 7  # height, region a, region b, other regions, R, G, B
SCALAR_NAMES = (
    "ab_pairs", "ab_gap_cm", "ab_fraction", "ab_slope_cm",
    "ba_pairs", "ba_gap_cm", "ba_fraction", "ba_slope_cm",
    "contact", "a_height", "a_top", "b_height", "b_top",
    "a_zone_height", "b_zone_height", "zone_free_share", "zone_free_height",
    "log_a_area", "log_b_area", "log_zone", "zone_a_share", "zone_b_share",
)


@dataclass(frozen=True)
class PairInputs:
    """The scored ordered pairs of one view: ``pairs`` (N, 2) mark ids (a, b), asking
    whether a lies on b; ``images`` (N, CHANNELS, WINDOW, WINDOW) uint8; ``scalars``
    (N, len(SCALAR_NAMES)) float32; ``rules`` the rules estimator's unpruned graph (its
    border votes and contacts), reused for the edges' attributes."""

    pairs: np.ndarray
    images: np.ndarray
    scalars: np.ndarray
    rules: nx.DiGraph

    def __len__(self) -> int:
        return len(self.pairs)


def _grown(region: np.ndarray, box: tuple[int, int, int, int], r: int
           ) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """``region`` grown by ``r`` px, cut to its box widened by ``r`` (y0, y1, x0, x1)."""
    H, W = region.shape
    y0, y1, x0, x1 = box
    y0, y1, x0, x1 = max(0, y0 - r), min(H, y1 + r), max(0, x0 - r), min(W, x1 + r)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    g = cv2.dilate(region[y0:y1, x0:x1].view(np.uint8), k).astype(bool)
    return g, (y0, y1, x0, x1)


def _box(region: np.ndarray) -> tuple[int, int, int, int] | None:
    x, y, w, h = cv2.boundingRect(region.view(np.uint8))
    return None if w == 0 else (y, y + h, x, x + w)


def _overlap(a: tuple[int, int, int, int], b: tuple[int, int, int, int]
             ) -> tuple[int, int, int, int] | None:
    y0, y1, x0, x1 = max(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), min(a[3], b[3])
    return (y0, y1, x0, x1) if y0 < y1 and x0 < x1 else None


def _cut(X: np.ndarray, box: tuple[int, int, int, int], at: tuple[int, int, int, int]
         ) -> np.ndarray:
    """The part of ``X`` (cut to ``box``) inside ``at`` (a sub-box of it)."""
    return X[at[0] - box[0]:at[1] - box[0], at[2] - box[2]:at[3] - box[2]]


def _window(X: np.ndarray, cy: int, cx: int, side: int, fill: float) -> np.ndarray:
    """The ``side`` x ``side`` window of ``X`` (H, W[, C]) centred on (cy, cx), ``fill``
    outside the image."""
    H, W = X.shape[:2]
    y0, x0 = cy - side // 2, cx - side // 2
    out = np.full((side, side, *X.shape[2:]), fill, dtype=X.dtype)
    sy0, sx0 = max(0, y0), max(0, x0)
    sy1, sx1 = min(H, y0 + side), min(W, x0 + side)
    if sy0 < sy1 and sx0 < sx1:
        out[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = X[sy0:sy1, sx0:sx1]
    return out


def _median(x: np.ndarray) -> float:
    return float(np.median(x)) if len(x) else 0.0


def pair_inputs(rgb: np.ndarray, depth: np.ndarray, regions: Mapping[int, np.ndarray],
                fx: float, floor_depth: float | None = None) -> PairInputs:
    """The inputs of every scored ordered pair of ``regions`` (mark id -> (H, W) bool) in
    an RGB-D view (``rgb`` (H, W, 3) uint8, ``depth`` (H, W) [m], NaN for none); ``fx``
    the focal length [px], ``floor_depth`` [m] (default: estimated from the depth)."""
    floor = floor_depth_of(depth) if floor_depth is None else float(floor_depth)
    scale = fx / REFERENCE_FX
    ids = sorted(int(i) for i in regions if regions[i].any())
    masks = {i: np.asarray(regions[i], dtype=bool) for i in ids}
    rules = estimate_occlusion(depth, masks, prune=False)
    empty = PairInputs(np.zeros((0, 2), np.int64), np.zeros((0, CHANNELS, WINDOW, WINDOW), np.uint8),
                       np.zeros((0, len(SCALAR_NAMES)), np.float32), rules)
    if len(ids) < 2:
        return empty
    with np.errstate(invalid="ignore"):
        height = np.clip(np.nan_to_num(floor - depth, nan=0.0), 0.0, None).astype(np.float32)
    label = np.zeros(depth.shape, np.int32)
    for i in ids:
        label[masks[i]] = i
    r = max(1, round(NEAR_PX * scale))
    boxes = {i: _box(masks[i]) for i in ids}
    grown = {i: _grown(masks[i], boxes[i], r) for i in ids}  # type: ignore[arg-type]
    heights = {i: height[masks[i]] for i in ids}
    area = {i: float(len(heights[i])) / scale ** 2 for i in ids}
    level = {i: [10 * float(np.median(h)), 10 * float(np.percentile(h, 90))]
             for i, h in heights.items()}
    contact = rules.graph.get("contact", {})
    side = max(8, round(WINDOW * scale))
    h_img = np.clip(height / HEIGHT_SCALE, 0, 1)
    pairs: list[tuple[int, int]] = []
    images: list[np.ndarray] = []
    scalars: list[list[float]] = []
    for k, a in enumerate(ids):
        ga, ba = grown[a]
        for b in ids[k + 1:]:
            gb, bb = grown[b]
            at = _overlap(ba, bb)
            if at is None:
                continue
            zone = _cut(ga, ba, at) & _cut(gb, bb, at)
            if not zone.any():
                continue
            zl = label[at[0]:at[1], at[2]:at[3]][zone]
            zh = height[at[0]:at[1], at[2]:at[3]][zone]
            ys, xs = np.nonzero(zone)
            cy, cx = int(round(ys.mean())) + at[0], int(round(xs.mean())) + at[2]
            win_h = _window(h_img, cy, cx, side, 0.0)
            win_l = _window(label, cy, cx, side, 0)
            win_rgb = _window(rgb, cy, cx, side, 0)
            if side != WINDOW:
                win_h = cv2.resize(win_h, (WINDOW, WINDOW), interpolation=cv2.INTER_AREA)
                win_l = cv2.resize(win_l, (WINDOW, WINDOW), interpolation=cv2.INTER_NEAREST)
                win_rgb = cv2.resize(win_rgb, (WINDOW, WINDOW), interpolation=cv2.INTER_AREA)
            free = zl == 0
            common = [float(contact.get((a, b), 0.0))]
            zone_n = float(len(zl))
            for x, y in ((a, b), (b, a)):
                pairs.append((x, y))
                img = np.empty((CHANNELS, WINDOW, WINDOW), np.uint8)
                img[0] = np.round(win_h * 255)
                img[1] = (win_l == x) * 255
                img[2] = (win_l == y) * 255
                img[3] = ((win_l != x) & (win_l != y) & (win_l > 0)) * 255
                img[4:] = win_rgb.transpose(2, 0, 1)
                images.append(img)
                s: list[float] = []
                for p, q in ((x, y), (y, x)):
                    e = rules.edges[p, q] if rules.has_edge(p, q) else None
                    s += ([np.log1p(e["pairs"] / scale), 100 * e["gap"], e["border_fraction"],
                           100 * e["slope"]] if e else [0.0, 0.0, 0.0, 0.0])
                s += [np.log1p(common[0] / scale)]
                s += level[x] + level[y]
                s += [10 * _median(zh[zl == x]), 10 * _median(zh[zl == y]),
                      float(free.mean()), 10 * _median(zh[free]),
                      float(np.log1p(area[x])), float(np.log1p(area[y])),
                      float(np.log1p(zone_n / scale ** 2)),
                      float((zl == x).mean()), float((zl == y).mean())]
                scalars.append(s)
    if not pairs:
        return empty
    return PairInputs(np.array(pairs, np.int64), np.stack(images),
                      np.array(scalars, np.float32), rules)
