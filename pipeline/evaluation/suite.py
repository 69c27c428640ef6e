"""Baselines and ablations in one harness: the same rows, each variant its own static run
(``OUT/<variant>/``, resumable like any run), then one table with all of them beside the
paper's rows.

Every variant changes one thing of the base choice (the command's backends, by default the
truth-free combination), so a row of the table differs from ``ours`` in one decision:

========================  ==================================================================
``ours``                  the base choice
``depth-marks``           ``depth`` localizer (marks from depth, no truth) instead of oracle points
``thinkgrasp-style``      always the grounded target (no obstruction reasoning)
``random-free``           a random object with nothing on it
``oracle-decision``       the true decision (``oracle`` reasoner): what perception allows
``true-graph``            the paper's rule on the true occlusion graph (``oracle-graph``)
``true-labels``           marks carry the true class (``oracle-labelled``, no recognizer)
``oracle-masks``          the true mask of the chosen object (``oracle`` segmenter)
``rules-occlusion``       the geometric reasoner's occlusion graph by the rules
``learned-occlusion``     ... by the learned estimator (:mod:`pipeline.occlusion`)
========================  ==================================================================
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from pipeline.backend_config import with_flags
from pipeline.backends import BackendChoice
from pipeline.evaluation.results import StaticResults
from pipeline.evaluation.runner import Progress
from pipeline.evaluation.static import backends_record, chosen_rows, evaluate_static
from pipeline.evaluation.variants import VARIANT_SETTINGS, VARIANTS
from scenes.errors import FreeGraspError
from scenes.freegraspdata import FreeGraspDataset


def variant_choice(base: BackendChoice, name: str) -> BackendChoice:
    """``base`` with variant ``name``'s stages replaced; a replaced stage keeps ``base``'s
    options only where the variant names the same backend (e.g. depth-marks on a base whose
    localizer is already ``depth``)."""
    if name not in VARIANTS:
        raise FreeGraspError(f"unknown variant {name!r}; variants: {', '.join(VARIANTS)}")
    choice = with_flags(base, **VARIANTS[name][1])
    settings = VARIANT_SETTINGS.get(name)
    if not settings:
        return choice
    if choice.reasoner != "geometric":
        raise FreeGraspError(f"variant {name!r} changes the geometric reasoner's settings; "
                             f"the base reasoner is {choice.reasoner!r}")
    options = {stage: dict(kw) for stage, kw in choice.options.items()}
    for stage, changes in settings.items():
        mine = options.setdefault(stage, {})
        for key, value in changes.items():
            mine[key] = {**mine.get(key, {}), **value} if isinstance(value, dict) else value
    return replace(choice, options=options)


def evaluate_suite(root: Path, out: Path, base: BackendChoice | None = None,
                   variants: Sequence[str] | None = None, limit: int | None = None,
                   workers: int = 1, progress: Progress | None = None,
                   ray: str | None = None,
                   ours: StaticResults | None = None) -> list[StaticResults]:
    """One static run per variant (default: all of :data:`VARIANTS`) in ``out/<variant>/``.
    ``ours``: a finished static run of ``base`` on the same rows (``eval all``'s), taken as
    the ``ours`` variant instead of running the same rows again; it must have the spec that
    variant's run would have."""
    base = base or BackendChoice()
    names = list(variants or VARIANTS)
    for n in names:
        variant_choice(base, n)  # every name checked before the first run
    runs = []
    for k, name in enumerate(names):
        if name == "ours" and ours is not None:
            if ours.spec.get("rows") != len(chosen_rows(len(FreeGraspDataset(root)), limit)) \
                    or ours.spec.get("backends") != backends_record(base):
                raise FreeGraspError("the static run given as 'ours' has other rows or "
                                     "backends than this suite's base; run it again")
            runs.append(replace(ours, name=f"ours: {VARIANTS['ours'][0]}"))
            continue
        def tell(done: int, total: int, text: str, k: int = k, name: str = name) -> None:
            if progress:
                progress(done, total, f"{name} ({k + 1}/{len(names)}) {text}".strip())
        runs.append(evaluate_static(root, Path(out) / name, variant_choice(base, name), limit,
                                    workers, tell, name=f"{name}: {VARIANTS[name][0]}",
                                    ray=ray))
    return runs
