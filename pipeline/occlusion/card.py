"""A training run's report (``report.json``) and the occlusion estimator's model card
(``MODEL_CARD.md``) written from it beside the weights."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from pipeline.occlusion.pairs import CHANNELS, NEAR_PX, SCALAR_NAMES, WINDOW
from pipeline.occlusion.training_data import DUE, POSITIVE


@dataclass
class OcclusionReport:
    """What a training run did and measured: its settings, pair counts per split, the
    calibration, the held-out pair scores (per localizer, and the rules' votes as the
    peer), the loss per epoch, the seconds spent rendering and training, the command."""

    config: dict[str, Any]
    pairs: dict[str, int]
    calibration: dict[str, float]
    test: dict[str, Any]
    history: list[dict[str, float]]
    seconds: dict[str, float]
    command: str = ""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _row(name: str, s: dict) -> str:
    return (f"| {name} | {s['precision']:.3f} | {s['recall']:.3f} | {s['f1']:.3f} | "
            f"{s['chosen']} | {s['due']} |")


def model_card(r: OcclusionReport) -> str:
    c, cal, t = r.config, r.calibration, r.test
    lines = [
        "# Occlusion estimator: model card",
        "",
        "What it does: for two neighbouring marks a and b of a top-down RGB-D view of the bin, "
        "the probability that a lies on b (hides part of it). The reasoner builds its "
        "occlusion graph from these (`[reasoner.occlusion] estimator = \"learned\"`).",
        "",
        "## Inputs",
        f"- Pairs whose perceived regions, each grown by {NEAR_PX} px, meet; both orders.",
        f"- A {WINDOW} x {WINDOW} px window around where they meet, {CHANNELS} channels: "
        "height above the bin floor, region a, region b, the other regions, RGB.",
        f"- {len(SCALAR_NAMES)} numbers: the rules estimator's border votes in both "
        "directions, contact, heights, sizes (`pipeline/occlusion/pairs.py`).",
        "- No simulator truth: depth, RGB and the regions a step perceives.",
        "",
        "## Training data",
        f"- {r.pairs['scenes']} scenes rendered by our generator from seed {c['seed']} on the "
        "occlusion stream (`SeedSequence([seed, k, 0x0CC1])`, which no dataset build, test, "
        "benchmark or the recognizer's training draws from); half with 20 objects, the rest "
        "4-20; depth noise on a third.",
        "- Each scene perceived by the default pipeline twice: oracle points (the paper's GT "
        "localization) and depth marks, watershed regions.",
        f"- Label: a hides at least {POSITIVE:.0%} of b's silhouette (the simulator's "
        "hidden fraction) is positive, nothing hidden is negative, in between is left out.",
        f"- Pairs: {r.pairs['train']} training, {r.pairs['calibrate']} calibration, "
        f"{r.pairs['test']} test, split by scene.",
        "",
        "## Training",
        f"- `{r.command}`" if r.command else "- (command not recorded)",
        f"- {c['epochs']} epochs, AdamW, one-cycle lr {c['lr']}, batch {c['batch']}, the "
        "eight flips and turns of a top-down view; "
        + (f"{r.seconds['data']:.0f} s rendering, " if r.seconds.get("data") else
         "pairs read from the --data cache, ")
        + f"{r.seconds.get('train', 0):.0f} s training on this machine's CPU.",
        f"- Calibration on held-out scenes: temperature {cal['temperature']:.3f}; edge "
        f"threshold {cal['threshold']:.3f} ("
        + (f"set by --threshold; the best pair F1 is at {cal['best_f1_threshold']:.3f}"
           if c.get("threshold") else "the best pair F1")
        + f"), unsure between {cal['unsure_low']:.3f} and {cal['unsure_high']:.3f}.",
        "",
        "## Held-out test pairs",
        f"Right: a hides anything of b; recall over pairs hiding >= {DUE:.0%}; before mutual "
        "pairs and cycles are resolved. `freegrasp bench occlusion` measures the graph.",
        "",
        "| pairs | precision | recall | F1 | chosen | due |",
        "| --- | --- | --- | --- | --- | --- |",
        _row("all", t["all"]),
        *(_row(name, t[name]) for name in ("oracle", "depth") if name in t),
        _row("rules: any border vote (peer)", t["rules_votes"]),
        "",
        "## Limits",
        "- Trained on simulated renders of our catalog only; a real camera's depth holes "
        "and reflections are not in its data.",
        "- Regions farther apart than the grown margin are never scored: an occluder whose "
        "region misses the target by more is not found.",
        "- A tall object touching a low rim (a bottle against a bowl's edge) can read as "
        "lying on it.",
        "",
    ]
    return "\n".join(lines)
