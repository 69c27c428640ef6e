"""Training the occlusion estimator: ``freegrasp train occlusion``.

1. Pairs of ``scenes`` training scenes (:mod:`pipeline.occlusion.training_data`), cached in
   ``data_dir`` as ``pairs-<scenes>-seed<seed>.npz`` so a rerun reuses them.
2. A split by scene: ``held_out`` of the scenes are never trained on; half of them fit the
   calibration (temperature, the edge threshold, the unsure band), half are reported on.
3. AdamW with a one-cycle schedule on the binary cross-entropy of "a lies on b": a pair is
   positive when a hides at least ``POSITIVE`` of b, negative when it hides nothing, and
   left out in between; each batch in one of the eight flips and quarter turns of a
   top-down view.
4. The edge threshold: the one of the best pair F1 on the calibration scenes, unless
   ``threshold`` sets it (the shipped one was chosen on a development build's static
   RSR: ``docs/experiments/2026-12-25-learned-occlusion.md``); the unsure band is 0.25
   either side of it.
5. The report (pair precision, recall and F1 at the threshold as ``freegrasp bench
   occlusion`` counts them, per localizer, against the rules' unpruned votes), the weights
   (:mod:`pipeline.occlusion.weights`) and a model card.

A run stopped part way resumes from its last finished epoch when started again with the
same ``out_dir`` and settings (:mod:`pipeline.recognize.checkpoint`). Reproducible from the
seed on a CPU (deterministic algorithms, a fixed thread count).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from pipeline.occlusion.card import OcclusionReport, model_card
from pipeline.occlusion.model import OcclusionNet, OcclusionNetConfig, to_tensors
from pipeline.occlusion.training_data import DUE, POSITIVE, RIGHT, SOURCES, PairSet, build_pairs
from pipeline.occlusion.weights import (
    WEIGHTS_NAME,
    OcclusionCalibration,
    OcclusionWeights,
    OcclusionWeightsError,
    save_weights,
)
from pipeline.recognize.calibration import fit_temperature as fit_softmax_temperature
from pipeline.recognize.checkpoint import (
    TrainingState,
    arrays_fingerprint,
    load_checkpoint,
    remove_checkpoint,
    save_checkpoint,
)
from pipeline.recognize.crops import dihedral
from pipeline.recognize.train import _seeded_torch

Progress = Callable[[int, int, str], None]


@dataclass(frozen=True)
class OcclusionTrainConfig:
    """What a training run does (see the module docstring)."""

    scenes: int = 500
    seed: int = 0
    epochs: int = 12
    batch: int = 256
    lr: float = 0.003
    weight_decay: float = 1e-4
    held_out: float = 0.15
    workers: int = 2
    threads: int = 2
    threshold: float = 0.0  # the edge threshold; 0: the best pair F1 on calibration scenes
    net: OcclusionNetConfig = field(default_factory=OcclusionNetConfig)


def data_cache(data_dir: Path, scenes: int, seed: int) -> Path:
    return Path(data_dir) / f"pairs-{scenes}-seed{seed}.npz"


def load_or_build(config: OcclusionTrainConfig, data_dir: Path,
                  progress: Callable[[int, int], None] | None = None) -> tuple[PairSet, float]:
    """The pairs of the run's scenes, from the cache or rendered (and cached); the
    seconds rendering took (0 when cached)."""
    path = data_cache(data_dir, config.scenes, config.seed)
    if path.exists():
        try:
            return PairSet.load(path), 0.0
        except Exception as err:  # numpy raises many kinds for a bad file
            raise OcclusionWeightsError(f"{path}: damaged cache of training pairs ({err}); "
                                        "delete it to render them again") from err
    t0 = time.perf_counter()
    data = build_pairs(config.scenes, config.seed, config.workers, progress=progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    data.save(path)
    return data, time.perf_counter() - t0


def split_scenes(data: PairSet, config: OcclusionTrainConfig) -> dict[str, np.ndarray]:
    """Boolean masks over ``data``: ``train``, ``calibrate`` and ``test``, by scene."""
    scenes = np.unique(data.scene)
    order = np.random.default_rng([config.seed, 3]).permutation(scenes)
    n_out = max(2, int(round(config.held_out * len(scenes)))) if len(scenes) >= 4 else 0
    cal, test = set(order[:n_out // 2].tolist()), set(order[n_out // 2:n_out].tolist())
    in_cal = np.isin(data.scene, list(cal))
    in_test = np.isin(data.scene, list(test))
    return {"train": ~(in_cal | in_test), "calibrate": in_cal, "test": in_test}


def targets(fraction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(label, weight) per pair: 1 when a hides >= POSITIVE of b, 0 when it hides
    nothing, weight 0 in between."""
    y = (fraction >= POSITIVE).astype(np.float32)
    w = ((fraction >= POSITIVE) | (fraction <= 0)).astype(np.float32)
    return y, w


def fingerprint(data: PairSet) -> str:
    """A short hash of the pairs: their labels and scenes, and every 97th input."""
    return arrays_fingerprint(data.fraction, data.scene, data.source, data.images[::97],
                              data.scalars[::97])


@torch.no_grad()
def logits_of(net: OcclusionNet, data: PairSet, batch: int = 1024) -> np.ndarray:
    net.eval()
    out = [net(*to_tensors(data.images[k:k + batch], data.scalars[k:k + batch])).numpy()
           for k in range(0, len(data), batch)]
    return np.concatenate(out) if out else np.zeros(0, np.float32)


def fit_temperature(logits: np.ndarray, y: np.ndarray, w: np.ndarray) -> float:
    """The temperature in [0.5, 5] that minimises the negative log-likelihood of the pairs
    with weight (the recognizer's fit, on each logit as the two-class logits (0, z))."""
    keep = w > 0
    if not keep.any():
        return 1.0
    z = logits[keep].astype(np.float64)
    return fit_softmax_temperature(np.stack([np.zeros_like(z), z], axis=1),
                                   y[keep].astype(np.int64))


def pair_scores(p: np.ndarray, fraction: np.ndarray, threshold: float) -> dict[str, float]:
    """Precision, recall and F1 of the pairs with ``p >= threshold``, counted as ``bench
    occlusion`` counts edges (right: a hides something of b; recall over pairs hiding
    >= DUE), before mutual pairs and cycles are resolved."""
    chosen = p >= threshold
    n = int(chosen.sum())
    right = int((chosen & (fraction > RIGHT)).sum())
    due = fraction >= DUE
    hit = int((chosen & due).sum())
    precision = right / n if n else 1.0
    recall = hit / int(due.sum()) if due.any() else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {"precision": precision, "recall": recall, "f1": f1, "chosen": n,
            "due": int(due.sum())}


def choose_threshold(p: np.ndarray, fraction: np.ndarray) -> float:
    """The threshold in [0.2, 0.9] that maximises the pair F1."""
    grid = np.round(np.arange(0.2, 0.901, 0.025), 3)
    return float(max(grid, key=lambda t: (pair_scores(p, fraction, t)["f1"], -t)))


def rules_votes(data: PairSet) -> np.ndarray:
    """Whether the rules saw any border vote for a -> b (their unpruned graph): the
    peer the network is reported against."""
    from pipeline.occlusion.pairs import SCALAR_NAMES

    return data.scalars[:, SCALAR_NAMES.index("ab_pairs")] > 0


def train(data: PairSet, config: OcclusionTrainConfig, out_dir: Path | None = None,
          progress: Progress | None = None) -> tuple[OcclusionWeights, dict[str, Any]]:
    """Train, calibrate and test on ``data`` (see the module docstring); with ``out_dir``,
    resume from and write its checkpoint after every epoch. Returns the weights and the
    report's figures."""
    split = split_scenes(data, config)
    train_set = data.subset(split["train"])
    if not len(train_set):
        raise OcclusionWeightsError("no training pairs: render more scenes (--scenes)")
    y_all, w_all = targets(train_set.fraction)
    fp = fingerprint(data)
    with _seeded_torch(config.seed, config.threads):
        net = OcclusionNet(config.net)
        steps_per_epoch = max(1, int(np.ceil(len(train_set) / config.batch)))
        opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, config.lr,
                                                    total_steps=config.epochs * steps_per_epoch)
        rng = np.random.default_rng([config.seed, 5])
        history: list[dict[str, float]] = []
        spent, start = 0.0, 0
        state = load_checkpoint(out_dir, config, fp)
        if state is not None:
            state.restore(net, opt, sched, rng)
            history, spent, start = state.history, state.train_seconds, state.epoch
        loss_fn = nn.BCEWithLogitsLoss(reduction="none")
        t0 = time.perf_counter()
        step = start * steps_per_epoch
        for epoch in range(start, config.epochs):
            net.train()
            order = rng.permutation(len(train_set))
            total, seen = 0.0, 0.0
            for k in range(steps_per_epoch):
                idx = np.sort(order[k * config.batch:(k + 1) * config.batch])
                if len(idx) < 2:
                    continue
                images = np.ascontiguousarray(dihedral(train_set.images[idx], int(rng.integers(8))))
                x, s = to_tensors(images, train_set.scalars[idx])
                y, w = torch.from_numpy(y_all[idx]), torch.from_numpy(w_all[idx])
                loss = (loss_fn(net(x, s), y) * w).sum() / w.sum().clamp(min=1.0)
                opt.zero_grad()
                loss.backward()
                opt.step()
                sched.step()
                step += 1
                total += float(loss.detach()) * float(w.sum())
                seen += float(w.sum())
            history.append({"epoch": epoch + 1, "loss": total / max(seen, 1.0)})
            if out_dir is not None:
                save_checkpoint(out_dir, TrainingState(
                    epoch + 1, step, net.state_dict(), opt.state_dict(), sched.state_dict(),
                    rng.bit_generator.state, torch.get_rng_state(), history,
                    spent + time.perf_counter() - t0), config, fp)
            if progress:
                progress(epoch + 1, config.epochs, f"loss {history[-1]['loss']:.4f}")
        net.eval()
    train_seconds = spent + time.perf_counter() - t0
    cal_set, test_set = data.subset(split["calibrate"]), data.subset(split["test"])
    y_cal, w_cal = targets(cal_set.fraction)
    temperature = fit_temperature(logits_of(net, cal_set), y_cal, w_cal)
    p_cal = 1 / (1 + np.exp(-logits_of(net, cal_set) / temperature))
    best_f1 = choose_threshold(p_cal, cal_set.fraction) if len(cal_set) else 0.5
    threshold = config.threshold or best_f1
    cal = OcclusionCalibration(temperature, threshold, max(0.05, threshold - 0.25),
                               min(0.95, threshold + 0.25))
    p_test = 1 / (1 + np.exp(-logits_of(net, test_set) / temperature))
    test: dict[str, Any] = {"all": pair_scores(p_test, test_set.fraction, threshold),
                            "rules_votes": pair_scores(rules_votes(test_set).astype(float),
                                                       test_set.fraction, 0.5)}
    for s, name in enumerate(SOURCES):
        keep = test_set.source == s
        test[name] = pair_scores(p_test[keep], test_set.fraction[keep], threshold)
    figures = {"pairs": {"train": len(train_set), "calibrate": len(cal_set),
                         "test": len(test_set),
                         "scenes": int(len(np.unique(data.scene)))},
               "calibration": {**asdict(cal), "best_f1_threshold": best_f1},
               "test": test, "history": history,
               "train_seconds": train_seconds}
    return OcclusionWeights(net, cal), figures


def train_command(out_dir: Path, config: OcclusionTrainConfig, data_dir: Path,
                  render_progress: Callable[[int, int], None] | None = None,
                  train_progress: Progress | None = None, command: str = "") -> OcclusionReport:
    """Render (or read) the pairs, train, calibrate, and write ``occlusion.safetensors``,
    ``report.json`` and ``MODEL_CARD.md`` to ``out_dir``; remove the checkpoint."""
    from scenes.files import atomic_write_text

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    data, render_s = load_or_build(config, data_dir, render_progress)
    weights, figures = train(data, config, out_dir, train_progress)
    weights.training = {"command": command, "seed": config.seed, "scenes": config.scenes,
                        "epochs": config.epochs, "pairs": figures["pairs"]}
    save_weights(out_dir / WEIGHTS_NAME, weights)
    report = OcclusionReport(json.loads(json.dumps(asdict(config))), figures["pairs"],
                             figures["calibration"], figures["test"], figures["history"],
                             {"data": render_s, "train": figures["train_seconds"]}, command)
    atomic_write_text(out_dir / "report.json", json.dumps(report.to_json(), indent=1) + "\n")
    atomic_write_text(out_dir / "MODEL_CARD.md", model_card(report))
    remove_checkpoint(out_dir)
    return report
