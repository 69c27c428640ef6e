"""The truth firewall: only backends whose name starts with ``oracle`` see simulator truth.

Every other backend gets the observation without ``truth`` (:meth:`Observation.without_truth`)
and a reasoning context without the target instance (``ReasonContext.target_instance``), so a
decision backend cannot read the answer, directly or through what the pipeline hands it.
The executor's "which body did we grasp" check stays on the simulator side, outside it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from pipeline.stages import ReasonContext
from scenes.views import Observation

TRUTH_FIELDS = ("target_instance",)
"""Fields of :class:`ReasonContext` that hold simulator truth."""


def sees_truth(backend: Any) -> bool:
    """Whether ``backend`` may read truth: its ``name`` starts with ``oracle``."""
    return str(getattr(backend, "name", "")).startswith("oracle")


def observation_for(backend: Any, obs: Observation) -> Observation:
    return obs if sees_truth(backend) else obs.without_truth()


def context_for(backend: Any, context: ReasonContext) -> ReasonContext:
    if sees_truth(backend) or all(getattr(context, f) is None for f in TRUTH_FIELDS):
        return context
    return replace(context, **{f: None for f in TRUTH_FIELDS})
