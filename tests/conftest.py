"""Session fixtures shared across packages."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory: pytest.TempPathFactory):
    """A 12-scenario dataset (two per category), built once per test session."""
    from scenes.dataset_build import build_dataset

    out: Path = tmp_path_factory.mktemp("ds")
    lines: list[str] = []
    report = build_dataset(out, 12, seed=5, workers=1, progress=lines.append)
    assert lines and "scenes 1 " in lines[0]
    return out, report


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(1234)
