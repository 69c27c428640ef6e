"""The learned occlusion estimate: a calibrated probability per neighbouring pair of marks
that one lies on the other, and the graph built from them.

:class:`LearnedOcclusion` scores every ordered pair of neighbouring regions
(:func:`pipeline.occlusion.pairs.pair_inputs`) with the shipped network and builds the
graph the reasoner plans on:

* ``a -> b`` is an edge when P(a lies on b) reaches the calibrated ``threshold``;
* of a mutual pair, the more probable direction stays;
* a remaining cycle loses its least probable edge;
* each edge keeps its ``probability`` (also its ``strength``, which the planner's
  weakest-link rule and the grounding's tie-breaks compare) and, where the rules saw one,
  the border votes (``pairs``, ``gap``, ``border_fraction``, ``slope``); an edge whose
  probability is below ``unsure_high`` is marked ``unsure``;
* pairs left out with a probability of at least ``unsure_low`` are kept in
  ``graph.graph["doubtful"]`` ((a, b) -> probability), and the contacts without a depth
  step in ``graph.graph["contact"]``, as the rules keep them.

Reads depth, RGB and the perceived regions only, never truth.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from pathlib import Path

import networkx as nx
import numpy as np
import torch

from pipeline.occlusion.model import to_tensors
from pipeline.occlusion.pairs import PairInputs, pair_inputs
from pipeline.occlusion.weights import OcclusionWeights, load_weights


def probabilities(w: OcclusionWeights, inputs: PairInputs) -> np.ndarray:
    """(N,) calibrated P(a lies on b) of each ordered pair of ``inputs``."""
    if not len(inputs):
        return np.zeros(0)
    images, scalars = to_tensors(inputs.images, inputs.scalars)
    with torch.inference_mode():
        logits = w.net(images, scalars)
    return torch.sigmoid(logits / w.calibration.temperature).double().numpy()


def graph_from_probabilities(ids: list[int], inputs: PairInputs, p: np.ndarray,
                             w: OcclusionWeights) -> nx.DiGraph:
    """The occlusion graph over ``ids`` from each pair's probability (module docstring)."""
    cal = w.calibration
    g = nx.DiGraph()
    g.add_nodes_from(ids)
    g.graph["contact"] = dict(inputs.rules.graph.get("contact", {}))
    g.graph["doubtful"] = {}
    prob = {(int(a), int(b)): float(q) for (a, b), q in zip(inputs.pairs.tolist(), p, strict=True)}
    for (a, b), q in prob.items():
        if q < cal.threshold or prob.get((b, a), 0.0) > q:
            if q >= cal.unsure_low:
                g.graph["doubtful"][(a, b)] = q
            continue
        e = inputs.rules.edges[a, b] if inputs.rules.has_edge(a, b) else {}
        frac = float(e.get("border_fraction", 0.0))
        g.add_edge(a, b, probability=q, strength=q, unsure=q < cal.unsure_high,
                   pairs=float(e.get("pairs", 0.0)), gap=float(e.get("gap", 0.0)),
                   border_fraction=frac, slope=float(e.get("slope", 0.0)), fraction=frac)
    while True:
        try:
            cycle = nx.find_cycle(g)
        except nx.NetworkXNoCycle:
            break
        a, b = min(((u, v) for u, v, *_ in cycle), key=lambda e: g.edges[e]["probability"])
        g.graph["doubtful"][(a, b)] = g.edges[a, b]["probability"]
        g.remove_edge(a, b)
    return g


class LearnedOcclusion:
    """The learned estimator (module docstring); ``weights`` a file or folder (default the
    shipped one), loaded on first use."""

    name = "learned"

    def __init__(self, weights: Path | None = None) -> None:
        self._path = weights
        self._weights: OcclusionWeights | None = None
        self._lock = threading.Lock()

    @property
    def weights(self) -> OcclusionWeights:
        with self._lock:
            if self._weights is None:
                self._weights = load_weights(self._path)
            return self._weights

    def estimate(self, rgb: np.ndarray, depth: np.ndarray, regions: Mapping[int, np.ndarray],
                 fx: float) -> nx.DiGraph:
        """The graph over the ids of ``regions`` (edge a -> b: a lies on b) in an RGB-D
        view: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) [m], focal length ``fx`` [px]."""
        w = self.weights
        inputs = pair_inputs(rgb, depth, regions, fx)
        ids = sorted(int(i) for i in regions)
        return graph_from_probabilities(ids, inputs, probabilities(w, inputs), w)


_SHARED: dict[str, LearnedOcclusion] = {}
_SHARED_LOCK = threading.Lock()


def shared_estimator(weights: Path | None = None) -> LearnedOcclusion:
    """One estimator per weights file for the process (the network loads once)."""
    key = str(weights or "")
    with _SHARED_LOCK:
        if key not in _SHARED:
            _SHARED[key] = LearnedOcclusion(weights)
        return _SHARED[key]
