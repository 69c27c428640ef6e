"""``freegrasp train ...``: training the embedded models."""

from __future__ import annotations

import argparse
import os
from dataclasses import replace
from pathlib import Path

from console import cli_args as arg


def add_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the embedded models")
    s = p.add_subparsers(dest="train_cmd", required=True)
    r = s.add_parser("recognizer", help="train the mark recognizer (class + colour CNN) on our renders",
                     description="Render training scenes (a seed stream no dataset build uses), "
                     "cut a crop per mark (oracle points with watershed regions, depth-localizer "
                     "segments, true masks), train the recognizer CNN on CPU, calibrate it on "
                     "held-out scenes and write recognizer.safetensors, report.json, "
                     "confusion.png and MODEL_CARD.md to --out. The shipped model lives in "
                     "pipeline/recognize/weights. Reproducible from --seed. A run stopped part way "
                     "resumes from its last finished epoch (--out/checkpoint.pt) when run again "
                     "with the same --out and settings.")
    _training_args(r, scenes=2000, epochs=30, data="out/recognizer-data", what="crops")
    r.add_argument("--lr", type=arg.positive_float, default=None,
                   help="peak learning rate of the one-cycle schedule (default 0.003)")
    r.add_argument("--init", type=Path, default=None,
                   help="fine-tune: start from this recognizer.safetensors instead of a random "
                        "initialisation; it must have been trained with the same --scenes and "
                        "--seed (so the same scenes stay held out) or with another --seed "
                        "(whose scenes it never saw)")
    r.add_argument("--add-seed", type=arg.seed, action="append", default=[], metavar="SEED",
                   help="also train on --scenes scenes of this seed (repeatable); each seed "
                        "keeps the held-out scenes a run on it alone keeps, its crops cached "
                        "in --data as that run's are")
    r.add_argument("--views", type=int, choices=(1, 2, 4), default=2,
                   help="test-time views the recognizer averages its outputs over: 1 the crop, "
                        "2 it and its half turn, 4 its quarter turns; calibration and the "
                        "held-out report use the same (default 2)")
    r.add_argument("--calibrate-only", action="store_true",
                   help="do not train: calibrate the weights already in --out again on the "
                        "cached crops of --scenes/--seed/--add-seed (temperature, unseen-object "
                        "tests, held-out report), with --views; the other settings are read from "
                        "--out/report.json; with --init, the file they were fine-tuned from "
                        "is scored on the same test crops")
    r.set_defaults(func=_cmd_train_recognizer)
    o = s.add_parser("occlusion", help="train the learned occlusion estimator (what lies on "
                     "what) on our renders",
                     description="Render training scenes (a seed stream no dataset build, "
                     "test or benchmark uses), perceive each as a step does (oracle points and "
                     "depth marks, watershed regions), cut a window and border numbers per "
                     "pair of neighbouring marks, label it with the simulator's hidden "
                     "fraction, train the pair CNN on CPU, calibrate it on held-out scenes "
                     "and write occlusion.safetensors, report.json and MODEL_CARD.md to "
                     "--out. The shipped model lives in pipeline/occlusion/weights. "
                     "Reproducible from --seed; a run stopped part way resumes from its last "
                     "finished epoch when run again with the same --out and settings.")
    _training_args(o, scenes=1000, epochs=12, data="out/occlusion-data", what="pairs",
                   scenes_note=", about 30 min on 2 cores")
    o.add_argument("--threshold", type=arg.probability, default=None,
                   help="the probability from which a pair is an edge (default: the best "
                   "pair F1 on the calibration scenes; the shipped model uses 0.6, chosen on "
                   "a development build's decisions)")
    o.set_defaults(func=_cmd_train_occlusion)


def _training_args(p: argparse.ArgumentParser, scenes: int, epochs: int, data: str, what: str,
                   scenes_note: str = "") -> None:
    """The options both trainers take: --out, --scenes, --seed, --epochs, --workers, --data."""
    p.add_argument("--out", type=Path, required=True, help="folder for the weights and report")
    p.add_argument("--scenes", type=arg.positive_int, default=scenes,
                   help=f"training scenes to render (default {scenes}{scenes_note})")
    p.add_argument("--seed", type=arg.seed, default=0, help="seed (default 0)")
    p.add_argument("--epochs", type=arg.positive_int, default=epochs,
                   help=f"epochs (default {epochs})")
    p.add_argument("--workers", type=arg.workers, default=min(2, os.cpu_count() or 1),
                   help="rendering processes (default 2)")
    p.add_argument("--data", type=Path, default=Path(data),
                   help=f"cache of rendered {what}, reused by a rerun (default {data})")


def _cmd_train_recognizer(a: argparse.Namespace) -> None:
    from console.progress import ProgressPrinter
    from pipeline.recognize.train import TrainConfig, recalibrate_command, train_command

    arg.output_folder(a.out)
    arg.output_folder(a.data, flag="--data")
    from pipeline.recognize.weights import file_sha256

    config = TrainConfig(scenes=a.scenes, seed=a.seed, epochs=a.epochs, workers=a.workers,
                         views=a.views, add_seeds=tuple(a.add_seed),
                         **({"lr": a.lr} if a.lr is not None else {}),
                         init=str(a.init) if a.init else "")
    if a.calibrate_only:  # keeps the trained run's settings (report.json); --init is scored
        r = recalibrate_command(a.out, config, a.data)
        print(f"recalibrated {a.out} with {r.config.views} view(s): held-out top-1 classes "
              f"{r.class_top1:.3f}, colours "
              f"{r.colour_top1:.3f}; unseen-object tests flag "
              f"{100 * r.unknown_rate_held_out:.1f} % of held-out crops")
        if r.init_test:
            print(f"the weights fine-tuned from, on the same test crops: classes "
                  f"{r.init_test['class_top1']:.3f}, colours {r.init_test['colour_top1']:.3f}")
        return
    if a.init and a.init.is_file():
        config = replace(config, init_sha256=file_sha256(a.init))
    command = (f"freegrasp train recognizer --out {a.out} --scenes {a.scenes} --seed {a.seed} "
               + "".join(f"--add-seed {s} " for s in a.add_seed)
               + f"--epochs {a.epochs}" + (f" --lr {a.lr:g}" if a.lr is not None else "")
               + (f" --init {a.init}" if a.init else "")
               + (f" --views {a.views}" if a.views != TrainConfig.views else ""))
    scenes_bar, epochs_bar = ProgressPrinter("rendering"), ProgressPrinter("training")
    r = train_command(a.out, config, a.data, scenes_bar, epochs_bar, command)
    scenes_bar.close()
    epochs_bar.close()
    print(f"held-out top-1: classes {r.class_top1:.3f}, colours {r.colour_top1:.3f} "
          f"({r.crops['test']} test crops from {r.crops['held_out_scenes']} held-out scenes)"
          + (f"; before fine-tuning {r.init_test['class_top1']:.3f}, "
             f"{r.init_test['colour_top1']:.3f}" if r.init_test else "") + "; "
          f"data {r.seconds.get('data', 0):.0f} s, training {r.seconds['train']:.0f} s")
    print(f"wrote {a.out}/recognizer.safetensors, report.json, confusion.png, MODEL_CARD.md")


def _cmd_train_occlusion(a: argparse.Namespace) -> None:
    from console.progress import ProgressPrinter
    from pipeline.occlusion.train import OcclusionTrainConfig, train_command

    arg.output_folder(a.out)
    arg.output_folder(a.data, flag="--data")
    config = OcclusionTrainConfig(scenes=a.scenes, seed=a.seed, epochs=a.epochs,
                                  workers=a.workers, threshold=a.threshold or 0.0)
    command = (f"freegrasp train occlusion --out {a.out} --scenes {a.scenes} --seed {a.seed} "
               f"--epochs {a.epochs}" + (f" --threshold {a.threshold:g}" if a.threshold else ""))
    scenes_bar, epochs_bar = ProgressPrinter("rendering"), ProgressPrinter("training")
    r = train_command(a.out, config, a.data, scenes_bar, epochs_bar, command)
    scenes_bar.close()
    epochs_bar.close()
    t = r.test["all"]
    print(f"held-out pairs: precision {t['precision']:.3f}, recall {t['recall']:.3f}, F1 "
          f"{t['f1']:.3f} at threshold {r.calibration['threshold']:.3f} ({r.pairs['test']} "
          f"test pairs); data {r.seconds['data']:.0f} s, training {r.seconds['train']:.0f} s")
    print(f"wrote {a.out}/occlusion.safetensors, report.json, MODEL_CARD.md")
