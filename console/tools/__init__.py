"""Benchmarks and fuzzing of the console: ``freegrasp bench console`` and the recordings
fuzz (``freegrasp bench fuzz``). Nothing in the core imports them."""
