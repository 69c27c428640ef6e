"""The ``learned`` recognizer: what object, of which colour, is under each mark.

It is the embedded stand-in for what a VLM does by looking: for every mark, the crop of
its region (:mod:`pipeline.recognize.crops`) goes through the trained CNN
(:mod:`pipeline.recognize.model`), its outputs averaged over the crop and its turns as
the weights' calibration says (``views``), and the answer is a calibrated distribution
over the catalog's classes and the colour names (:class:`pipeline.records.Recognition`).
It never reads simulator truth.

It says so when it cannot tell:

* a region under :data:`~pipeline.recognize.crops.MIN_REGION_PIXELS` pixels (a mark on
  nothing, a sliver) -> ``known=False``, "nothing to see";
* an object whose features lie farther from its predicted class's centroid (cosine), or
  from every class mean (Mahalanobis, shared covariance), than the calibrated thresholds
  (an object of a class it never saw) -> ``known=False``, "unlike any object it was
  trained on";
* otherwise the softmax (with the calibrated temperature); a best class under
  ``Recognition.MIN_SURE`` is reported as not sure by the reasoner.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.recognize.crops import floor_depth_of, make_crop, to_tensor
from pipeline.recognize.labels import COLOURS, class_list
from pipeline.recognize.model import forward_views
from pipeline.recognize.weights import REBUILD, RecognizerError, RecognizerWeights, load_weights
from pipeline.records import Mark, Recognition
from scenes.views import Observation

if TYPE_CHECKING:
    import torch

MIN_PROBABILITY = 0.01  # classes and colours listed in a Recognition
TOO_SMALL = "nothing to see: the mark's region is a few pixels"
UNSEEN = "unlike any object it was trained on"


class LearnedRecognizer:
    """The trained CNN as a pipeline stage. ``weights``: a file or folder (default: the
    shipped ``pipeline/recognize/weights``); loaded on first use or by :meth:`warm_up`."""

    name = "learned"

    def __init__(self, weights: Path | str | None = None) -> None:
        self._path = Path(weights) if weights is not None else None
        self._w: RecognizerWeights | None = None
        self._net: torch.nn.Module | None = None  # the weights' net, batch norms fused
        self._nearest_mean: NearestMean | None = None
        self._lock = threading.Lock()

    @property
    def weights(self) -> RecognizerWeights:
        import torch

        from pipeline.recognize.model import fused_for_inference

        with self._lock:
            if self._w is None:
                w = load_weights(self._path)
                if tuple(w.classes) != class_list() or tuple(w.colours) != COLOURS:
                    raise RecognizerError(
                        f"{w.path}: trained for another vocabulary ({len(w.classes)} classes, "
                        f"{len(w.colours)} colours; the catalog has {len(class_list())} and "
                        f"{len(COLOURS)}); retrain it with `{REBUILD}`")
                # channels-last memory: oneDNN's convolutions run 2.5x faster on this CPU
                self._net = fused_for_inference(w.net).to(memory_format=torch.channels_last)
                cal = w.calibration
                if cal.means is not None and cal.precision is not None:
                    self._nearest_mean = NearestMean(cal.means, cal.precision)
                self._w = w
            return self._w

    def warm_up(self) -> None:
        self.weights  # noqa: B018 (loads the file)

    def recognize(self, obs: Observation, marks: Sequence[Mark],
                  regions: Mapping[int, np.ndarray]) -> dict[int, Recognition]:
        """A Recognition for every mark (regions: (H, W) bool per mark id)."""
        import torch

        w = self.weights
        fx = obs.camera.intrinsics.fx
        floor = floor_depth_of(obs.depth)
        crops, ids, out = [], [], {}
        for m in marks:
            region = regions.get(m.id)
            crop = make_crop(obs.rgb, obs.depth, region, fx, floor,
                             size=w.net.config.crop_size) if region is not None else None
            if crop is None:
                out[m.id] = Recognition(m.id, (), (), known=False, reason=TOO_SMALL)
                continue
            crops.append(crop)
            ids.append(m.id)
        if not crops:
            return out
        x = torch.from_numpy(to_tensor(np.stack([c.image for c in crops])))
        s = torch.from_numpy(np.stack([c.scalars for c in crops]).astype(np.float32))
        assert self._net is not None
        cal = w.calibration
        with torch.inference_mode():
            lc, lk, feats = forward_views(self._net, x, s, cal.views)
        p_cls = torch.softmax(lc / cal.temperature, dim=1).numpy()
        p_col = torch.softmax(lk, dim=1).numpy()
        unseen = np.zeros(len(ids), bool)
        if cal.centroids is not None:
            f = torch.nn.functional.normalize(feats, dim=1)
            d = 1.0 - (f * cal.centroids[lc.argmax(1)]).sum(1)
            unseen = (d > cal.threshold).numpy()
        if self._nearest_mean is not None:
            unseen |= (self._nearest_mean(feats) > cal.mahalanobis_threshold).numpy()
        for k, mid in enumerate(ids):
            out[mid] = Recognition(mid, _ranked(w.classes, p_cls[k]), _ranked(w.colours, p_col[k]),
                                   known=not unseen[k], reason=UNSEEN if unseen[k] else "")
        return out


class NearestMean:
    """Squared Mahalanobis distance of features to the nearest of the class ``means`` (C, F)
    under the shared (symmetric) ``precision`` (F, F), expanded as f'Pf - 2 f'(Pm) + m'Pm
    with the class terms computed once, so that no (N, C, F) difference array is formed.
    In float64 torch, on the network's thread pool rather than numpy's BLAS threads."""

    def __init__(self, means: torch.Tensor, precision: torch.Tensor) -> None:
        self.precision = precision.double()
        self.pm = means.double() @ self.precision  # (C, F)
        self.mpm = (self.pm * means.double()).sum(dim=1)  # (C,)

    def __call__(self, features: torch.Tensor) -> torch.Tensor:
        """(N,) distances of ``features`` (N, F)."""
        f = features.double()
        d = ((f @ self.precision) * f).sum(dim=1)[:, None] - 2.0 * f @ self.pm.T + self.mpm
        return d.clamp_min(0.0).min(dim=1).values


def mahalanobis_to_nearest(features: np.ndarray, means: np.ndarray,
                           precision: np.ndarray) -> np.ndarray:
    """:class:`NearestMean` on arrays: (N,) distances of ``features`` (N, F)."""
    import torch

    gate = NearestMean(torch.from_numpy(means), torch.from_numpy(precision))
    return gate(torch.from_numpy(features)).numpy()


def _ranked(names: Sequence[str], p: np.ndarray) -> tuple[tuple[str, float], ...]:
    order = np.argsort(-p)
    return tuple((names[i], round(float(p[i]), 4)) for i in order if p[i] >= MIN_PROBABILITY) \
        or ((names[int(order[0])], round(float(p[order[0]]), 4)),)


class NoRecognizer:
    """``none``: marks stay as the localizer left them (a VLM reasoner recognises by itself)."""

    name = "none"

    def recognize(self, obs: Observation, marks: Sequence[Mark],
                  regions: Mapping[int, np.ndarray]) -> dict[int, Recognition]:
        return {}
