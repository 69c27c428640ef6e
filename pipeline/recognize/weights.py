"""The recognizer's weights file: safetensors, with everything needed to use it in the
file's metadata (network config, class and colour lists, calibration).

Tensors: the network's ``state_dict`` under ``net.*``; ``ood.centroids`` (n_classes,
hidden), the unit-length mean feature of each class on the training crops; ``ood.means``
(n_classes, hidden) and ``ood.precision`` (hidden, hidden), the class means of the raw
features and the inverse of their shared (Ledoit-Wolf shrunk) covariance. Metadata
(strings): ``config`` (:class:`NetConfig` as JSON), ``classes`` and ``colours`` (JSON
lists), ``temperature`` (the softmax temperature fitted on held-out crops),
``ood_threshold`` (the cosine distance to the predicted class's centroid above which an
object counts as one the network never saw), ``ood_mahalanobis_threshold`` (likewise for
the squared Mahalanobis distance to the nearest class mean), ``views`` (the test-time
views the outputs are averaged over, :data:`~pipeline.recognize.model.VIEW_TURNS`; the
temperature and thresholds were fitted on those averages; 1 when absent), ``format``
(:data:`FORMAT`) and ``training`` (JSON: the command, seed and data that made it).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from pipeline.recognize.model import VIEW_TURNS, NetConfig, RecognizerNet
from scenes.errors import FreeGraspError

FORMAT = "freegrasp-recognizer-1"
WEIGHTS_NAME = "recognizer.safetensors"
SHIPPED_DIR = Path(__file__).resolve().parent / "weights"
REBUILD = "freegrasp train recognizer --out pipeline/recognize/weights"


class RecognizerError(FreeGraspError):
    """A missing, corrupt or incompatible recognizer weights file; says how to rebuild it."""


@dataclass
class Calibration:
    """Softmax ``temperature`` and the two unseen-object tests: cosine distance to the
    predicted class's centroid above ``threshold``, squared Mahalanobis distance to the
    nearest class mean (``means``, ``precision``) above ``mahalanobis_threshold``; all
    fitted on the network's outputs averaged over ``views`` turns of each crop."""

    temperature: float = 1.0
    centroids: torch.Tensor | None = None
    threshold: float = 1.0
    means: torch.Tensor | None = None
    precision: torch.Tensor | None = None
    mahalanobis_threshold: float = float("inf")
    views: int = 1


@dataclass
class RecognizerWeights:
    net: RecognizerNet
    classes: tuple[str, ...]
    colours: tuple[str, ...]
    calibration: Calibration
    training: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None


def write_tensors(path: Path, tensors: dict[str, torch.Tensor], meta: dict[str, str]) -> Path:
    """Write a safetensors file of ``tensors`` with string metadata ``meta`` (a temporary
    file, then a rename), making its folder if need be."""
    from safetensors.torch import save

    from scenes.files import atomic_write_bytes

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, save(tensors, metadata=meta))
    return path


def read_tensors(path: Path, file_format: str
                 ) -> tuple[dict[str, str], dict[str, torch.Tensor]]:
    """(metadata, tensors) of a safetensors file whose ``format`` metadata is
    ``file_format``; ValueError (or safetensors' own error) when it is not."""
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata() or {}
        tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 (safe_open API)
    if meta.get("format") != file_format:
        raise ValueError(f"format {meta.get('format')!r}, expected {file_format!r}")
    return meta, tensors


def save_weights(path: Path, w: RecognizerWeights) -> Path:
    tensors = {f"net.{k}": v.detach().contiguous().clone()
               for k, v in w.net.state_dict().items()}
    if w.calibration.centroids is not None:
        tensors["ood.centroids"] = w.calibration.centroids.detach().contiguous().float()
    if w.calibration.means is not None and w.calibration.precision is not None:
        tensors["ood.means"] = w.calibration.means.detach().contiguous().float()
        tensors["ood.precision"] = w.calibration.precision.detach().contiguous().float()
    meta = {"format": FORMAT, "config": json.dumps(w.net.config.to_json()),
            "classes": json.dumps(list(w.classes)), "colours": json.dumps(list(w.colours)),
            "temperature": repr(float(w.calibration.temperature)),
            "ood_threshold": repr(float(w.calibration.threshold)),
            "ood_mahalanobis_threshold": repr(float(w.calibration.mahalanobis_threshold)),
            "views": str(int(w.calibration.views)),
            "training": json.dumps(w.training, default=str)}
    return write_tensors(path, tensors, meta)


def file_sha256(path: Path) -> str:
    """The sha256 of a file's bytes, in hex: how training records name weights files."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def weights_file(path: Path | None = None) -> Path:
    """The weights file ``path`` names: itself, ``recognizer.safetensors`` in it if it is a
    folder, or the shipped one if None (what :class:`LearnedRecognizer` loads by default)."""
    path = Path(path) if path is not None else SHIPPED_DIR / WEIGHTS_NAME
    return path / WEIGHTS_NAME if path.is_dir() else path


def load_weights(path: Path | None = None) -> RecognizerWeights:
    """Read a weights file (default: the shipped one); a missing or damaged file is a
    :class:`RecognizerError` naming it and the command that rebuilds it."""
    path = weights_file(path)
    if not path.is_file():
        raise RecognizerError(f"{path}: the recognizer's weights file is missing; rebuild it "
                              f"with `{REBUILD}` (about an hour on 2 cores), or choose "
                              "--recognizer none")
    try:
        meta, tensors = read_tensors(path, FORMAT)
        config = NetConfig.from_json(json.loads(meta["config"]))
        net = RecognizerNet(config)
        net.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})
        cal = Calibration(float(meta["temperature"]), tensors.get("ood.centroids"),
                          float(meta["ood_threshold"]), tensors.get("ood.means"),
                          tensors.get("ood.precision"),
                          float(meta.get("ood_mahalanobis_threshold", "inf")),
                          int(meta.get("views", "1")))
        if cal.views not in VIEW_TURNS:
            raise ValueError(f"{cal.views} test-time views, expected one of {sorted(VIEW_TURNS)}")
        w = RecognizerWeights(net.eval(), tuple(json.loads(meta["classes"])),
                              tuple(json.loads(meta["colours"])), cal,
                              json.loads(meta.get("training", "{}")), path)
    except RecognizerError:
        raise
    except Exception as err:  # safetensors, json, torch: the file is not what it should be
        raise RecognizerError(f"{path}: not a readable recognizer weights file ({err}); "
                              f"rebuild it with `{REBUILD}`") from err
    if len(w.classes) != config.n_classes or len(w.colours) != config.n_colours:
        raise RecognizerError(f"{path}: {len(w.classes)} classes and {len(w.colours)} colours "
                              f"for a network with {config.n_classes} and {config.n_colours}; "
                              f"rebuild it with `{REBUILD}`")
    return w
