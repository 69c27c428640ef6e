"""The PyBullet body of an object has every convex piece of its model."""

from __future__ import annotations

import numpy as np
import pytest

from scenes.catalog import get_class
from scenes.generate import ObjectSpec
from scenes.physics import MAX_SHAPE_ARRAY, BinPhysics
from scenes.workcell import Workcell


@pytest.mark.parametrize("cls", ["bowl", "scissors"])
def test_every_piece_collides(cls: str) -> None:
    """A ray straight down onto each piece's top (object frame = world frame, lifted clear
    of the bin) hits the body at that piece's height: no piece is dropped, even past
    PyBullet's 16-shape limit of shape arrays."""
    model = ObjectSpec(1, cls, get_class(cls).colours[0].name, 0.15).model()
    pieces = model.collision_parts
    assert len(pieces) > MAX_SHAPE_ARRAY  # the case the limit would break
    with BinPhysics(Workcell.default()) as sim:
        lift = np.array([0.0, 2.0, 1.0])  # far from the workcell
        body = sim.add_object(1, model, lift, np.array([1.0, 0.0, 0.0, 0.0]))
        sim.client.changeDynamics(body, -1, mass=0)  # keep it still
        missed = []
        for k, v in enumerate(pieces):
            top = v[np.argmax(v[:, 2])]
            # a point just inside the piece, below its highest vertex, towards its centre
            probe = top + 0.3 * (v.mean(0) - top)
            start, end = lift + probe + [0, 0, 0.5], lift + probe - [0, 0, 0.5]
            hits = sim.client.rayTestBatch([start.tolist()], [end.tolist()])
            hit_z = hits[0][3][2] - lift[2]
            # the first surface hit from above is at or above this piece's probe point
            if hits[0][0] != body or hit_z < probe[2] - 1e-4:
                missed.append(k)
        assert missed == []

