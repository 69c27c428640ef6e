"""Join the parts of one object that the depth segmentation cut apart.

Depth steps inside one object (a stapler's top over its base, a spray bottle's head over
its body, a hammer's head beside its handle) split it into several segments, so it gets
several marks. Touching segments are joined when the learned recognizer is sure both are
the same class and their union is no longer than that class can be (the catalog's
``size_range`` upper bound, with ``size_slack``): two touching dice stay two, a stapler's
two halves become one. Truth-free: the recognizer sees what the localizer sees.

Segments are joined greedily, most confident pairs first; a joined segment is
recognised again before it can join a third.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.localize.points import interior_point
from pipeline.records import Mark, Recognition
from scenes.views import Observation


@dataclass(frozen=True)
class MergeConfig:
    """``touch_px`` [px at 640x480]: segments closer than this touch (the depth-jump band
    between them is about 2 px); ``min_confidence`` of the recognizer for both parts;
    ``size_slack``: the union may be this much longer than the class's largest size."""

    touch_px: int = 4
    min_confidence: float = 0.6
    size_slack: float = 1.15


def longest_extent(obs: Observation, mask: np.ndarray) -> float:
    """The longest side [m] of the smallest rectangle around the mask's points in the
    table plane (world x, y), or inf without depth."""
    ys, xs = np.nonzero(mask)
    z = obs.depth[ys, xs]
    ok = np.isfinite(z) & (z > 0)
    if ok.sum() < 3:
        return float("inf")
    pts = obs.camera.deproject(np.stack([xs[ok], ys[ok]], axis=1).astype(float), z[ok])
    (_, _), (w, h), _ = cv2.minAreaRect(pts[:, :2].astype(np.float32))
    return float(max(w, h))


def _recognize(recognizer, obs: Observation, segs: Sequence[np.ndarray]
               ) -> list[Recognition | None]:
    marks = [Mark(k + 1, interior_point(s), "") for k, s in enumerate(segs)]
    out = recognizer.recognize(obs, marks, {m.id: s for m, s in zip(marks, segs, strict=True)})
    return [out.get(k + 1) for k in range(len(segs))]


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
    while True:
        grown = [cv2.dilate(s.astype(np.uint8), kernel) > 0 for s in segs]
        pairs = []
        for i in range(len(segs)):
            if not _sure(recs[i], cfg):
                continue
            for j in range(i + 1, len(segs)):
                if (id(segs[i]), id(segs[j])) in refused or not _sure(recs[j], cfg) \
                        or recs[j].class_name != recs[i].class_name \
                        or not (grown[i] & segs[j]).any():
                    continue
                pairs.append((min(recs[i].confidence, recs[j].confidence), i, j))
        for _, i, j in sorted(pairs, reverse=True):
            union = segs[i] | segs[j]
            name = recs[i].class_name
            if longest_extent(obs, union) <= get_class(name).size_range[1] * cfg.size_slack:
                keep = [k for k in range(len(segs)) if k not in (i, j)]
                segs = [segs[k] for k in keep] + [union]
                recs = [recs[k] for k in keep] + _recognize(recognizer, obs, [union])
                break
            refused.add((id(segs[i]), id(segs[j])))
        else:
            return sorted(segs, key=lambda s: -int(s.sum()))
