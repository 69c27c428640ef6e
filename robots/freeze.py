"""Objects at rest made static while a pick cannot touch them.

In a full bin every physics tick solves the resting contacts of every object (up to 300
solver iterations x 4 substeps, see ``robots.world``), although for most of a pick the arm
is nowhere near them: moving to the pre-grasp, carrying the object to the blue bin,
dropping it, going home. :class:`Freezer` gives the objects zero mass (PyBullet's static
bodies) for those phases and their mass and inertia back for the phases in the bin
(descend, close, lift), where every object is simulated as before, and at the end.

Frozen objects are at rest, so static changes nothing for them; anything that the arm,
the held object or a body woken before comes within :data:`WAKE_MARGIN` of while frozen
(and was not that close when the phase began) is woken before they touch
(:meth:`Freezer.wake_touched`), so nothing the pick reaches is an immovable wall. Objects
still moving when a frozen phase begins stay dynamic.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager

import numpy as np

from scenes.bullet import BulletClient

MOVING_SPEED = 0.01
"""Speed [m/s] above which an object counts as moving (it is not frozen)."""
WAKE_MARGIN = 0.01
"""Distance [m] at which a frozen object is woken by a body that may push it: a few
ticks before contact at the arm's speeds (1.5 m/s covers 6 mm per 1/240 s tick)."""


class Freezer:
    """Freezes and thaws the objects of one world (``bodies``: instance -> PyBullet body)."""

    def __init__(self, client: BulletClient, robot: int, bodies: Mapping[int, int]) -> None:
        self.client = client
        self.robot = robot
        self.bodies = dict(bodies)
        self._instance = {b: i for i, b in bodies.items()}
        self._saved: dict[int, tuple[float, list[float]]] = {}
        self._pushers: set[int] = set()
        self._resting: set[tuple[int, int]] = set()
        self._boxes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.woken: list[int] = []  # instances woken by contact, in order

    @property
    def frozen(self) -> set[int]:
        """Instance ids static now."""
        return {self._instance[b] for b in self._saved}

    def freeze(self, keep: set[int] = frozenset()) -> None:  # type: ignore[assignment]
        """Make every object at rest that is not in ``keep`` (instance ids) static; the arm,
        ``keep`` and what they wake may push them awake."""
        c = self.client
        self._pushers = {self.robot} | {self.bodies[i] for i in keep if i in self.bodies}
        for i, b in self.bodies.items():
            if i in keep or b in self._saved:
                continue
            v, w = c.getBaseVelocity(b)
            if float(np.linalg.norm(v)) > MOVING_SPEED or float(np.linalg.norm(w)) > 0.2:
                self._pushers.add(b)
                continue
            info = c.getDynamicsInfo(b, -1)
            self._saved[b] = (float(info[0]), list(info[2]))
            c.changeDynamics(b, -1, mass=0.0)
            c.resetBaseVelocity(b, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        self._boxes = {b: self._box(b) for b in self._saved}
        self._resting = {(p, f) for p in self._pushers for f in self._saved if self._near(p, f)}

    def thaw(self) -> None:
        """Every object dynamic again, at its pose, at rest."""
        for body in list(self._saved):
            mass, inertia = self._saved.pop(body)
            self.client.changeDynamics(body, -1, mass=mass, localInertiaDiagonal=inertia)
        self._pushers = set()

    def _box(self, body: int, link: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self.client.getAABB(body, -1 if link is None else link)
        return np.asarray(lo) - WAKE_MARGIN, np.asarray(hi) + WAKE_MARGIN

    def _pusher_boxes(self, body: int) -> list[tuple[np.ndarray, np.ndarray]]:
        if body == self.robot:
            return [self._box(body, j) for j in range(-1, self.client.getNumJoints(body))]
        return [self._box(body)]

    def _near(self, pusher: int, frozen: int) -> bool:
        flo, fhi = self._boxes[frozen]
        if not any(np.all(lo <= fhi) and np.all(flo <= hi) for lo, hi in self._pusher_boxes(pusher)):
            return False
        return bool(self.client.getClosestPoints(pusher, frozen, WAKE_MARGIN))

    def wake_touched(self) -> None:
        """Call after every physics tick: wakes the frozen bodies a pusher has come near."""
        if not self._saved:
            return
        for pusher in list(self._pushers):
            for body in list(self._saved):
                if (pusher, body) in self._resting or not self._near(pusher, body):
                    continue
                mass, inertia = self._saved.pop(body)
                self.client.changeDynamics(body, -1, mass=mass, localInertiaDiagonal=inertia)
                self._pushers.add(body)
                self.woken.append(self._instance[body])


@contextmanager
def freezer(client: BulletClient, robot: int, bodies: Mapping[int, int]) -> Iterator[Freezer]:
    """A :class:`Freezer` whose objects are all thawed on exit, whatever happened."""
    f = Freezer(client, robot, bodies)
    try:
        yield f
    finally:
        f.thaw()
