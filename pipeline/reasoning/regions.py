"""Image geometry without ground truth: the bin's floor rectangle, a region per mark, and
positions normalised to the bin like ``scenes.instructions`` does (x 0..1 left to right,
y 0..1 top to bottom of the bin's inner floor in the image).

Regions: a segmenter may already have them (``ReasonContext.extra["regions"]``); else
``estimate_regions`` runs a marker-controlled watershed seeded at the marks on a
depth + colour image, restricted to pixels above the bin floor.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.records import Mark

FLOOR_BAND = 0.006
"""Depth band [m] around the floor's depth that counts as floor."""
ABOVE_FLOOR = 0.004
"""Height [m] above the floor from which a pixel counts as an object."""


@dataclass(frozen=True)
class BinFrame:
    """The bin's floor in the image: pixel rectangle ``(u0, v0, u1, v1)`` and the floor's
    depth [m] (None when unknown); ``source`` how it was found ("floor" from the red
    floor, "marks" from the marks' bounding box)."""

    rect: tuple[float, float, float, float]
    floor_depth: float | None
    source: str

    def normalise(self, uv: tuple[float, float]) -> tuple[float, float]:
        u0, v0, u1, v1 = self.rect
        x = (uv[0] - u0) / max(u1 - u0, 1e-6)
        y = (uv[1] - v0) / max(v1 - v0, 1e-6)
        return float(np.clip(x, 0.0, 1.0)), float(np.clip(y, 0.0, 1.0))


def red_mask(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the red bin's colour (saturated red, any shade)."""
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    return ((h <= 6) | (h >= 174)) & (s >= 140) & (v >= 40)


def estimate_bin(rgb: np.ndarray, depth: np.ndarray, marks: Sequence[Mark] = ()) -> BinFrame:
    """Find the red bin's floor: the most common depth among red pixels is the floor; the
    floor pixels' extent (robust percentiles) is the rectangle. Falls back to the marks'
    bounding box widened by 15% (or the whole image) when no floor is seen."""
    H, W = depth.shape
    red = red_mask(rgb) & np.isfinite(depth)
    floor_depth = None
    if red.sum() > 0.02 * H * W:
        d = depth[red]
        hist, edges = np.histogram(d, bins=np.arange(d.min(), d.max() + 0.004, 0.002))
        if len(hist):
            i = int(np.argmax(hist))
            floor_depth = float(0.5 * (edges[i] + edges[i + 1]))
            floor = red & (np.abs(depth - floor_depth) < FLOOR_BAND)
            v, u = np.nonzero(floor)
            if len(u) > 0.01 * H * W:
                u0, u1 = np.percentile(u, [0.5, 99.5])
                v0, v1 = np.percentile(v, [0.5, 99.5])
                if (u1 - u0) * (v1 - v0) > 0.08 * H * W:
                    return BinFrame((float(u0), float(v0), float(u1), float(v1)), floor_depth,
                                    "floor")
    if marks:
        uv = np.array([m.uv for m in marks], dtype=float)
        (u0, v0), (u1, v1) = uv.min(axis=0), uv.max(axis=0)
        mu, mv = max(0.15 * (u1 - u0), 0.05 * W), max(0.15 * (v1 - v0), 0.05 * H)
        return BinFrame((max(0.0, u0 - mu), max(0.0, v0 - mv), min(W - 1.0, u1 + mu),
                         min(H - 1.0, v1 + mv)), floor_depth, "marks")
    return BinFrame((0.0, 0.0, W - 1.0, H - 1.0), floor_depth, "image")


def foreground(depth: np.ndarray, frame: BinFrame) -> np.ndarray:
    """Pixels of objects: above the floor, inside the floor rectangle (walls excluded)."""
    H, W = depth.shape
    fg = np.isfinite(depth)
    if frame.floor_depth is not None:
        fg &= depth < frame.floor_depth - ABOVE_FLOOR
    if frame.source == "floor":
        u0, v0, u1, v1 = frame.rect
        box = np.zeros((H, W), dtype=bool)
        box[int(max(0, v0)):int(min(H, v1 + 1)), int(max(0, u0)):int(min(W, u1 + 1))] = True
        fg &= box
    return fg


def estimate_regions(rgb: np.ndarray, depth: np.ndarray, marks: Sequence[Mark],
                     frame: BinFrame | None = None) -> dict[int, np.ndarray]:
    """A region per mark by marker-controlled watershed on depth and colour edges, over the
    object pixels (above the floor); a mark on no object pixel gets a small disc."""
    H, W = depth.shape
    frame = frame or estimate_bin(rgb, depth, marks)
    fg = foreground(depth, frame)
    ref = frame.floor_depth if frame.floor_depth is not None else float(np.nanmax(depth))
    height = np.where(np.isfinite(depth), ref - depth, 0.0)
    d8 = np.clip(height / 0.12 * 255.0, 0, 255).astype(np.uint8)
    grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)
    img = np.dstack([d8, grey, hsv[..., 1]])
    markers = np.zeros((H, W), dtype=np.int32)
    markers[~cv2.dilate(fg.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)] = 1
    ids = [m.id for m in marks]
    for k, m in enumerate(marks):
        u, v = int(round(m.uv[0])), int(round(m.uv[1]))
        if 0 <= u < W and 0 <= v < H:
            cv2.circle(markers, (u, v), 3, k + 2, -1)
    cv2.watershed(np.ascontiguousarray(img), markers)
    markers = _fill_lines(markers, depth)
    out: dict[int, np.ndarray] = {}
    for k, mid in enumerate(ids):
        region = (markers == k + 2) & fg
        if region.sum() < 10:
            disc = np.zeros((H, W), dtype=np.uint8)
            u, v = int(round(marks[k].uv[0])), int(round(marks[k].uv[1]))
            cv2.circle(disc, (u, v), 6, 1, -1)
            region = disc.astype(bool)
        out[mid] = region
    return out


def _fill_lines(markers: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Give each watershed line pixel (-1) the label of its 4-neighbour of nearest depth,
    so neighbouring regions touch (the occlusion estimate compares pixels across borders)."""
    line = markers == -1
    if not line.any():
        return markers
    H, W = markers.shape
    M = np.pad(markers, 1, constant_values=-1)
    Dp = np.pad(np.where(np.isfinite(depth), depth, np.inf), 1, constant_values=np.inf)
    d0 = Dp[1:-1, 1:-1]
    best = np.full((H, W), np.inf)
    lab = markers.copy()
    for dy, dx in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        m = M[1 + dy:1 + dy + H, 1 + dx:1 + dx + W]
        d = np.abs(Dp[1 + dy:1 + dy + H, 1 + dx:1 + dx + W] - d0)
        d = np.where(np.isnan(d), np.inf, d)
        take = line & (m > 0) & ((d < best) | ((lab == -1) & (m > 0)))
        lab[take] = m[take]
        best[take] = d[take]
    lab[lab == -1] = 0
    return lab


def label_image(regions: Mapping[int, np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """(H, W) int32: the region id per pixel (0 = none; later regions win overlaps)."""
    L = np.zeros(shape, dtype=np.int32)
    for rid, m in regions.items():
        L[np.asarray(m, dtype=bool)] = int(rid)
    return L


def centroid(mask: np.ndarray) -> tuple[float, float] | None:
    v, u = np.nonzero(mask)
    if len(u) == 0:
        return None
    return float(u.mean()), float(v.mean())
