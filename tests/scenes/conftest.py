"""Shared helpers for the bin-world tests: hand-built scenes with known geometry."""

from __future__ import annotations

import numpy as np
import pytest

from scenes.generate import ObjectSpec, Pose, Scene


def box_scene(boxes: list[tuple[str, float, tuple[float, float, float]]], seed: int = 0) -> Scene:
    """A Scene of catalog objects placed by hand (no physics): (class, size, position)."""
    objs, poses = [], {}
    for k, (cls, size, pos) in enumerate(boxes, start=1):
        from scenes.catalog import get_class

        colour = get_class(cls).colours[0].name
        objs.append(ObjectSpec(k, cls, colour, size))
        poses[k] = Pose(tuple(float(v) for v in pos), (1.0, 0.0, 0.0, 0.0))
    return Scene(seed, tuple(objs), poses)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
