"""Hand-built scenes with known geometry for tests (no physics)."""

from __future__ import annotations

from scenes.catalog import get_class
from scenes.generate import ObjectSpec, Pose, Scene


def box_scene(objects: list[tuple[str, float, tuple[float, float, float]]], seed: int = 0) -> Scene:
    """A Scene of catalog objects placed by hand, upright: (class, size [m], position [m])."""
    objs, poses = [], {}
    for k, (cls, size, pos) in enumerate(objects, start=1):
        colour = get_class(cls).colours[0].name
        objs.append(ObjectSpec(k, cls, colour, size))
        poses[k] = Pose(tuple(float(v) for v in pos), (1.0, 0.0, 0.0, 0.0))
    return Scene(seed, tuple(objs), poses)
