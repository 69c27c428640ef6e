"""What a training run writes beside its weights: the report, the class confusion as a
PNG and the model card (``MODEL_CARD.md``), in words a reader of the card needs."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.recognize.weights import (
    RecognizerWeights,
    save_weights,
)

if TYPE_CHECKING:
    from pipeline.recognize.train_records import TrainConfig, TrainReport


def write_outputs(out: Path, weights: RecognizerWeights, report: TrainReport) -> None:
    """``recognizer.safetensors``, ``report.json``, ``confusion.png``, ``MODEL_CARD.md``."""
    from scenes.files import atomic_write_bytes, atomic_write_json, atomic_write_text

    out.mkdir(parents=True, exist_ok=True)
    save_weights(out / "recognizer.safetensors", weights)
    atomic_write_json(out / "report.json", report.to_json())
    atomic_write_bytes(out / "confusion.png", confusion_png(report))
    atomic_write_text(out / "MODEL_CARD.md", model_card(report))


def confusion_png(report: TrainReport, cell: int = 14) -> bytes:
    """The class confusion matrix (rows: truth, columns: prediction), each row normalised,
    class names on the left, as PNG bytes."""
    import cv2

    M = np.asarray(report.confusion, float)
    n = len(M)
    rows = M / np.maximum(M.sum(1, keepdims=True), 1)
    left, top = 130, 20
    img = np.full((top + n * cell + 10, left + n * cell + 10, 3), 255, np.uint8)
    for i in range(n):
        for j in range(n):
            v = rows[i, j]
            colour = (int(255 * (1 - v)), int(255 * (1 - v)), 255) if i != j else \
                (int(255 * (1 - v)), 255, int(255 * (1 - v)))
            cv2.rectangle(img, (left + j * cell, top + i * cell),
                          (left + (j + 1) * cell - 1, top + (i + 1) * cell - 1), colour, -1)
        cv2.putText(img, report.classes[i][:18], (4, top + i * cell + cell - 3),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.33, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"held-out top-1 {report.class_top1:.3f} (rows: truth, columns: predicted)",
                (left, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", img[..., ::-1])
    assert ok
    return buf.tobytes()


def model_card(r: TrainReport) -> str:
    c = r.config
    worst = sorted(r.per_class.items(), key=lambda kv: kv[1]["top1"])[:5]
    lines = [
        "# FreeGrasp recognizer", "",
        "A small CNN (plain torch) that names the object under a mark: one of the "
        f"{len(r.classes)} catalog classes and one of {len(r.colours)} colour names, from "
        "the RGB, region and height crop of the mark's region and its size in metres "
        "(`pipeline/recognize/`).", "",
        "## How it was made", "",
        f"- Command: `{r.command or 'freegrasp train recognizer'}`"
        + (" (calibration and report redone later with the same arguments and "
           "`--calibrate-only`)" if r.recalibrated else ""),
        *([_init_line(r.init_training, r.init_test, c.seeds)] if r.init_training else []),
        f"- {_seed_words(c)} (4-20 objects, both camera presets, "
        "depth noise on), crops from the oracle points with watershed regions, the depth "
        "localizer's segments and the true visible masks",
        f"- Crops: {r.crops['total']} ({r.crops['train']} train from {r.crops['train_scenes']} "
        f"scenes; {r.crops['calibration']} calibration and {r.crops['test']} test from "
        f"{r.crops['held_out_scenes']} held-out scenes); the depth segments' parts in them were "
        f"joined by the recognizer shipped when they were rendered, {_joined_words(r)} "
        "(the same command run with other shipped weights renders other crops)",
        f"- {c.epochs} epochs" + (" of fine-tuning" if r.init_training else "")
        + f", batch {c.batch}, AdamW lr {c.lr} (one-cycle), {c.threads} CPU threads",
        f"- Time on this machine (2 CPU cores): rendering the crops "
        f"{r.seconds.get('render', r.seconds.get('data', 0)):.0f} s"
        + (" (once, into the crop cache of `--data`; this run read them from it in "
           f"{r.seconds.get('data', 0):.0f} s)"
           if r.seconds.get("render", 0) > r.seconds.get("data", 0) + 1 else "")
        + f", training {r.seconds.get('train', 0):.0f} s "
        f"({r.seconds.get('total', 0):.0f} s with calibration)", "",
        "## Held-out results (test scenes, never trained or calibrated on)", "",
        f"- Class top-1: **{r.class_top1:.3f}**; colour top-1: **{r.colour_top1:.3f}**"
        + (f" (outputs averaged over {_view_words(c.views)}, as the recognizer does)"
           if c.views > 1 else ""),
        f"- Softmax temperature {r.temperature:.2f}; unseen-object thresholds (the "
        f"{100 * c.ood_quantile:.1f} % quantile on the calibration crops): cosine distance to "
        f"the class centroid {r.ood_threshold:.3f}, squared Mahalanobis distance to the "
        f"nearest class mean {r.ood_mahalanobis_threshold:.0f}; together they flag "
        f"{100 * r.unknown_rate_held_out:.1f} % of held-out crops",
        "- Weakest classes: " + ", ".join(f"{k} {v['top1']:.2f} (n={v['n']})" for k, v in worst),
        "", "| class | n | top-1 |", "| --- | --- | --- |",
        *[f"| {k} | {v['n']} | {v['top1']:.3f} |" for k, v in r.per_class.items()],
        "", "| colour | n | top-1 |", "| --- | --- | --- |",
        *[f"| {k} | {v['n']} | {v['top1']:.3f} |" for k, v in r.per_colour.items()],
        "", "`confusion.png` shows the class confusion matrix; `report.json` has every figure "
        "and the per-epoch history.", ""]
    return "\n".join(lines)


def _seed_words(c: TrainConfig) -> str:
    if not c.add_seeds:
        return f"Seed {c.seed}; {c.scenes} generated scenes"
    return (f"Seeds {_and(c.seeds)}, each its own held-out scenes; "
            f"{c.scenes} generated scenes each ({c.scenes * len(c.seeds)})")


def _and(items: tuple[Any, ...]) -> str:
    """``1``, ``1 and 2``, ``1, 2 and 3``."""
    words = [str(i) for i in items]
    return words[0] if len(words) == 1 else f"{', '.join(words[:-1])} and {words[-1]}"


def _joined_words(r: TrainReport) -> str:
    def sha(digest: str) -> str:
        return f"sha256 {digest[:12]}" if digest else "not recorded"

    if len(r.crops_joined_by_seed) > 1:
        return ", ".join(f"seed {k}'s {sha(v)}" for k, v in r.crops_joined_by_seed.items())
    return sha(r.crops_joined_by)


def _view_words(views: int) -> str:
    return {2: "each crop and its half turn",
            4: "each crop's four quarter turns"}.get(views, f"{views} turns of each crop")


def _init_line(t: dict[str, Any], on_test: dict[str, float], seeds: tuple[int, ...]) -> str:
    """The model card's line on the weights a fine-tuning run started from: their own
    held-out figures (``t``, their training record: on their run's test crops, which for
    another seed are other scenes) and, where measured, theirs on this run's test crops
    (``on_test``), the figures this run's are comparable with."""
    def f(d: dict[str, Any], key: str) -> str:
        v = d.get(key)
        return f"{v:.3f}" if isinstance(v, float) else "?"

    theirs = (t.get("seed", "?"), *t.get("add_seeds", ()))
    if theirs == seeds:
        own = "the same seed" if len(seeds) == 1 else "the same seeds"
    else:
        own = f"seed {theirs[0]}" if len(theirs) == 1 else f"seeds {_and(theirs)}"
    here = (f"on this run's test crops, before fine-tuning, {f(on_test, 'class_top1')} on "
            f"classes and {f(on_test, 'colour_top1')} on colours" if on_test
            else "not measured on this run's test crops")
    return (f"- Fine-tuned from `{t.get('path')}` (sha256 {str(t.get('sha256', ''))[:12]}), "
            f"weights made by `{t.get('command', '?')}` ({t.get('epochs', '?')} epochs): "
            f"held-out top-1 {f(t, 'held_out_class_top1')} on classes and "
            f"{f(t, 'held_out_colour_top1')} on colours on their own run's test crops "
            f"({own}); {here}")
