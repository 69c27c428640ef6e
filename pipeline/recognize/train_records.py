"""A recognizer training run's settings (:class:`TrainConfig`) and what it reports
(:class:`TrainReport`), shared by the training loop and the model card."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from pipeline.recognize.weights import (
    RecognizerError,
)


@dataclass(frozen=True)
class TrainConfig:
    """``scenes`` rendered for training (``held_out`` of them kept apart), ``epochs`` over
    the training crops in batches of ``batch``; ``lr`` peak learning rate; ``threads`` the
    torch CPU threads (fixed so a run is reproducible); ``init`` a weights file to start
    from (fine-tuning; empty: random initialisation) and ``init_sha256`` its digest, so a
    run, and a resumed one, starts from exactly those weights. ``add_seeds``: more seeds
    whose ``scenes`` scenes each are trained on beside the seed's, each seed keeping the
    held-out scenes a run on it alone keeps (:func:`~pipeline.recognize.crop_store.split_seeds`).
    ``views``: the test-time
    views (:data:`~pipeline.recognize.model.VIEW_TURNS`) the held-out figures, calibration
    and, through the weights, recognition average over."""

    scenes: int = 2000
    seed: int = 0
    epochs: int = 30
    batch: int = 128
    lr: float = 3e-3
    weight_decay: float = 1e-4
    colour_weight: float = 0.5
    label_smoothing: float = 0.05
    held_out: float = 0.1
    workers: int = 2
    threads: int = 2
    channels: tuple[int, ...] = (32, 64, 128, 192)
    hidden: int = 192
    ood_quantile: float = 0.995
    init: str = ""
    init_sha256: str = ""
    views: int = 2
    add_seeds: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if len(set(self.seeds)) != len(self.seeds):
            raise RecognizerError(f"seeds {list(self.seeds)}: each seed once (--add-seed "
                                  "names seeds other than --seed and each other)")

    @property
    def seeds(self) -> tuple[int, ...]:
        """Every seed whose scenes the run trains on, ``seed`` first."""
        return (self.seed, *self.add_seeds)


@dataclass
class TrainReport:
    config: TrainConfig
    crops: dict[str, int]
    seconds: dict[str, float]
    class_top1: float
    colour_top1: float
    per_class: dict[str, dict[str, float]]
    per_colour: dict[str, dict[str, float]]
    confusion: list[list[int]]
    classes: tuple[str, ...]
    colours: tuple[str, ...]
    temperature: float
    ood_threshold: float
    unknown_rate_held_out: float
    history: list[dict[str, float]] = field(default_factory=list)
    command: str = ""
    ood_mahalanobis_threshold: float = float("inf")
    recalibrated: bool = False  # calibrated again later by --calibrate-only
    init_training: dict[str, Any] = field(default_factory=dict)  # the init weights' own record
    # the init weights on this run's test crops, before fine-tuning ({} if not measured)
    init_test: dict[str, float] = field(default_factory=dict)
    # sha256 of the recognizer that joined the depth parts when the crops were rendered
    # (`merge_parts.CROPS_MERGE` asks the shipped one), so the crops are those weights' too
    crops_joined_by: str = ""
    # the same for each seed of a run on several ({str(seed): sha256})
    crops_joined_by_seed: dict[str, str] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["config"] = asdict(self.config)
        return d
