"""numpy's BLAS threads stop spinning as soon as a call ends.

numpy's OpenBLAS starts a thread per core and, after each call, keeps them spinning (2^28
cycles, about 0.1 s, by default) in case another call follows. The pipeline's stages
alternate numpy (depth segmentation, watershed regions, grasps) with torch (the
recognizer's CNN, the reasoner's embedding model), and torch's two OpenMP threads then
share the two cores with the spinning ones: in the oracle run of ``freegrasp bench step``
the recognizer's forward pass over 20 crops took 47 ms per step, against 12 ms with
``OPENBLAS_THREAD_TIMEOUT=4`` (2^4 cycles) and 11 ms with numpy's BLAS limited to one
thread (which slows the stages that use two: grasp estimation on 20 000 points 0.035 ->
0.053 s).

The setting must be in the environment before OpenBLAS loads, so importing
:mod:`pipeline` or :mod:`console` sets it (unless the user has set it), before anything
imports numpy. A program that imports numpy first keeps OpenBLAS's default.
"""

from __future__ import annotations

import os

SPIN_VARIABLE = "OPENBLAS_THREAD_TIMEOUT"
SPIN_LOG2_CYCLES = "4"  # OpenBLAS's minimum


def short_blas_spin() -> None:
    """Put ``OPENBLAS_THREAD_TIMEOUT=4`` in the environment unless it is already set."""
    os.environ.setdefault(SPIN_VARIABLE, SPIN_LOG2_CYCLES)


short_blas_spin()
