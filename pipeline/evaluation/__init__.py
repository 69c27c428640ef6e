"""Evaluation: the paper's tables from one command.

- :mod:`~pipeline.evaluation.static`: RSR / SSR and localization per row of a dataset;
- :mod:`~pipeline.evaluation.results`: the tables in the paper's shape, with its rows;
- :mod:`~pipeline.evaluation.runner`: resumable runs on N worker processes;
- :mod:`~pipeline.evaluation.chart`: PNG charts (OpenCV).
"""

from pipeline.evaluation.results import PAPER_STATIC, RowResult, StaticResults, write_static
from pipeline.evaluation.runner import RunError
from pipeline.evaluation.static import evaluate_static

__all__ = ["PAPER_STATIC", "RowResult", "RunError", "StaticResults", "evaluate_static",
           "write_static"]
