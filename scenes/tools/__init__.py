"""Benchmarks of the scene generator: ``freegrasp bench scenes``. Nothing in the core imports
them."""
