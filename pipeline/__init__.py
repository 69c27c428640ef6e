"""FreeGrasp pipeline: localize -> mark -> reason -> segment -> grasp (issue #4)."""

from pipeline import threads as _threads  # noqa: F401 (OpenBLAS's spin, before numpy loads)
