"""``watershed`` segmenter: marker-controlled watershed on depth and colour, seeded by all
marks at once, so neighbouring objects compete for pixels.

Markers: a small disc at every mark (one label each), or the mark's whole segment where
the caller has one (``seeds``), and the background (everything that is not bin content,
from the depth localizer's foreground test). The depth localizer's marks bring their own
segments; for marks that are points only (oracle, Molmo), :func:`point_seeds` takes the
depth segment under each point where that point is alone in it. The flooding image is
the depth stretched over the bin contents' depth range, blended with CIELAB lightness by
``colour_weight``. Depth alone worked best on our scenes (median IoU 0.88 with oracle
marks against 0.50 for colour and depth stacked): objects are textured, while their
borders are depth steps.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from pipeline.localize.depth import DepthLocalizerConfig, foreground
from pipeline.records import Decision, Mark, Mask
from pipeline.segment.oracle import mark_by_id
from scenes.views import Observation


@dataclass(frozen=True)
class WatershedConfig:
    seed_radius: int = 3  # [px] at 640x480
    colour_weight: float = 0.0  # 0: depth only, 1: lightness only
    foreground: DepthLocalizerConfig = field(default_factory=DepthLocalizerConfig)


def watershed_regions(obs: Observation, marks: Sequence[Mark],
                      config: WatershedConfig | None = None,
                      seeds: Mapping[int, np.ndarray] | None = None) -> dict[int, np.ndarray]:
    """Region (H, W) bool of every mark, disjoint. ``seeds`` (mark id -> (H, W) bool),
    e.g. the localizer's own segments, seed a mark with its whole segment instead of a
    disc at its point."""
    cfg = config or WatershedConfig()
    H, W = obs.depth.shape
    fg = foreground(obs, cfg.foreground)
    d = obs.depth.copy()
    vals = d[fg & np.isfinite(d)]
    lo, hi = (float(vals.min()), float(vals.max())) if len(vals) else (0.0, 1.0)
    dn = np.clip((np.nan_to_num(d, nan=hi) - lo) / max(hi - lo, 1e-3), 0, 1)
    flood = (1 - cfg.colour_weight) * dn * 255
    if cfg.colour_weight > 0:
        flood = flood + cfg.colour_weight * cv2.cvtColor(obs.rgb, cv2.COLOR_RGB2LAB)[..., 0]
    img = np.repeat(np.clip(flood, 0, 255).astype(np.uint8)[..., None], 3, axis=2)
    markers = np.zeros((H, W), np.int32)
    markers[~cv2.dilate(fg.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)] = 1
    r = max(1, round(cfg.seed_radius * H / 480))
    for m in marks:
        if seeds is not None and m.id in seeds:
            markers[np.asarray(seeds[m.id], bool) & fg] = int(m.id) + 1
        else:
            cv2.circle(markers, (round(m.uv[0]), round(m.uv[1])), r, int(m.id) + 1, -1)
    cv2.watershed(np.ascontiguousarray(img), markers)
    return {m.id: (markers == m.id + 1) & fg for m in marks}


def point_seeds(obs: Observation, marks: Sequence[Mark],
                config: DepthLocalizerConfig | None = None) -> dict[int, np.ndarray]:
    """Seeds for marks that are points only (oracle, Molmo): the depth segment (see
    :func:`pipeline.localize.depth.segment_labels`) under each mark's point, for the marks that
    are alone in their segment. A segment holding two marks (two objects touching at one
    height) seeds neither; a mark off every segment keeps its disc."""
    from pipeline.localize.depth import segment_labels

    label = segment_labels(obs, config or DepthLocalizerConfig())
    under: dict[int, list[int]] = {}
    for m in marks:
        if k := int(label[m.pixel(label.shape)]):
            under.setdefault(k, []).append(m.id)
    return {ids[0]: label == k for k, ids in under.items() if len(ids) == 1}


@dataclass
class WatershedSegmenter:
    config: WatershedConfig = field(default_factory=WatershedConfig)
    name: str = "watershed"

    def segment(self, obs: Observation, decision: Decision, marks: Sequence[Mark]) -> Mask:
        """The decided mark's region, grown from a disc at every mark."""
        m = mark_by_id(marks, decision.mark_id)
        region = watershed_regions(obs, marks, self.config)[m.id]
        return Mask(region, m.id, 1.0 if region.any() else 0.0)

    def segment_in(self, obs: Observation, decision: Decision, marks: Sequence[Mark],
                   regions: Mapping[int, np.ndarray]) -> Mask:
        """The decided mark's region as perception grew it (from its segment where it had
        one); :meth:`segment` where ``regions`` lacks the mark."""
        m = mark_by_id(marks, decision.mark_id)
        if m.id not in regions:
            return self.segment(obs, decision, marks)
        region = np.asarray(regions[m.id], bool)
        return Mask(region, m.id, 1.0 if region.any() else 0.0)
