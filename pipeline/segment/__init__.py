"""Segmenters: the decided object's mask (the paper uses LangSAM)."""

from pipeline.segment.oracle import OracleSegmenter
from pipeline.segment.watershed import WatershedSegmenter, watershed_regions

__all__ = ["OracleSegmenter", "WatershedSegmenter", "watershed_regions"]
