"""Objects at rest made static until something may move them.

In a full bin every physics tick solves the resting contacts of every object, and the
robot joins them all into one constraint island: while the fingers squeeze an object the
pinch never converges, so each substep runs all 300 solver iterations (see
``robots.world``) over the arm and the whole pile (20 objects: 35 ms per 1/240 s tick,
``freegrasp bench clutter``). Yet an object at rest that nothing touches does not move.

:class:`Freezer` gives such objects zero mass (PyBullet's static bodies) and wakes each one
(its mass and inertia back, at rest) as soon as something could move it:

- a *pusher* (the arm, an object kept dynamic, an object woken before) comes within
  :data:`WAKE_MARGIN` of it that was not that close when it was frozen: a few ticks
  before they touch, so nothing the pick reaches is an immovable wall;
- a pusher that was already touching it when it was frozen (its support, or an object
  leaning on it) has moved by more than :data:`WAKE_SHIFT` since: the finger squeezes the
  target, the target pushes its neighbour, the lifted object lets go of what leaned on it.

Objects still moving when they would be frozen stay dynamic (and are pushers). Frozen
objects are at rest, so while they stay frozen static changes nothing for them.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager

import numpy as np
from numpy.typing import NDArray

from scenes.bullet import BulletClient

Array = NDArray[np.float64]

MOVING_SPEED = 0.01
"""Speed [m/s] above which an object counts as moving (it is not frozen)."""
MOVING_SPIN = 0.2
"""Angular speed [rad/s] above which an object counts as moving."""
WAKE_MARGIN = 0.01
"""Distance [m] at which a frozen object is woken by a pusher that was not that close
before: a few ticks before contact at the arm's speeds (1.5 m/s covers 6 mm per tick)."""
WAKE_SHIFT = 0.001
"""Displacement [m] of a pusher, since it began touching a frozen object, that wakes that
object: a point of the pusher's bounding box has moved this far (translation, plus
rotation times the box's half diagonal)."""
REFREEZE_TICKS = 24
"""Ticks (0.1 s) between looks for woken objects that have come to rest again."""


class Freezer:
    """Freezes and wakes the objects of one world (``bodies``: instance -> PyBullet body).

    Call :meth:`freeze` to make the objects at rest static, :meth:`wake_touched` after
    every physics tick, :meth:`thaw` to make everything dynamic again. Every
    :data:`REFREEZE_TICKS` ticks, objects woken before that are at rest again, away from
    the arm and from anything moving, are frozen again.
    """

    def __init__(self, client: BulletClient, robot: int, bodies: Mapping[int, int]) -> None:
        self.client = client
        self.robot = robot
        self.bodies = dict(bodies)
        self._instance = {b: i for i, b in bodies.items()}
        self._links = list(range(-1, client.getNumJoints(robot)))
        self._saved: dict[int, tuple[float, list[float]]] = {}  # frozen body -> mass, inertia
        self._pushers: set[int] = set()
        self._keep: set[int] = set()  # bodies never frozen until the next freeze()
        self._radius: dict[int, float] = {}  # half the diagonal of a body's box [m]
        self._resting: dict[tuple[int, int], tuple[Array, Array]] = {}  # (pusher, frozen) ->
        # the pusher's pose when they were found close
        self._frozen_ids: list[int] = []
        self._frozen_lo = np.zeros((0, 3))
        self._frozen_hi = np.zeros((0, 3))
        self._ticks = 0
        self.woken: list[int] = []  # instances woken, in order
        self.refrozen: list[int] = []  # instances frozen again after waking, in order

    @property
    def frozen(self) -> set[int]:
        """Instance ids static now."""
        return {self._instance[b] for b in self._saved}

    def freeze(self, keep: set[int] = frozenset()) -> None:  # type: ignore[assignment]
        """Make every object at rest that is not in ``keep`` (instance ids) static; the arm,
        ``keep``, the objects still moving and what they wake may push them awake. Objects
        woken before and at rest now are frozen again."""
        self._keep = {self.bodies[i] for i in keep if i in self.bodies}
        self._pushers = {self.robot}
        for b in self.bodies.values():
            if b in self._saved:
                continue
            if b in self._keep or self._moving(b):
                self._pushers.add(b)
            else:
                self._make_static(b)
        self._refresh_frozen()
        self._resting = {}
        for p in self._pushers - {self.robot}:
            self._note_resting(p)

    def thaw(self) -> None:
        """Every object dynamic again, at its pose, at rest."""
        for body in list(self._saved):
            self._restore(body)
        self._pushers = set()
        self._keep = set()
        self._resting = {}
        self._refresh_frozen()

    def wake_touched(self) -> None:
        """Call after every physics tick: wakes the frozen bodies a pusher may move now."""
        self._ticks += 1
        if self._ticks % REFREEZE_TICKS == 0:
            self._refreeze_resting()
        for pusher in list(self._pushers):
            if not self._saved:
                return
            near = self._near_frozen(pusher)
            wake = [b for b in near if self._may_move(pusher, b)]
            for body in wake:
                self._restore(body)
                self.woken.append(self._instance[body])
            if wake:
                self._refresh_frozen()
            for body in wake:  # what it rests against wakes when it moves
                self._pushers.add(body)
                self._note_resting(body)

    # ------------------------------------------------------------------ helpers

    def _may_move(self, pusher: int, frozen: int) -> bool:
        """Whether ``pusher``, within the margin of ``frozen``, may push it now: it came
        close only now, or it has shifted since they were found close."""
        ref = self._resting.get((pusher, frozen))
        return ref is None or self._shift(pusher, *ref) > WAKE_SHIFT

    def _note_resting(self, pusher: int) -> None:
        pose = self._pose(pusher)
        for f in self._near_frozen(pusher):
            self._resting[(pusher, f)] = pose

    def _refreeze_resting(self) -> None:
        """Freeze again the woken objects at rest that neither the arm nor anything moving
        is near."""
        moving = {self.robot} | {b for b in self._pushers - {self.robot} if self._moving(b)}
        calm = [b for b in self._pushers - moving - self._keep
                if not any(self._close(m, b) for m in moving)]
        for b in calm:
            self._make_static(b)
            self._pushers.discard(b)
            self.refrozen.append(self._instance[b])
        if calm:
            self._refresh_frozen()
            for b in calm:
                for p in self._pushers - {self.robot}:
                    if self._close(p, b):
                        self._resting[(p, b)] = self._pose(p)

    def _moving(self, body: int) -> bool:
        v, w = self.client.getBaseVelocity(body)
        return float(np.linalg.norm(v)) > MOVING_SPEED or float(np.linalg.norm(w)) > MOVING_SPIN

    def _make_static(self, body: int) -> None:
        info = self.client.getDynamicsInfo(body, -1)
        self._saved[body] = (float(info[0]), list(info[2]))
        self.client.changeDynamics(body, -1, mass=0.0)
        self.client.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def _restore(self, body: int) -> None:
        mass, inertia = self._saved.pop(body)
        self.client.changeDynamics(body, -1, mass=mass, localInertiaDiagonal=inertia)

    def _pose(self, body: int) -> tuple[Array, Array]:
        p, q = self.client.getBasePositionAndOrientation(body)
        return np.asarray(p), np.asarray(q)

    def _shift(self, pusher: int, p0: Array, q0: Array) -> float:
        """How far [m] a point of ``pusher``'s box moved from pose (p0, q0)."""
        if pusher not in self._radius:
            lo, hi = self.client.getAABB(pusher, -1)
            self._radius[pusher] = 0.5 * float(np.linalg.norm(np.subtract(hi, lo)))
        p, q = self._pose(pusher)
        angle = 2.0 * float(np.arccos(min(1.0, abs(float(np.dot(q0, q))))))
        return float(np.linalg.norm(p - p0)) + angle * self._radius[pusher]

    def _refresh_frozen(self) -> None:
        self._frozen_ids = list(self._saved)
        boxes = [self.client.getAABB(b, -1) for b in self._frozen_ids]
        self._frozen_lo = np.array([lo for lo, _ in boxes]).reshape(-1, 3) - WAKE_MARGIN
        self._frozen_hi = np.array([hi for _, hi in boxes]).reshape(-1, 3) + WAKE_MARGIN

    def _boxes(self, body: int) -> Array:
        """(L, 2, 3) bounding boxes of ``body``'s links (the arm: every link)."""
        links = self._links if body == self.robot else [-1]
        return np.array([self.client.getAABB(body, j) for j in links])

    def _close(self, a: int, b: int) -> bool:
        """Whether bodies ``a`` and ``b`` are within :data:`WAKE_MARGIN`."""
        ba, bb = self._boxes(a), self._boxes(b)
        lo_a, hi_a = ba[:, None, 0] - WAKE_MARGIN, ba[:, None, 1] + WAKE_MARGIN
        if not np.all((lo_a <= bb[None, :, 1]) & (bb[None, :, 0] <= hi_a), axis=2).any():
            return False
        return bool(self.client.getClosestPoints(a, b, WAKE_MARGIN))

    def _near_frozen(self, pusher: int) -> list[int]:
        """The frozen bodies within :data:`WAKE_MARGIN` of ``pusher``: bounding boxes
        first, then PyBullet's closest points."""
        if not self._frozen_ids:
            return []
        boxes = self._boxes(pusher)
        lo, hi = boxes[:, 0, None, :], boxes[:, 1, None, :]
        overlap = np.all((lo <= self._frozen_hi) & (self._frozen_lo <= hi), axis=2).any(axis=0)
        return [b for b, hit in zip(self._frozen_ids, overlap)
                if hit and self.client.getClosestPoints(pusher, b, WAKE_MARGIN)]


@contextmanager
def freezer(client: BulletClient, robot: int, bodies: Mapping[int, int]) -> Iterator[Freezer]:
    """A :class:`Freezer` whose objects are all thawed on exit, whatever happened."""
    f = Freezer(client, robot, bodies)
    try:
        yield f
    finally:
        f.thaw()
