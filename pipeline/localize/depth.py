"""``depth`` localizer: no truth. Segments the bin's contents from RGB-D geometry and
colour, and points at each segment.

1. Foreground: pixels whose world point lies inside the red bin's footprint (shrunk by
   ``wall_margin``) and at least ``min_height`` above its floor (the workcell is known
   from calibration, as on the real robot).
2. Boundaries: depth discontinuities (neighbouring pixels more than ``depth_jump`` apart)
   and, if ``colour_edges``, Canny edges on CIELAB; thickened by one pixel. Colour edges
   are off by default: on these scenes they split multi-coloured objects far more often
   than they separate touching objects of equal height.
3. Segments: connected components of foreground minus boundaries; neighbours are then
   merged when the surface is continuous across their border (median depths within
   ``merge_depth``) and their colours agree (mean CIELAB within ``merge_colour``), which
   undoes splits along texture (labels, facelets) and along steep but smooth sides.
4. Parts of one object cut apart by a depth step inside it (a stapler's top and base),
   or by another object lying across it, are joined when the learned recognizer names
   both the same class and their union fits one object of that class
   (:mod:`pipeline.localize.merge_parts`; ``join_parts=False`` turns it off).
5. Each segment of at least ``min_area`` pixels gets a mark at its interior point.
   Labels are empty: the marks carry no class (the recognizer names them later).
   ``locate_regions`` also returns each mark's segment; the pipeline grows the marks'
   regions from them (:func:`pipeline.segment.watershed.watershed_regions`), which keeps
   an object's low-lying pixels that a region grown from its point loses to the floor.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from pipeline.localize.merge_parts import MergeConfig, merge_parts
from pipeline.localize.points import interior_point
from pipeline.records import Mark
from scenes.views import Observation
from scenes.workcell import Bin, Workcell


@dataclass(frozen=True)
class DepthLocalizerConfig:
    min_height: float = 0.006  # [m] above the bin floor
    wall_margin: float = 0.004  # [m] inside the walls
    depth_jump: float = 0.004  # [m] between neighbouring pixels
    colour_edges: bool = False  # also cut at colour edges (splits labels and facelets)
    canny_low: int = 100
    canny_high: int = 250
    merge_depth: float = 0.006  # [m] across a shared border
    merge_colour: float = 40.0  # CIELAB distance of mean colours
    border: int = 3  # [px] band on each side of a shared border
    min_area: int = 150  # [px] at 640x480, scaled with image area
    bin: Bin = field(default_factory=lambda: Workcell.default().red_bin)


def foreground(obs: Observation, cfg: DepthLocalizerConfig,
               window: tuple[slice, slice] | None = None) -> np.ndarray:
    """(H, W) bool: pixels of things in the bin, above its floor (only within the image
    rows and columns ``window`` when given; False outside it)."""
    H, W = obs.depth.shape
    depth = obs.depth
    if window is not None:
        depth = np.full_like(obs.depth, np.nan)
        depth[window] = obs.depth[window]
    pts, uv = obs.camera.depth_to_points(depth)
    b = cfg.bin
    inside = ((np.abs(pts[:, 0] - b.centre[0]) < b.inner_x / 2 - cfg.wall_margin)
              & (np.abs(pts[:, 1] - b.centre[1]) < b.inner_y / 2 - cfg.wall_margin)
              & (pts[:, 2] > b.floor_z + cfg.min_height))
    fg = np.zeros((H, W), bool)
    fg[uv[inside, 1], uv[inside, 0]] = True
    return fg


def boundaries(obs: Observation, cfg: DepthLocalizerConfig) -> np.ndarray:
    """(H, W) bool: depth jumps and colour edges, one pixel thick each side."""
    d = np.nan_to_num(obs.depth.astype(np.float32), nan=10.0)
    jump = np.zeros(d.shape, bool)
    jump[:, 1:] |= np.abs(np.diff(d, axis=1)) > cfg.depth_jump
    jump[1:, :] |= np.abs(np.diff(d, axis=0)) > cfg.depth_jump
    edges = np.zeros(d.shape, bool)
    if cfg.colour_edges:
        lab = cv2.cvtColor(cv2.GaussianBlur(obs.rgb, (3, 3), 0), cv2.COLOR_RGB2LAB)
        for c in range(3):
            edges |= cv2.Canny(lab[..., c], cfg.canny_low, cfg.canny_high) > 0
    return cv2.dilate((jump | edges).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0


def segment_labels(obs: Observation, cfg: DepthLocalizerConfig) -> np.ndarray:
    """(H, W) int32 label image of the object segments: 0 where there is none, k for the
    k-th largest (k = 1, 2, ...); pieces under ``cfg.min_area`` are 0."""
    H, W = obs.depth.shape
    scale = H * W / (640 * 480)
    free = foreground(obs, cfg) & ~boundaries(obs, cfg)
    n, labels = cv2.connectedComponents(free.astype(np.uint8), connectivity=4)
    labels = _merge_continuous(labels, n, obs, cfg, min_piece=max(5, int(10 * scale)))
    ids, areas = np.unique(labels[labels > 0], return_counts=True)
    min_area = max(20, int(cfg.min_area * scale))
    keep = [int(i) for i, a in sorted(zip(ids, areas), key=lambda t: -t[1]) if a >= min_area]
    rank = np.zeros(int(labels.max()) + 1, np.int32)
    rank[keep] = np.arange(1, len(keep) + 1, dtype=np.int32)
    return rank[labels]


def segments(obs: Observation, cfg: DepthLocalizerConfig) -> list[np.ndarray]:
    """Object segments (bool masks), largest first."""
    labels = segment_labels(obs, cfg)
    return [labels == k for k in range(1, int(labels.max()) + 1)]


def _merge_continuous(labels: np.ndarray, n: int, obs: Observation, cfg: DepthLocalizerConfig,
                      min_piece: int) -> np.ndarray:
    """Union neighbouring segments whose border is depth-continuous and colour-alike."""
    lab = cv2.cvtColor(obs.rgb, cv2.COLOR_RGB2LAB).reshape(-1, 3).astype(np.float32)
    depth = np.nan_to_num(obs.depth, nan=10.0).reshape(-1)
    flat = labels.reshape(-1)
    counts = np.bincount(flat, minlength=n)
    mean_lab = np.zeros((n, 3), np.float32)
    for c in range(3):
        mean_lab[:, c] = np.bincount(flat, weights=lab[:, c], minlength=n) / np.maximum(counts, 1)
    parent = list(range(n))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    k = 2 * cfg.border + 1
    kernel = np.ones((k, k), np.uint8)
    # neighbour pairs: which labels a dilated label reaches
    for a in range(1, n):
        if counts[a] < min_piece:
            continue
        ys, xs = np.nonzero(labels == a)
        y0, y1 = max(ys.min() - k, 0), min(ys.max() + k + 1, labels.shape[0])
        x0, x1 = max(xs.min() - k, 0), min(xs.max() + k + 1, labels.shape[1])
        win = labels[y0:y1, x0:x1]
        me = (win == a).astype(np.uint8)
        ring = (cv2.dilate(me, kernel) > 0) & (win > 0) & (win != a)
        for b in np.unique(win[ring]):
            b = int(b)
            if b < a or counts[b] < min_piece or find(a) == find(b):
                continue
            near_b = ring & (win == b)
            near_a = (cv2.dilate(near_b.astype(np.uint8), kernel) > 0) & (me > 0)
            win_d = depth.reshape(labels.shape)[y0:y1, x0:x1]
            gap = abs(float(np.median(win_d[near_a])) - float(np.median(win_d[near_b])))
            colour = float(np.linalg.norm(mean_lab[a] - mean_lab[b]))
            if gap < cfg.merge_depth and colour < cfg.merge_colour:
                parent[find(b)] = find(a)
    roots = np.array([find(i) for i in range(n)])
    roots[0] = 0
    return roots[labels]


@dataclass
class DepthLocalizer:
    """Marks at the depth segments' interior points; with ``join_parts`` (the default)
    touching segments the learned recognizer names the same class are joined when they
    fit one object of it (:mod:`pipeline.localize.merge_parts`)."""

    config: DepthLocalizerConfig = field(default_factory=DepthLocalizerConfig)
    name: str = "depth"
    join_parts: bool = True
    merge: MergeConfig = field(default_factory=MergeConfig)
    recognizer: Any = field(default=None, repr=False, compare=False)
    """What names the parts: the pipeline's learned recognizer (:meth:`share_recognizer`),
    else one of the shipped weights, loaded on first use."""

    def share_recognizer(self, recognizer: Any) -> None:
        """Name parts with the pipeline's own learned recognizer (one model in memory, one
        weights load) instead of loading another."""
        from pipeline.recognize import LearnedRecognizer

        if self.recognizer is None and isinstance(recognizer, LearnedRecognizer):
            self.recognizer = recognizer

    def locate(self, obs: Observation) -> list[Mark]:
        return self.locate_regions(obs)[0]

    def locate_regions(self, obs: Observation) -> tuple[list[Mark], dict[int, np.ndarray]]:
        """The marks and the segment each was placed in (mark id -> (H, W) bool)."""
        segs = segments(obs, self.config)
        if self.join_parts and len(segs) > 1:
            if self.recognizer is None:
                from pipeline.recognize import LearnedRecognizer

                self.recognizer = LearnedRecognizer()
            segs = merge_parts(obs, segs, self.recognizer, self.merge)
        pts = [interior_point(m) for m in segs]
        # number left-to-right, top-to-bottom in rows, as a person reads
        order = sorted(range(len(pts)), key=lambda i: (round(pts[i][1] / 80), pts[i][0]))
        marks = [Mark(k + 1, pts[i], "") for k, i in enumerate(order)]
        return marks, {m.id: segs[i] for m, i in zip(marks, order, strict=True)}
