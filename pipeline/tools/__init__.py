"""Benchmarks and tools over the pipeline: ``freegrasp bench step / clutter / grasp / grounding
/ fuzz`` and ``freegrasp doctor``. Nothing in the core imports them."""
