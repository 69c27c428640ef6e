"""Image geometry without ground truth: the bin's floor rectangle, a region per mark, and
positions normalised to the bin like ``scenes.instructions`` does (x 0..1 left to right,
y 0..1 top to bottom of the bin's inner floor in the image).

Regions: a segmenter may already have them (``ReasonContext.regions``); else
``estimate_regions`` runs a marker-controlled watershed seeded at the marks on the depth
gradient, restricted to pixels above the bin floor.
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
    """Find the red bin's floor: the deepest common depth among red pixels is the floor;
    the floor pixels' extent (robust percentiles) is the rectangle. Falls back to the marks'
    bounding box widened by 15% (or the whole image) when no floor is seen."""
    H, W = depth.shape
    red = red_mask(rgb) & np.isfinite(depth)
    floor_depth = None
    if red.sum() > 0.02 * H * W:
        d = depth[red]
        hist, edges = np.histogram(d, bins=np.arange(d.min(), d.max() + 0.004, 0.002))
        if len(hist):
            # the deepest well-filled depth: the floor, even when objects cover most of it
            # and the wall tops (nearer, a full ring) show more red pixels
            i = int(np.flatnonzero(hist >= 0.25 * hist.max())[-1])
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
                     frame: BinFrame | None = None, depth_weight: float = 40.0,
                     colour_weight: float = 0.0) -> dict[int, np.ndarray]:
    """A region per mark: a marker-controlled watershed (image foresting transform) seeded
    at the marks over the object pixels (above the floor), on the depth gradient [mm/px]
    times ``depth_weight`` plus the Lab colour gradient times ``colour_weight``. A mark on no
    object pixel gets a small disc."""
    from scipy import ndimage as ndi

    H, W = depth.shape
    frame = frame or estimate_bin(rgb, depth, marks)
    fg = foreground(depth, frame)
    ref = frame.floor_depth if frame.floor_depth is not None else float(np.nanmax(depth))
    d = np.where(np.isfinite(depth), depth, ref).astype(np.float32)
    gx = cv2.Sobel(d, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(d, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    G = depth_weight * 1000.0 * np.hypot(gx, gy)
    if colour_weight > 0:
        lab = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2LAB).astype(np.float32)
        for c in range(3):
            cx = cv2.Sobel(lab[..., c], cv2.CV_32F, 1, 0, ksize=3) / 8.0
            cy = cv2.Sobel(lab[..., c], cv2.CV_32F, 0, 1, ksize=3) / 8.0
            G = np.maximum(G, colour_weight * np.hypot(cx, cy))
    cost = np.clip(G, 0, 60000).astype(np.uint16)
    cost[~fg] = 65535
    markers = np.zeros((H, W), dtype=np.int32)
    for k, m in enumerate(marks):
        u, v = int(round(m.uv[0])), int(round(m.uv[1]))
        if 0 <= u < W and 0 <= v < H and fg[v, u]:
            cv2.circle(markers, (u, v), 2, k + 1, -1)
    labels = ndi.watershed_ift(cost, markers) if markers.any() else markers
    out: dict[int, np.ndarray] = {}
    for k, m in enumerate(marks):
        region = (labels == k + 1) & fg
        if region.sum() < 10:
            disc = np.zeros((H, W), dtype=np.uint8)
            u, v = int(round(m.uv[0])), int(round(m.uv[1]))
            cv2.circle(disc, (u, v), 6, 1, -1)
            region = disc.astype(bool)
        out[m.id] = region
    return out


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
