"""The variants of ``freegrasp eval baselines`` (names only: the CLI lists them without
importing the evaluation). :mod:`pipeline.evaluation.suite` runs them."""

from __future__ import annotations

VARIANTS: dict[str, tuple[str, dict[str, str]]] = {
    "ours": ("the base choice", {}),
    "depth-marks": ("marks from depth (no truth)", {"localizer": "depth"}),
    "thinkgrasp-style": ("always the target", {"reasoner": "thinkgrasp-style"}),
    "random-free": ("a random free object", {"reasoner": "random-free"}),
    "oracle-decision": ("the true decision", {"reasoner": "oracle"}),
    "true-graph": ("true occlusion graph", {"reasoner": "oracle-graph"}),
    "true-labels": ("true class labels", {"localizer": "oracle-labelled",
                                          "recognizer": "none"}),
    "oracle-masks": ("true masks", {"segmenter": "oracle"}),
    "rules-occlusion": ("what lies on what by the rules", {}),
    "learned-occlusion": ("what lies on what by the learned estimator", {}),
}
"""name -> (what it changes, the stages it changes)."""

VARIANT_SETTINGS: dict[str, dict[str, dict[str, object]]] = {
    "rules-occlusion": {"reasoner": {"occlusion": {"estimator": "rules"}}},
    "learned-occlusion": {"reasoner": {"occlusion": {"estimator": "learned"}}},
}
"""name -> the settings it changes, per stage (merged into the base choice's options);
these variants need the ``geometric`` reasoner."""
