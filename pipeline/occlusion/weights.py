"""The occlusion estimator's weights file: safetensors, with what is needed to use it in
the file's metadata.

Tensors: the network's ``state_dict`` under ``net.*``. Metadata (strings): ``format``
(:data:`FORMAT`), ``config`` (:class:`~pipeline.occlusion.model.OcclusionNetConfig` as
JSON), ``scalars`` (the input names, JSON; they must be
:data:`~pipeline.occlusion.pairs.SCALAR_NAMES`), ``temperature`` (fitted on held-out
scenes), ``threshold`` (the calibrated probability from which a pair is an edge),
``unsure_low`` and ``unsure_high`` (the band of probabilities an edge or a dropped pair is
reported as unsure in) and ``training`` (JSON: the command, seed and data that made it).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.occlusion.model import OcclusionNet, OcclusionNetConfig
from pipeline.occlusion.pairs import SCALAR_NAMES
from pipeline.recognize.weights import read_tensors, write_tensors
from scenes.errors import FreeGraspError

FORMAT = "freegrasp-occlusion-1"
WEIGHTS_NAME = "occlusion.safetensors"
SHIPPED_DIR = Path(__file__).resolve().parent / "weights"
REBUILD = "freegrasp train occlusion --out pipeline/occlusion/weights"


class OcclusionWeightsError(FreeGraspError):
    """A missing, corrupt or foreign occlusion weights file; says how to rebuild it."""


@dataclass
class OcclusionCalibration:
    """Softmax ``temperature``; ``threshold`` the probability from which a pair is an edge;
    probabilities in [``unsure_low``, ``unsure_high``) are reported as unsure."""

    temperature: float = 1.0
    threshold: float = 0.5
    unsure_low: float = 0.3
    unsure_high: float = 0.7


@dataclass
class OcclusionWeights:
    net: OcclusionNet
    calibration: OcclusionCalibration
    training: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None


def save_weights(path: Path, w: OcclusionWeights) -> Path:
    tensors = {f"net.{k}": v.detach().contiguous().clone() for k, v in w.net.state_dict().items()}
    c = w.calibration
    meta = {"format": FORMAT, "config": json.dumps(w.net.config.to_json()),
            "scalars": json.dumps(list(SCALAR_NAMES)), "temperature": repr(float(c.temperature)),
            "threshold": repr(float(c.threshold)), "unsure_low": repr(float(c.unsure_low)),
            "unsure_high": repr(float(c.unsure_high)),
            "training": json.dumps(w.training, default=str)}
    return write_tensors(path, tensors, meta)


def weights_file(path: Path | None = None) -> Path:
    """The weights file ``path`` names: itself, ``occlusion.safetensors`` in it if it is a
    folder, or the shipped one if None."""
    path = Path(path) if path is not None else SHIPPED_DIR / WEIGHTS_NAME
    return path / WEIGHTS_NAME if path.is_dir() else path


def load_weights(path: Path | None = None) -> OcclusionWeights:
    """Read a weights file (default: the shipped one); a missing, damaged or foreign file
    is an :class:`OcclusionWeightsError` naming it and the command that rebuilds it."""
    path = weights_file(path)
    if not path.is_file():
        raise OcclusionWeightsError(
            f"{path}: the occlusion estimator's weights file is missing; rebuild it with "
            f"`{REBUILD}`, or set [reasoner.occlusion] estimator = \"rules\"")
    try:
        meta, tensors = read_tensors(path, FORMAT)
        if json.loads(meta["scalars"]) != list(SCALAR_NAMES):
            raise ValueError("its pair inputs are not the ones this version computes")
        net = OcclusionNet(OcclusionNetConfig.from_json(json.loads(meta["config"])))
        net.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})
        cal = OcclusionCalibration(float(meta["temperature"]), float(meta["threshold"]),
                                   float(meta["unsure_low"]), float(meta["unsure_high"]))
    except Exception as err:  # safetensors, json, torch: the file is not what it should be
        raise OcclusionWeightsError(f"{path}: not a readable occlusion weights file ({err}); "
                                    f"rebuild it with `{REBUILD}`") from err
    return OcclusionWeights(net.eval(), cal, json.loads(meta.get("training", "{}")), path)
