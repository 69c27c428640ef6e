"""Resuming an interrupted training run: ``checkpoint.pt`` in the run's ``--out`` folder.

Training the shipped recognizer takes hours on two CPU cores, longer than a machine may
stay up. After every epoch :func:`save_checkpoint` writes, atomically, everything the next
epoch depends on: the net's, optimizer's and schedule's state, the batch and augmentation
generator's state, torch's generator, the epochs' history and the training seconds so far.
Run again with the same ``--out``, settings and crops, training goes on from the last
finished epoch and ends with the weights an uninterrupted run gives, to the bit (the CPU
algorithms are deterministic). A checkpoint of other settings or other crops is refused,
never mixed in. The finished run deletes its checkpoint.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pipeline.recognize.training_data import CropSet
from pipeline.recognize.weights import RecognizerError

CHECKPOINT = "checkpoint.pt"
_NOT_TRAINING = ("workers",)  # settings that do not change what is trained


def _settings(config: Any) -> dict[str, Any]:
    d = json.loads(json.dumps(asdict(config), sort_keys=True))
    return {k: v for k, v in d.items() if k not in _NOT_TRAINING}


def arrays_fingerprint(*arrays: np.ndarray) -> str:
    """A short hash of ``arrays``: their dtypes, shapes and bytes, in order."""
    h = hashlib.blake2b(digest_size=12)
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def crops_fingerprint(data: CropSet) -> str:
    """A short hash of the crops: their labels and scenes, and every 97th image."""
    return arrays_fingerprint(data.classes, data.colours, data.scene, data.images[::97],
                              data.scalars[::97])


@dataclass
class TrainingState:
    """What training needs to go on after ``epoch`` finished epochs."""

    epoch: int
    step: int
    net: dict[str, torch.Tensor]
    optimizer: dict[str, Any]
    schedule: dict[str, Any]
    batch_rng: dict[str, Any]  # numpy bit generator state
    torch_rng: torch.Tensor
    history: list[dict[str, float]]
    train_seconds: float  # [s] spent training before this process

    def restore(self, net: torch.nn.Module, optimizer: Any, schedule: Any,
                batch_rng: np.random.Generator) -> None:
        """Put the network, optimizer, schedule and both random streams where they were."""
        net.load_state_dict(self.net)
        optimizer.load_state_dict(self.optimizer)
        schedule.load_state_dict(self.schedule)
        batch_rng.bit_generator.state = self.batch_rng
        torch.set_rng_state(self.torch_rng)


def save_checkpoint(out: Path, state: TrainingState, config: Any, fingerprint: str) -> Path:
    """Write ``out/checkpoint.pt`` (a temporary file, then a rename)."""
    from scenes.files import atomic_write_bytes

    payload = {f.name: getattr(state, f.name) for f in fields(state)}  # no deep copies
    payload.update(batch_rng=json.dumps(state.batch_rng), history=json.dumps(state.history),
                   config=json.dumps(_settings(config)), crops=fingerprint)
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    path = Path(out) / CHECKPOINT
    atomic_write_bytes(path, buffer.getvalue())
    return path


def load_checkpoint(out: Path | None, config: Any, fingerprint: str) -> TrainingState | None:
    """The state in ``out/checkpoint.pt``, or None where there is none. Raises
    :class:`RecognizerError` for a damaged checkpoint or one of other settings or crops."""
    if out is None or not (Path(out) / CHECKPOINT).exists():
        return None
    path = Path(out) / CHECKPOINT
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
        saved_config = json.loads(raw["config"])
        state = TrainingState(int(raw["epoch"]), int(raw["step"]), raw["net"], raw["optimizer"],
                              raw["schedule"], json.loads(raw["batch_rng"]), raw["torch_rng"],
                              json.loads(raw["history"]), float(raw["train_seconds"]))
        crops = str(raw["crops"])
    except Exception as err:  # torch raises many kinds for a bad file
        raise RecognizerError(f"{path}: damaged checkpoint ({type(err).__name__}: {err}); "
                              "delete it to train from the start") from err
    wanted = _settings(config)
    if saved_config != wanted:
        changed = sorted(k for k in set(saved_config) | set(wanted)
                         if saved_config.get(k) != wanted.get(k))
        detail = ", ".join(f"{k} {saved_config.get(k)!r} -> {wanted.get(k)!r}" for k in changed)
        raise RecognizerError(f"{path}: a checkpoint of other settings ({detail}); rerun with "
                              "the settings it was made with, or use another --out")
    if crops != fingerprint:
        raise RecognizerError(f"{path}: a checkpoint trained on other crops than the cached "
                              "ones; use another --out, or delete the checkpoint")
    return state


def remove_checkpoint(out: Path | None) -> None:
    if out is not None:
        (Path(out) / CHECKPOINT).unlink(missing_ok=True)
