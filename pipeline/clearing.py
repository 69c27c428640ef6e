"""Which neighbour is in the way of an object's grasps.

For an object the grasper found no grasp on, the marks next to it are tried one by one:
the neighbour's pixels (its mask, as the pipeline's segmenter draws it) are taken out of
the depth image and the grasper is asked again. A neighbour whose absence gives the
object a grasp is in its way; picking it first clears the way. Everything here is the
pipeline's own perception (marks, regions, masks, depth): no truth.

Neighbours are the marks whose region comes within ``reach`` [m] of the object's mask
in the image (the gripper's half-width beside the pads), nearest first in pixels of
overlap with that band. The probe asks a fallback grasper's fast primary (the antipodal
grasper of ``antipodal-cgn``: its network costs seconds a call on a CPU).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import cv2
import numpy as np

from pipeline.firewall import observation_for
from pipeline.records import Decision

if TYPE_CHECKING:
    from pipeline.step import Pipeline, Proposal

__all__ = ["InTheWay", "marks_in_the_way"]


@dataclass(frozen=True)
class InTheWay:
    """A neighbour ``mark_id`` without which the object would have ``grasps`` candidates,
    the best scoring ``score``."""

    mark_id: int
    grasps: int
    score: float


def marks_in_the_way(pipeline: Pipeline, p: Proposal, reach: float = 0.06,
                     edge: float = 0.01, max_marks: int = 4) -> tuple[InTheWay, ...]:
    """The neighbours of ``p``'s object (no grasp) in the way of its grasps, best first
    (the object's best grasp without them); empty when removing no single one helps.
    A neighbour takes with it the pixels within ``edge`` [m] of its mask that no other
    mark's region claims."""
    if p.mask is None or not p.mask.area or p.decision.mark_id is None:
        return ()
    probe = getattr(pipeline.grasper, "primary", pipeline.grasper)
    seen = observation_for(probe, p.obs)
    target = p.mask.mask
    z = seen.depth[target & np.isfinite(seen.depth)]
    if len(z) == 0:
        return ()
    px_per_m = seen.camera.intrinsics.K[0, 0] / float(np.median(z))
    band = _grown(target, reach * px_per_m)
    near = sorted(((int((region & band & ~target).sum()), m)
                   for m, region in p.regions.items() if m != p.decision.mark_id),
                  reverse=True)
    owner = np.zeros(target.shape, dtype=np.int32)  # 0: no region's
    for m, region in p.regions.items():
        owner[region] = m
    out = []
    for overlap, m in near[:max_marks]:
        if overlap == 0:
            break
        d = Decision(m, "", False, "", p.decision.raw, "ok", p.decision.target_id)
        mask = pipeline.segment(p.obs, d, p.marks, p.regions).mask
        # with the rim no region claims (region borders, the object's edge pixels)
        gone = _grown(mask, edge * px_per_m) & ((owner == 0) | (owner == m)) | mask
        gone &= ~target
        depth = seen.depth.copy()
        depth[gone] = np.nan
        grasps = probe.estimate(replace(seen, depth=depth), p.mask)
        if grasps:
            out.append(InTheWay(m, len(grasps), max(float(g.score) for g in grasps)))
    return tuple(sorted(out, key=lambda b: -b.score))


def _grown(mask: np.ndarray, radius_px: float) -> np.ndarray:
    """``mask`` (H, W) bool dilated by a disc of ``radius_px`` pixels."""
    r = max(1, int(np.ceil(radius_px)))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.dilate(mask.astype(np.uint8), kernel) > 0
