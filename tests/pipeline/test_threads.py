"""Importing the pipeline or the console shortens OpenBLAS's spin before numpy loads
(pipeline/threads.py), and leaves a user's own setting alone."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def _python(code: str, preset: str | None = None) -> str:
    """stdout of ``code`` in a fresh interpreter whose OPENBLAS_THREAD_TIMEOUT is ``preset``
    (None: unset)."""
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_THREAD_TIMEOUT"}
    if preset is not None:
        env["OPENBLAS_THREAD_TIMEOUT"] = preset
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True).stdout.strip()


@pytest.mark.parametrize("module", ["pipeline", "console.cli"])
def test_importing_sets_the_short_spin_unless_the_user_set_one(module: str) -> None:
    code = f"import {module}, os; print(os.environ['OPENBLAS_THREAD_TIMEOUT'])"
    assert _python(code) == "4"
    assert _python(code, preset="20") == "20"


@pytest.mark.parametrize("package", ["pipeline", "console"])
def test_the_setting_comes_before_numpy_is_loaded(package: str) -> None:
    """The ``freegrasp`` entry point (console.cli) first runs ``console/__init__``: when it
    has run, the variable is set and numpy (whose OpenBLAS reads it on loading) is not."""
    code = (f"import sys, os, {package}; "
            "print('numpy' in sys.modules, os.environ['OPENBLAS_THREAD_TIMEOUT'])")
    assert _python(code) == "False 4"
