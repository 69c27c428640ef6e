"""Reasoners that choose the next object to grasp without a VLM.

``GeometricReasoner`` (name ``"geometric"``): instruction parsing, grounding by the
all-MiniLM-L6-v2 embedding, measured colours and image positions, and an occlusion graph
estimated from depth. The pure pieces are usable on their own: ``parse_instruction(text)
-> Referent`` and ``estimate_occlusion(depth, regions) -> networkx.DiGraph``.

Nothing here loads a model at import; the embedding model loads on first use.
"""

from pipeline.reasoning.geometric import GeometricConfig, GeometricReasoner
from pipeline.reasoning.grounding import GroundingConfig
from pipeline.reasoning.obstruction import (
    OcclusionConfig,
    PickPlan,
    edge_metrics,
    estimate_occlusion,
    plan_pick,
)
from pipeline.reasoning.parse import Referent, parse_instruction
from pipeline.reasoning.regions import BinFrame, estimate_bin, estimate_regions

__all__ = [
    "BinFrame",
    "GeometricConfig",
    "GeometricReasoner",
    "GroundingConfig",
    "OcclusionConfig",
    "PickPlan",
    "Referent",
    "edge_metrics",
    "estimate_bin",
    "estimate_occlusion",
    "estimate_regions",
    "parse_instruction",
    "plan_pick",
]
