"""Hand-built scenes with known geometry for tests (no physics)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenes.catalog import get_class
from scenes.generate import ObjectSpec, Pose, Scene
from scenes.workcell import Workcell


def box_scene(objects: list[tuple[str, float, tuple[float, float, float]]], seed: int = 0) -> Scene:
    """A Scene of catalog objects placed by hand, upright: (class, size [m], position [m])."""
    objs, poses = [], {}
    for k, (cls, size, pos) in enumerate(objects, start=1):
        colour = get_class(cls).colours[0].name
        objs.append(ObjectSpec(k, cls, colour, size))
        poses[k] = Pose(tuple(float(v) for v in pos), (1.0, 0.0, 0.0, 0.0))
    return Scene(seed, tuple(objs), poses)


@dataclass(frozen=True)
class Put:
    """One object: class, colour (None: the class's first), size [m] (None: mid-range),
    ``xy`` offset from the bin centre [m] (+x = image up, +y = image left), yaw [deg],
    ``on``: index of the object it lies on (None: the floor)."""

    cls: str
    xy: tuple[float, float]
    colour: str | None = None
    size: float | None = None
    yaw: float = 0.0
    on: int | None = None


def stacked_scene(puts: list[Put]) -> Scene:
    """A Scene of catalog objects placed by hand (no physics), each on the bin floor or on
    the top of the object ``on`` names."""
    bin_ = Workcell.default().red_bin
    objs, poses, tops = [], {}, []
    for k, p in enumerate(puts, start=1):
        c = get_class(p.cls)
        size = p.size if p.size is not None else sum(c.size_range) / 2
        colour = p.colour or c.colours[0].name
        model = c.build(size, colour)
        lo, hi = model.mesh.bounds[0][2], model.mesh.bounds[1][2]
        base = bin_.floor_z if p.on is None else tops[p.on]
        z = base - float(lo) + 2e-4
        tops.append(z + float(hi))
        yaw = np.radians(p.yaw)
        objs.append(ObjectSpec(k, c.name, colour, size))
        poses[k] = Pose((bin_.centre[0] + p.xy[0], bin_.centre[1] + p.xy[1], z),
                        (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2))))
    return Scene(0, tuple(objs), poses)
