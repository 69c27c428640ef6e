"""Join the parts of one object that the depth segmentation cut apart.

Depth steps inside one object (a stapler's top over its base, a spray bottle's head over
its body, a hammer's head beside its handle) split it into several segments, and an
object lying across another cuts the lower one in two, so one object gets several marks.
Two segments are joined when the learned recognizer is sure both are the same class, they
touch or something lies across the space between them (:func:`bridged`), and their union
fits one object of that class: no longer than the catalog's ``size_range`` upper bound
and no wider than the class's second-longest side (both with ``size_slack``). The width
test keeps apart two bottles lying side by side, which are as long as one; the length
test keeps apart two dice side by side. Truth-free: the recognizer sees what the
localizer sees, and the catalog's shapes are what anyone knows of the classes.

Segments are joined greedily, most confident pairs first; a joined segment is
recognised again before it can join a third.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np
import trimesh

from pipeline.localize.points import interior_point
from pipeline.records import Mark, Recognition
from scenes.views import Observation

_BAND_PX = 2.0  # [px] how far from a shortest line between two pieces counts as between


@dataclass(frozen=True)
class MergeConfig:
    """``touch_px`` [px at 640x480]: segments closer than this touch (the thickened
    depth-jump band between two parts of one object is 2-5 px); ``min_confidence`` of
    the recognizer for both parts; ``size_slack``: the union may be this much longer
    than the class's largest size, ``width_slack`` this much wider than its second side
    (inf: no width test); ``bridge_gap`` [m] and ``bridge_cover``: see :func:`bridged`
    (a cover above 1 joins no pieces that do not touch)."""

    touch_px: int = 6
    min_confidence: float = 0.6
    size_slack: float = 1.15
    width_slack: float = 1.15
    bridge_gap: float = 0.005
    bridge_cover: float = 0.5


CROPS_MERGE = MergeConfig(touch_px=4, width_slack=float("inf"), bridge_cover=2.0)
"""The join rule before pieces across an object and the width test: the recognizer's
training crops (``pipeline.recognize.training_data``) are cut with it, so that
``build_crops`` reproduces the shipped weights' cached crops."""


def floor_extents(obs: Observation, mask: np.ndarray) -> tuple[float, float]:
    """The sides [m] of the smallest rectangle around the mask's points in the table
    plane (world x, y), longest first; (inf, inf) without depth."""
    ys, xs = np.nonzero(mask)
    z = obs.depth[ys, xs]
    ok = np.isfinite(z) & (z > 0)
    if ok.sum() < 3:
        return float("inf"), float("inf")
    pts = obs.camera.deproject(np.stack([xs[ok], ys[ok]], axis=1).astype(float), z[ok])
    (_, _), (w, h), _ = cv2.minAreaRect(pts[:, :2].astype(np.float32))
    return float(max(w, h)), float(min(w, h))


@cache
def class_extents(name: str) -> tuple[float, float, float]:
    """The sides [m] of the smallest box around one object of class ``name`` at its
    largest size, longest first (the catalog's shapes)."""
    from scenes.catalog import get_class

    cls = get_class(name)
    _, ext = trimesh.bounds.oriented_bounds(cls.build(cls.size_range[1], cls.colours[0]).mesh)
    e = sorted((float(x) for x in ext), reverse=True)
    return e[0], e[1], e[2]


def bridged(depth: np.ndarray, a: np.ndarray, b: np.ndarray, gap: float = 0.005,
            cover: float = 0.5) -> bool:
    """Whether something lies across the space between segments ``a`` and ``b``: along
    the shortest ways between them (the pixels within ``_BAND_PX`` of a shortest
    connecting line), at least ``cover`` are more than ``gap`` [m] nearer the camera
    than both pieces beside them. That is how one object looks with another lying across
    it; between two objects apart lies floor, or things no higher than they are.

    Computed in a window around the pair (see :func:`_pair_window`), and on the whole
    image where the band between them reaches the window's edge: the same answer, at a
    fraction of the cost for pieces small against the image."""
    if cover > 1.0 or not a.any() or not b.any():
        return False
    win = _pair_window(a, b)
    out = _bridged_in(depth[win], a[win], b[win], gap, cover, open_edges=True)
    return _bridged_in(depth, a, b, gap, cover, open_edges=False) if out is None else out


def _bridged_in(depth: np.ndarray, a: np.ndarray, b: np.ndarray, gap: float, cover: float,
                open_edges: bool) -> bool | None:
    """:func:`bridged` on these arrays; None where ``open_edges`` and the band between the
    pieces comes within 3 px of the arrays' edge (it may go on beyond it)."""
    da = cv2.distanceTransform((~a).astype(np.uint8), cv2.DIST_L2, 5)
    db = cv2.distanceTransform((~b).astype(np.uint8), cv2.DIST_L2, 5)
    d_ab = float(da[b].min())
    between = (da + db <= d_ab + _BAND_PX) & ~a & ~b
    if not between.any():
        return False
    if open_edges and (between[:3].any() or between[-3:].any()
                       or between[:, :3].any() or between[:, -3:].any()):
        return None
    near_between = cv2.dilate(between.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    beside = []
    for piece in (a, b):
        z = depth[near_between & piece]
        z = z[np.isfinite(z)]
        if len(z) == 0:
            return False
        beside.append(float(np.median(z)))
    z = depth[between]
    with np.errstate(invalid="ignore"):
        near = np.isfinite(z) & (z < min(beside) - gap)
    return float(near.mean()) >= cover


def _pair_window(a: np.ndarray, b: np.ndarray) -> tuple[slice, slice]:
    """The image window :func:`bridged` needs: the bounding box of ``a | b``, grown by
    how far a pixel between them can lie outside it. A pixel p with d_a(p) + d_b(p) <=
    d_ab + band lies in an ellipse whose foci are two points of the pieces at least d_ab
    apart, so within sqrt(band (2 d_ab + band)) / 2 of the line joining them, which lies
    in the box; d_ab is at most the box's diagonal. Beyond that: the 5x5 dilation beside
    the band (2 px), and slack for the chamfer distance's error (under 2 %)."""
    x, y, w, h = cv2.boundingRect((a | b).astype(np.uint8))
    diag = float(np.hypot(w, h))
    pad = int(np.ceil(1.1 * np.sqrt(_BAND_PX * (2 * diag + _BAND_PX)) / 2)) + 4
    H, W = a.shape
    return slice(max(y - pad, 0), min(y + h + pad, H)), slice(max(x - pad, 0), min(x + w + pad, W))


def _recognize(recognizer, obs: Observation, segs: Sequence[np.ndarray]
               ) -> list[Recognition | None]:
    marks = [Mark(k + 1, interior_point(s), "") for k, s in enumerate(segs)]
    out = recognizer.recognize(obs, marks, {m.id: s for m, s in zip(marks, segs, strict=True)})
    return [out.get(k + 1) for k in range(len(segs))]


def _grow(mask: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    return cv2.dilate(mask.astype(np.uint8), kernel) > 0


def _sure(r: Recognition | None, cfg: MergeConfig) -> bool:
    return r is not None and r.sure and r.confidence >= cfg.min_confidence


def merge_parts(obs: Observation, segs: list[np.ndarray], recognizer,
                config: MergeConfig | None = None) -> list[np.ndarray]:
    """``segs`` with the parts of one object joined (see the module docstring), largest
    first."""
    from scenes.catalog import get_class

    cfg = config or MergeConfig()
    if len(segs) < 2:
        return segs
    r = max(1, round(cfg.touch_px * obs.depth.shape[0] / 480))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    segs = list(segs)
    recs = _recognize(recognizer, obs, segs)
    refused: set[tuple[int, int]] = set()  # pairs (by segment identity) that do not fit
    grown = [_grow(s, kernel) for s in segs]  # kept beside segs: only a union is new
    while True:
        pairs = []
        for i in range(len(segs)):
            if not _sure(recs[i], cfg):
                continue
            for j in range(i + 1, len(segs)):
                if (id(segs[i]), id(segs[j])) in refused or not _sure(recs[j], cfg) \
                        or recs[j].class_name != recs[i].class_name \
                        or not ((grown[i] & segs[j]).any()
                                or bridged(obs.depth, segs[i], segs[j], cfg.bridge_gap,
                                           cfg.bridge_cover)):
                    continue
                pairs.append((min(recs[i].confidence, recs[j].confidence), i, j))
        for _, i, j in sorted(pairs, reverse=True):
            union = segs[i] | segs[j]
            name = recs[i].class_name
            long_side, short_side = floor_extents(obs, union)
            if (long_side <= get_class(name).size_range[1] * cfg.size_slack
                    and short_side <= class_extents(name)[1] * cfg.width_slack):
                keep = [k for k in range(len(segs)) if k not in (i, j)]
                segs = [segs[k] for k in keep] + [union]
                grown = [grown[k] for k in keep] + [_grow(union, kernel)]
                recs = [recs[k] for k in keep] + _recognize(recognizer, obs, [union])
                break
            refused.add((id(segs[i]), id(segs[j])))
        else:
            return sorted(segs, key=lambda s: -int(s.sum()))
