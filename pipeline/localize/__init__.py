"""Localizers: a point per object, numbered 1..N (the paper uses Molmo)."""

from pipeline.localize.depth import DepthLocalizer, DepthLocalizerConfig
from pipeline.localize.oracle import OracleLocalizer

__all__ = ["DepthLocalizer", "DepthLocalizerConfig", "OracleLocalizer"]
