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

With ``grow_px`` set, the decided object's mask is its region grown over the object's
own surface (:func:`grow_over_surface`): the watershed gives the steep side faces of an
object, seen at a slant, to the background, and a grasper or push planner that is given
only the top face takes those sides for a neighbour standing flush against the object.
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
    grow_px: int = 0
    """[px] at 640x480: how far the decided mask grows over its surface (0, the default:
    not at all; 20 helps single objects by walls and corners, not full bins yet)."""
    grow_step: float = 0.006
    """[m] largest depth difference between neighbouring pixels of one surface."""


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


def grow_over_surface(obs: Observation, region: np.ndarray, claimed: np.ndarray,
                      config: WatershedConfig | None = None) -> np.ndarray:
    """``region`` (H, W) bool grown, 4-connected and at most ``grow_px`` steps, over bin
    content that no mark claims (``claimed``: the union of every mark's region) and whose
    depth differs by less than ``grow_step`` from the grown pixel beside it: the object's
    side faces down to the foreground's floor band, not across a depth step onto a
    neighbour nor onto a neighbour's region."""
    cfg = config or WatershedConfig()
    region = np.asarray(region, bool)
    H, W = region.shape
    steps = round(cfg.grow_px * H / 480)
    if steps <= 0 or not region.any():
        return region
    v, u = np.nonzero(region)
    v0, v1 = max(int(v.min()) - steps, 0), min(int(v.max()) + steps + 1, H)
    u0, u1 = max(int(u.min()) - steps, 0), min(int(u.max()) + steps + 1, W)
    window = (slice(v0, v1), slice(u0, u1))
    free = foreground(obs, cfg.foreground, window)[window] & ~np.asarray(claimed, bool)[window]
    d = np.nan_to_num(obs.depth[v0:v1, u0:u1].astype(np.float32), nan=np.inf)
    near = np.abs(np.diff(d, axis=0)) < cfg.grow_step  # rows i and i+1 are one surface
    side = np.abs(np.diff(d, axis=1)) < cfg.grow_step  # columns j and j+1
    grown = region[v0:v1, u0:u1].copy()
    for _ in range(steps):
        new = np.zeros_like(grown)
        new[1:] |= grown[:-1] & near  # from the row above
        new[:-1] |= grown[1:] & near  # from the row below
        new[:, 1:] |= grown[:, :-1] & side
        new[:, :-1] |= grown[:, 1:] & side
        new &= free & ~grown
        if not new.any():
            break
        grown |= new
    out = region.copy()
    out[v0:v1, u0:u1] = grown
    return out


@dataclass
class WatershedSegmenter:
    config: WatershedConfig = field(default_factory=WatershedConfig)
    name: str = "watershed"

    def segment(self, obs: Observation, decision: Decision, marks: Sequence[Mark]) -> Mask:
        """The decided mark's region, grown from a disc at every mark, then over its
        surface (:func:`grow_over_surface`, with ``grow_px`` set)."""
        m = mark_by_id(marks, decision.mark_id)
        return self._grown(obs, m.id, watershed_regions(obs, marks, self.config))

    def segment_in(self, obs: Observation, decision: Decision, marks: Sequence[Mark],
                   regions: Mapping[int, np.ndarray]) -> Mask:
        """The decided mark's region as perception grew it (from its segment where it had
        one), grown over its surface with ``grow_px`` set; :meth:`segment` where ``regions``
        lacks the mark."""
        m = mark_by_id(marks, decision.mark_id)
        if m.id not in regions:
            return self.segment(obs, decision, marks)
        return self._grown(obs, m.id, regions)

    def _grown(self, obs: Observation, mark_id: int,
               regions: Mapping[int, np.ndarray]) -> Mask:
        claimed = np.zeros(obs.depth.shape, bool)
        for r in regions.values():
            claimed |= np.asarray(r, bool)
        region = grow_over_surface(obs, regions[mark_id], claimed, self.config)
        return Mask(region, mark_id, 1.0 if region.any() else 0.0)
