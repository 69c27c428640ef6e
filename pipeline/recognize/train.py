"""Training the recognizer: ``freegrasp train recognizer``.

1. Crops of ``scenes`` training scenes (:mod:`pipeline.recognize.training_data`) of the
   seed, and as many of each of ``add_seeds``, each seed's cached in ``data_dir`` so a
   later run with the same scenes and seed reuses them (:mod:`pipeline.recognize.crop_store`).
2. A split by scene, each seed's its own: ``held_out`` of the scenes never trained on,
   half of them to fit the calibration (softmax temperature, unseen-object threshold),
   half to report; both on the outputs averaged over ``views`` turns of each crop, as the
   recognizer uses them.
3. AdamW with a one-cycle schedule, from a random initialisation or, fine-tuning, from the
   weights of an earlier run (``init``: on the same seed and scenes, so the same scenes
   stay held out, or on another seed, whose scenes it never saw), cross-entropy on
   classes plus ``colour_weight`` x cross-entropy on colours (label smoothing), each
   batch in one of the eight flips and quarter turns of a top-down view, brightness and
   size jitter.
4. The report (top-1 per class and per colour, the class confusion matrix as JSON and
   PNG), the weights (:mod:`pipeline.recognize.weights`) and a model card.

A run stopped part way resumes from its last finished epoch when started again with the
same ``out_dir`` (:mod:`pipeline.recognize.checkpoint`).

Reproducible from the seed on a CPU: the seed fixes the scenes, the split, the batches,
the augmentations and torch's initialisation and dropout (deterministic algorithms, a
fixed thread count).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from pipeline.recognize.calibration import (
    centroid_distance,
    class_centroids,
    feature_density,
    fit_temperature,
    predict,
    top1,
)
from pipeline.recognize.checkpoint import (
    TrainingState,
    crops_fingerprint,
    load_checkpoint,
    remove_checkpoint,
    save_checkpoint,
)
from pipeline.recognize.crop_store import (
    RenderRecord,
    crop_cache,
    join_seeds,
    load_or_render,
    split_seeds,
)
from pipeline.recognize.crops import dihedral, to_tensor
from pipeline.recognize.model import NetConfig, RecognizerNet
from pipeline.recognize.model_card import model_card, write_outputs
from pipeline.recognize.recognizer import mahalanobis_to_nearest
from pipeline.recognize.train_records import TrainConfig, TrainReport
from pipeline.recognize.training_data import CropSet
from pipeline.recognize.weights import (
    Calibration,
    RecognizerError,
    RecognizerWeights,
    file_sha256,
    load_weights,
)

Progress = Callable[[int, int, str], None]


@contextmanager
def _seeded_torch(seed: int, threads: int) -> Iterator[None]:
    """torch seeded, on ``threads`` threads and with deterministic algorithms for the
    block; the thread count and the deterministic mode are put back after it, so a
    training run does not change how the rest of the process computes (the console's
    recognizer, a test that follows)."""
    before = (torch.get_num_threads(), torch.are_deterministic_algorithms_enabled(),
              torch.is_deterministic_algorithms_warn_only_enabled())
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.set_num_threads(before[0])
        torch.use_deterministic_algorithms(before[1], warn_only=before[2])


def read_init(config: TrainConfig) -> tuple[RecognizerWeights, str]:
    """The weights ``config.init`` names and the file's sha256, checked before anything is
    rendered or trained: a missing file, one of another digest, or one trained on another
    seed or scene count (fine-tuning on another split would train on the scenes this run
    holds out) is a :class:`RecognizerError`."""
    path = Path(config.init)
    if not path.is_file():
        raise RecognizerError(f"{path}: no weights file to fine-tune from (--init); give an "
                              "existing recognizer.safetensors, or leave --init out")
    digest = file_sha256(path)
    if config.init_sha256 and digest != config.init_sha256:
        raise RecognizerError(f"{path}: not the weights this run started from (sha256 "
                              f"{config.init_sha256[:12]}...); use another --out, or delete "
                              "its checkpoint")
    w = load_weights(path)
    for seed, scenes in _lineage(w.training):
        if seed in config.seeds and scenes != config.scenes:
            raise RecognizerError(f"{path}: trained (or fine-tuned from weights trained) with "
                                  f"--seed {seed} --scenes {scenes}; fine-tune it with the "
                                  "same two, or with another --seed (whose scenes it never "
                                  "saw), or the scenes this run holds out may be ones it was "
                                  "trained on")
    return w, digest


def _lineage(training: dict[str, Any]) -> list[tuple[Any, Any]]:
    """The (seed, scenes) of a weights file's training and of every run it was fine-tuned
    from (``training["init"]``, nested), newest first; a run on several seeds gives one
    pair per seed."""
    out = []
    while training:
        for seed in (training.get("seed"), *training.get("add_seeds", ())):
            out.append((seed, training.get("scenes")))
        training = training.get("init") or {}
    return out


def load_init(config: TrainConfig, net: RecognizerNet, data: CropSet) -> dict[str, Any]:
    """Load ``config.init`` (:func:`read_init`) into ``net``; its training record. Weights
    of another network shape or vocabulary are a :class:`RecognizerError`."""
    w, digest = read_init(config)
    if w.net.config != net.config or w.classes != data.class_names or w.colours != data.colour_names:
        raise RecognizerError(f"{config.init}: a network of another shape or vocabulary "
                              f"({w.net.config}, {len(w.classes)} classes) than this run's "
                              f"({net.config}, {len(data.class_names)} classes); fine-tune "
                              "only weights of the same settings")
    net.load_state_dict(w.net.state_dict())
    return {"path": config.init, "sha256": digest, **w.training}


def _batches(n: int, size: int, rng: np.random.Generator) -> list[np.ndarray]:
    order = rng.permutation(n)
    return [order[k:k + size] for k in range(0, n, size)]


def _augment(images: np.ndarray, scalars: np.ndarray, rng: np.random.Generator
             ) -> tuple[torch.Tensor, torch.Tensor]:
    """Each crop in one of its eight flips and quarter turns, brightness x 0.8-1.2, sizes
    jittered by 3 %."""
    turns = rng.integers(8, size=len(images))
    x = np.empty(images.shape, np.float32)
    for k in range(8):
        sel = turns == k
        if sel.any():
            x[sel] = to_tensor(np.ascontiguousarray(dihedral(images[sel], k)))
    gain = rng.uniform(0.8, 1.2, size=(len(x), 1, 1, 1)).astype(np.float32)
    x[:, :3] = np.clip((x[:, :3] + 0.5) * gain, 0.0, 1.0) - 0.5
    s = scalars + rng.normal(0.0, 0.03, size=scalars.shape).astype(np.float32)
    return torch.from_numpy(x), torch.from_numpy(s)


def train_recognizer(data: CropSet, config: TrainConfig, out_dir: Path | None = None,
                     progress: Progress | None = None, command: str = "") -> tuple[RecognizerWeights, TrainReport]:
    """Train on ``data``; write the weights, report and model card to ``out_dir`` (if
    given)."""
    with _seeded_torch(config.seed, config.threads):
        return _train_recognizer(data, config, out_dir, progress, command)


def _train_recognizer(data: CropSet, config: TrainConfig, out_dir: Path | None,
                      progress: Progress | None, command: str
                      ) -> tuple[RecognizerWeights, TrainReport]:
    t_start = time.perf_counter()
    train, cal, test = split_seeds(data.scene, config.scenes, config.seeds, config.held_out)
    tr = data.subset(train)
    n_cls, n_col = len(data.class_names), len(data.colour_names)
    net = RecognizerNet(NetConfig(n_cls, n_col, tuple(config.channels), config.hidden,
                                  crop_size=data.images.shape[-1]))
    init_training = load_init(config, net, data) if config.init else {}
    # the weights started from, on the crops this run reports on: what fine-tuning gained
    init_test = top1(net, data.subset(test), config.views) if init_training and test.any() else {}
    # channels-last memory: oneDNN's convolutions run faster on this CPU (as at inference)
    net = net.to(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    steps = config.epochs * max(1, -(-len(tr) // config.batch))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=config.lr, total_steps=steps)
    loss_cls = nn.CrossEntropyLoss(label_smoothing=config.label_smoothing)
    loss_col = nn.CrossEntropyLoss(label_smoothing=config.label_smoothing)
    rng = np.random.default_rng([config.seed, 11])
    history: list[dict[str, float]] = []
    y_cls = torch.from_numpy(tr.classes.astype(np.int64))
    y_col = torch.from_numpy(tr.colours.astype(np.int64))
    held = data.subset(cal | test)
    step, start, spent = 0, 0, 0.0
    fingerprint = crops_fingerprint(data) if out_dir is not None else ""
    resumed = load_checkpoint(out_dir, config, fingerprint)
    if resumed is not None:
        resumed.restore(net, opt, sched, rng)
        step, start, spent = resumed.step, resumed.epoch, resumed.train_seconds
        history = list(resumed.history)
    if progress:
        progress(start, config.epochs, f"resumed after epoch {start}" if start else "")
    for epoch in range(start, config.epochs):
        net.train()
        total, correct, seen = 0.0, 0, 0
        for idx in _batches(len(tr), config.batch, rng):
            if len(idx) < 2:  # batch norm needs two samples
                continue
            x, s = _augment(tr.images[idx], tr.scalars[idx], rng)
            lc, lk, _ = net(x.contiguous(memory_format=torch.channels_last), s)
            loss = loss_cls(lc, y_cls[idx]) + config.colour_weight * loss_col(lk, y_col[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            if step < steps - 1:
                sched.step()
            step += 1
            total += float(loss.detach()) * len(idx)
            correct += int((lc.argmax(1) == y_cls[idx]).sum())
            seen += len(idx)
        row = {"epoch": epoch + 1, "loss": total / max(seen, 1), "train_top1": correct / max(seen, 1)}
        if len(held):
            lc, lk, _ = predict(net, held, config.views)
            row["held_out_class_top1"] = float((lc.argmax(1) == held.classes).mean())
            row["held_out_colour_top1"] = float((lk.argmax(1) == held.colours).mean())
        history.append(row)
        if out_dir is not None:
            save_checkpoint(Path(out_dir), TrainingState(
                epoch + 1, step, net.state_dict(), opt.state_dict(), sched.state_dict(),
                rng.bit_generator.state, torch.get_rng_state(), history,
                spent + time.perf_counter() - t_start), config, fingerprint)
        if progress:
            progress(epoch + 1, config.epochs, " ".join(
                f"{k} {v:.3f}" for k, v in row.items() if k != "epoch"))
    t_train = spent + time.perf_counter() - t_start
    weights, report = _calibrate_and_report(net, data, tr, cal, test, config, history)
    report.seconds = {"train": round(t_train, 1),
                      "total": round(spent + time.perf_counter() - t_start, 1)}
    report.command = command
    report.init_training = init_training
    report.init_test = init_test
    weights.training = {"command": command, "seed": config.seed, "scenes": config.scenes,
                        **({"add_seeds": list(config.add_seeds)} if config.add_seeds else {}),
                        "crops": report.crops, "epochs": config.epochs,
                        "held_out_class_top1": report.class_top1,
                        "held_out_colour_top1": report.colour_top1}
    if init_training:
        weights.training["init"] = init_training
    if out_dir is not None:
        write_outputs(Path(out_dir), weights, report)
        remove_checkpoint(out_dir)
    return weights, report


def _calibrate_and_report(net: RecognizerNet, data: CropSet, tr: CropSet, cal_mask: np.ndarray,
                          test_mask: np.ndarray, config: TrainConfig,
                          history: list[dict[str, float]]) -> tuple[RecognizerWeights, TrainReport]:
    n_cls = len(data.class_names)
    cal = data.subset(cal_mask)
    test = data.subset(test_mask) if test_mask.any() else cal
    _, _, f_tr = predict(net, tr, config.views)
    centroids = class_centroids(f_tr, tr.classes, n_cls)
    lc_cal, _, f_cal = predict(net, cal, config.views)
    temperature = fit_temperature(lc_cal, cal.classes.astype(np.int64))
    means, precision = feature_density(f_tr, tr.classes, n_cls)
    if len(cal):
        d_cal = centroid_distance(f_cal, centroids, lc_cal.argmax(1))
        threshold = float(np.quantile(d_cal, config.ood_quantile))
        m_threshold = float(np.quantile(mahalanobis_to_nearest(f_cal, means, precision),
                                        config.ood_quantile))
    else:
        threshold, m_threshold = 1.0, float("inf")
    lc, lk, f = predict(net, test, config.views)
    pc, pk = lc.argmax(1), lk.argmax(1)
    confusion = np.zeros((n_cls, n_cls), int)
    np.add.at(confusion, (test.classes.astype(int), pc), 1)
    per_class = {name: {"n": int((test.classes == c).sum()),
                        "top1": float((pc[test.classes == c] == c).mean()) if (test.classes == c).any() else float("nan")}
                 for c, name in enumerate(data.class_names)}
    per_colour = {name: {"n": int((test.colours == c).sum()),
                         "top1": float((pk[test.colours == c] == c).mean()) if (test.colours == c).any() else float("nan")}
                  for c, name in enumerate(data.colour_names)}
    unseen = (centroid_distance(f, centroids, pc) > threshold) | (
        mahalanobis_to_nearest(f, means, precision) > m_threshold)
    unknown = float(unseen.mean()) if len(test) else 0.0
    report = TrainReport(
        config=config,
        crops={"total": len(data), "train": len(tr), "calibration": int(cal_mask.sum()),
               "test": int(test_mask.sum()), "train_scenes": len(np.unique(tr.scene)),
               "held_out_scenes": len(np.unique(data.scene[cal_mask | test_mask]))},
        seconds={}, class_top1=float((pc == test.classes).mean()) if len(test) else float("nan"),
        colour_top1=float((pk == test.colours).mean()) if len(test) else float("nan"),
        per_class=per_class, per_colour=per_colour, confusion=confusion.tolist(),
        classes=data.class_names, colours=data.colour_names, temperature=temperature,
        ood_threshold=threshold, unknown_rate_held_out=unknown, history=history,
        ood_mahalanobis_threshold=m_threshold)
    cal_obj = Calibration(temperature, torch.from_numpy(centroids), threshold,
                          torch.from_numpy(means), torch.from_numpy(precision), m_threshold,
                          config.views)
    return RecognizerWeights(net.eval(), data.class_names, data.colour_names, cal_obj), report


# ----------------------------------------------------------------------------- outputs


def _trained_config(d: dict[str, Any]) -> TrainConfig:
    """The :class:`TrainConfig` a report's ``config`` records (settings added since it
    was written take their defaults: ``views`` 1, as before test-time views)."""
    names = {f.name for f in fields(TrainConfig)}
    d = {"views": 1, **{k: v for k, v in d.items() if k in names}}
    d["channels"] = tuple(int(c) for c in d.get("channels", TrainConfig.channels))
    d["add_seeds"] = tuple(int(s) for s in d.get("add_seeds", ()))
    return TrainConfig(**d)


def load_crops(data_dir: Path, config: TrainConfig, progress_scenes: Progress | None = None
               ) -> tuple[CropSet, list[RenderRecord]]:
    """The crops of every seed of ``config`` (each rendered into ``data_dir`` first if not
    cached there), joined (:func:`~pipeline.recognize.crop_store.join_seeds`), and how
    each seed's were made."""
    parts, records = [], []
    for seed in config.seeds:
        bar = ((lambda d, t, seed=seed: progress_scenes(d, t, f"scenes of seed {seed} rendered"))
               if progress_scenes else None)
        data, record = load_or_render(data_dir, config.scenes, seed, config.workers, bar)
        parts.append(data)
        records.append(record)
    return join_seeds(parts, config.scenes), records


def train_command(out: Path, config: TrainConfig, data_dir: Path,
                  progress_scenes: Progress | None = None,
                  progress_epochs: Progress | None = None, command: str = "") -> TrainReport:
    """Render (or reuse) the crops, train, write everything to ``out``."""
    if config.init:
        read_init(config)  # a bad --init fails now, not after an hour of rendering
    data_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    data, records = load_crops(data_dir, config, progress_scenes)
    t_data = time.perf_counter() - t0
    _, report = train_recognizer(data, config, out, progress_epochs, command)
    report.seconds["data"] = round(t_data, 1)
    report.seconds["render"] = (sum(r.render_s for r in records)
                                if all(r.render_s for r in records) else report.seconds["data"])
    report.crops_joined_by = records[0].joined_by
    report.crops_joined_by_seed = {str(r.seed): r.joined_by for r in records}
    from scenes.files import atomic_write_json, atomic_write_text

    atomic_write_json(out / "report.json", report.to_json())
    atomic_write_text(out / "MODEL_CARD.md", model_card(report))
    return report


def recalibrate_command(out: Path, config: TrainConfig, data_dir: Path) -> TrainReport:
    """Calibrate the weights already in ``out`` again on their cached crops, without
    training: the temperature, both unseen-object tests and the held-out report are
    recomputed with ``config.views`` test-time views. The training settings (and so the
    split of scenes), history, times, command and fine-tuning record are kept from
    ``out/report.json``; ``config``'s scenes and seed must be the ones trained with.
    ``config.init``, if given, must be the file the weights were fine-tuned from (its
    sha256 is checked against the record): it is scored on the test crops again, as a
    fine-tuning run does before it starts."""
    try:
        old = json.loads((out / "report.json").read_bytes())
        trained = _trained_config(old["config"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise RecognizerError(f"{out / 'report.json'}: missing or damaged ({err!r}); "
                              "--calibrate-only needs the folder a training run wrote") from err
    if (trained.scenes, trained.seeds) != (config.scenes, config.seeds):
        raise RecognizerError(f"{out}: trained with {_seed_args(trained)}; calibrate it with "
                              f"the same (given {_seed_args(config)})")
    settings = replace(trained, views=config.views)
    for seed in settings.seeds:
        cache = crop_cache(data_dir, settings.scenes, seed)
        if not cache.exists():
            raise RecognizerError(f"{cache}: no cached crops for --scenes {config.scenes} "
                                  f"--seed {seed}; train without --calibrate-only")
    parent = _recorded_init(config.init, old.get("init_training", {})) if config.init else None
    w = load_weights(out / "recognizer.safetensors")
    data, _ = load_crops(data_dir, settings)
    tr_mask, cal_mask, test_mask = split_seeds(data.scene, settings.scenes, settings.seeds,
                                               settings.held_out)
    with _seeded_torch(settings.seed, settings.threads):
        weights, report = _calibrate_and_report(w.net, data, data.subset(tr_mask), cal_mask,
                                                test_mask, settings, old.get("history", []))
        scored = (top1(parent.net, data.subset(test_mask), settings.views)
                  if parent is not None and test_mask.any() else None)
    report.seconds = dict(old.get("seconds", {}))
    report.command = old.get("command", "")
    report.crops_joined_by = str(old.get("crops_joined_by", ""))
    report.crops_joined_by_seed = dict(old.get("crops_joined_by_seed", {}))
    report.init_training = dict(old.get("init_training", {}))
    report.init_test = scored if scored is not None else dict(old.get("init_test", {}))
    report.recalibrated = True
    weights.training = {**w.training, "held_out_class_top1": report.class_top1,
                        "held_out_colour_top1": report.colour_top1, "recalibrated": True}
    write_outputs(out, weights, report)
    return report


def _seed_args(c: TrainConfig) -> str:
    return f"--scenes {c.scenes} --seed {c.seed}" + "".join(f" --add-seed {s}" for s in c.add_seeds)


def _recorded_init(path: str, init_training: dict[str, Any]) -> RecognizerWeights:
    """The weights at ``path``, which must be the file a run's record says it was
    fine-tuned from (same sha256)."""
    p = Path(path)
    want = str(init_training.get("sha256", ""))
    if not want:
        raise RecognizerError(f"{p}: these weights were not fine-tuned (their report.json "
                              "records no --init); leave --init out of --calibrate-only")
    if not p.is_file():
        raise RecognizerError(f"{p}: no such weights file (--init); give the file they were "
                              "fine-tuned from, or leave --init out")
    if file_sha256(p) != want:
        raise RecognizerError(f"{p}: not the weights they were fine-tuned from (sha256 "
                              f"{want[:12]}...); give that file to --init, or leave --init out")
    return load_weights(p)
