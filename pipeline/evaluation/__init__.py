"""Evaluation: the paper's tables from one command.

- :mod:`~pipeline.evaluation.static`: RSR / SSR and localization per row of a dataset;
- :mod:`~pipeline.evaluation.results`: the tables in the paper's shape, with its rows;
- :mod:`~pipeline.evaluation.suite`: baselines and ablations side by side;
- :mod:`~pipeline.evaluation.episodes`: simulated episodes, SR / PE / SPL;
- :mod:`~pipeline.evaluation.stats`: instruction statistics;
- :mod:`~pipeline.evaluation.report`: the Markdown report;
- :mod:`~pipeline.evaluation.runner`: resumable runs on N worker processes or Ray;
- :mod:`~pipeline.evaluation.chart`: PNG charts (OpenCV).

The names below load on first use, so the command line can list the variants
(:mod:`~pipeline.evaluation.variants`) without importing torch or PyBullet.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {"PAPER_STATIC": "results", "RowResult": "results", "StaticResults": "results",
            "write_static": "results", "RunError": "runner", "evaluate_static": "static"}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(f"pipeline.evaluation.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'pipeline.evaluation' has no attribute {name!r}")
