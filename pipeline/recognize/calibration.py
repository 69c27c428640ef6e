"""What the recognizer's calibration computes from a trained network's outputs: the
predictions and top-1 on a crop set (averaged over turns of each crop), the softmax
temperature, the class centroids and the Gaussian density of the trained classes'
features (for the unseen-object test)."""

from __future__ import annotations

import numpy as np
import torch

from pipeline.recognize.crops import to_tensor
from pipeline.recognize.model import RecognizerNet, forward_views
from pipeline.recognize.training_data import CropSet


@torch.no_grad()
def predict(net: RecognizerNet, data: CropSet, views: int = 1, batch: int = 512
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(class logits, colour logits, features) of every crop, in eval mode, each averaged
    over ``views`` turns of the crop (:func:`~pipeline.recognize.model.forward_views`)."""
    net.eval()
    outs: list[list[np.ndarray]] = [[], [], []]
    for k in range(0, len(data), batch):
        x = torch.from_numpy(to_tensor(data.images[k:k + batch]))
        s = torch.from_numpy(data.scalars[k:k + batch].astype(np.float32))
        for o, t in zip(outs, forward_views(net, x, s, views)):
            o.append(t.numpy())
    return tuple(np.concatenate(o) if o else np.zeros((0, 0)) for o in outs)  # type: ignore[return-value]


def top1(net: RecognizerNet, data: CropSet, views: int) -> dict[str, float]:
    """Top-1 of ``net`` on ``data`` (classes and colours, ``views`` turns averaged) and
    the number of crops."""
    lc, lk, _ = predict(net, data, views)
    return {"class_top1": float((lc.argmax(1) == data.classes).mean()),
            "colour_top1": float((lk.argmax(1) == data.colours).mean()), "crops": len(data)}


def fit_temperature(logits: np.ndarray, labels: np.ndarray) -> float:
    """The softmax temperature in [0.5, 5] that minimises the negative log-likelihood."""
    if not len(labels):
        return 1.0
    best, best_nll = 1.0, float("inf")
    for t in np.exp(np.linspace(np.log(0.5), np.log(5.0), 61)):
        z = logits / t
        z = z - z.max(1, keepdims=True)
        nll = float(np.mean(np.log(np.exp(z).sum(1)) - z[np.arange(len(z)), labels]))
        if nll < best_nll:
            best, best_nll = float(t), nll
    return best


def class_centroids(features: np.ndarray, labels: np.ndarray, n: int) -> np.ndarray:
    """(n, F) unit mean of the unit features of each class (zero for absent classes)."""
    f = features / np.maximum(np.linalg.norm(features, axis=1, keepdims=True), 1e-9)
    out = np.zeros((n, f.shape[1]), np.float32)
    for c in range(n):
        sel = labels == c
        if sel.any():
            m = f[sel].mean(0)
            out[c] = m / max(float(np.linalg.norm(m)), 1e-9)
    return out


def feature_density(features: np.ndarray, labels: np.ndarray, n: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The Gaussian model of the trained classes' raw features: class means (n, F) (zero
    for absent classes) and the precision (F, F) of the shared covariance of the features
    about their class means, shrunk by Ledoit-Wolf (scikit-learn) so it inverts."""
    from sklearn.covariance import LedoitWolf

    f = features.astype(np.float64)
    means = np.zeros((n, f.shape[1]))
    for c in range(n):
        if (labels == c).any():
            means[c] = f[labels == c].mean(0)
    precision = LedoitWolf(assume_centered=True).fit(f - means[labels.astype(int)]).precision_
    return means.astype(np.float32), precision.astype(np.float32)


def centroid_distance(features: np.ndarray, centroids: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Cosine distance of each feature to the centroid of its predicted class."""
    f = features / np.maximum(np.linalg.norm(features, axis=1, keepdims=True), 1e-9)
    return 1.0 - np.einsum("ij,ij->i", f, centroids[predicted])
