"""Benchmarks of the arm: ``freegrasp bench ik`` and ``freegrasp bench pick``. Nothing in the
core imports them."""
