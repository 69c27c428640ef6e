"""Backends by name, per stage. Real-model backends import their libraries lazily and
fail with a message naming the missing package, weights file or API key."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from scenes.errors import FreeGraspError

if TYPE_CHECKING:  # the registry itself stays light: the CLI reads its names for --help
    from pipeline.step import Pipeline


class BackendError(FreeGraspError):
    """An unknown backend name, or a backend that cannot start (missing package, key...)."""


def _oracle_localizer(**kw: Any):
    from pipeline.localize import OracleLocalizer

    return OracleLocalizer(**kw)


def _oracle_labelled_localizer(**kw: Any):
    from pipeline.localize import OracleLocalizer

    return OracleLocalizer(labelled=True, **kw)


def _learned_recognizer(**kw: Any):
    from pipeline.recognize import LearnedRecognizer

    return LearnedRecognizer(**kw)


def _no_recognizer(**kw: Any):
    from pipeline.recognize import NoRecognizer

    return NoRecognizer(**kw)


def _depth_localizer(**kw: Any):
    from pipeline.localize import DepthLocalizer

    return DepthLocalizer(**kw)


def _geometric_reasoner(**kw: Any):
    from pipeline.reasoning import GeometricReasoner

    return GeometricReasoner(**kw)


def _oracle_reasoner(**kw: Any):
    from pipeline.reason_oracle import OracleReasoner

    return OracleReasoner(**kw)


def _oracle_segmenter(**kw: Any):
    from pipeline.segment import OracleSegmenter

    return OracleSegmenter(**kw)


def _watershed_segmenter(**kw: Any):
    from pipeline.segment import WatershedSegmenter

    return WatershedSegmenter(**kw)


def _antipodal_grasper(**kw: Any):
    from pipeline.grasping import AntipodalGrasper

    return AntipodalGrasper(**kw)


REGISTRY: dict[str, dict[str, Callable[..., Any]]] = {
    # "oracle" points like Molmo, without labels; "oracle-labelled" adds the true class
    # names (an ablation: what perfect recognition gives)
    "localizer": {"oracle": _oracle_localizer, "depth": _depth_localizer,
                  "oracle-labelled": _oracle_labelled_localizer},
    "recognizer": {"learned": _learned_recognizer, "none": _no_recognizer},
    "reasoner": {"geometric": _geometric_reasoner, "oracle": _oracle_reasoner},
    "segmenter": {"oracle": _oracle_segmenter, "watershed": _watershed_segmenter},
    "grasper": {"antipodal": _antipodal_grasper},
}


def make(stage: str, name: str, **kwargs: Any) -> Any:
    """The backend ``name`` of ``stage``; unknown names list the valid ones."""
    if stage not in REGISTRY:
        raise BackendError(f"unknown stage {stage!r}; stages: {', '.join(REGISTRY)}")
    options = REGISTRY[stage]
    if name not in options:
        raise BackendError(f"unknown {stage} {name!r}; valid: {', '.join(options)}")
    return options[name](**kwargs)


@dataclass(frozen=True)
class BackendChoice:
    """Backend names per stage (the CLI's ``--localizer`` ... flags). The default is the
    truth-free combination: oracle points without labels (the paper's GT localization),
    the learned recognizer, the geometric reasoner, the watershed segmenter."""

    localizer: str = "oracle"
    reasoner: str = "geometric"
    segmenter: str = "watershed"
    grasper: str = "antipodal"
    recognizer: str = "learned"

    def build(self) -> Pipeline:
        from pipeline.step import Pipeline

        recognizer = make("recognizer", self.recognizer)
        return Pipeline(make("localizer", self.localizer), make("reasoner", self.reasoner),
                        make("segmenter", self.segmenter), make("grasper", self.grasper),
                        recognizer if self.recognizer != "none" else None)

    @property
    def labels(self) -> str:
        """Where the marks' class names come from, for reports."""
        if self.localizer == "oracle-labelled":
            return "simulator truth (oracle-labelled: an ablation)"
        if self.recognizer == "learned":
            return "learned recognizer (no truth)"
        return "none (the reasoner sees unlabelled marks)"
