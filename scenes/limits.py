"""Limits of the bin world that the command line checks too (kept free of heavy imports,
so ``freegrasp --help`` and argument errors stay instant)."""

MAX_SCENE_OBJECTS = 40
"""The most objects a scene may hold: twice the generator's 20; the bin holds no more."""
