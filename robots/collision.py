"""Collision checks of arm configurations in a PyBullet world (closest points, AABB-pruned).

A :class:`CollisionChecker` teleports the arm joints of the robot (inside :meth:`probing`,
which puts everything back afterwards) and asks PyBullet ``getClosestPoints`` for every
pair whose axis-aligned boxes come within the margin: robot links against obstacle bodies
(table, bin boxes, objects), a few self-collision pairs (hand and forearm against base,
shoulder and upper arm), and an *attached* body (the held object, carried rigidly with the
tcp) against obstacles and the arm. Bodies can be *ignored* (entirely, or only for the finger
links: the object being grasped, for the final approach and the lift). The links fixed to the base never move and are not checked.

Distances [m]: a pair collides when its signed distance is below ``margin`` (negative =
penetration). A collision is reported as a :class:`Collision` naming the link and body.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robots.assets import ARM_JOINT_NAMES, TCP_LINK
from robots.gripper import FINGER_LINKS
from robots.timing import CycleClock
from scenes.bullet import BulletClient
from scenes.transforms import matrix_to_pybullet_pose, pybullet_pose_to_matrix

Array = NDArray[np.float64]

BASE_FIXED_LINKS = ("base_link", "base_link_inertia", "base")
"""Links rigidly fixed to the base (never checked)."""
HAND_LINKS = ("wrist_3_link", "robotiq_coupling", "gripper_base_link_inertia", *FINGER_LINKS)
"""Links that move with the tcp (the held object touches them; not checked against it)."""
_SELF_PAIRS: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = (
    (("wrist_2_link", *HAND_LINKS), ("base_link_inertia", "shoulder_link", "upper_arm_link")),
    (("forearm_link", "wrist_1_link"), ("base_link_inertia",)),
)


@dataclass(frozen=True)
class Collision:
    """Two things closer than the margin: descriptions ``a`` (robot side) and ``b``, and
    their signed distance [m] (negative = penetration)."""

    a: str
    b: str
    distance: float
    body: int | None = None
    """PyBullet body id of ``b`` (None for the robot itself)."""

    def __str__(self) -> str:
        return f"{self.a} hits {self.b} (distance {self.distance * 1e3:.1f} mm)"


class CollisionChecker:
    """Configuration checks for one robot in one PyBullet client.

    Args:
        client: the PyBullet client.
        robot: robot body id (combined UR5e + 2F-85).
        obstacles: body id -> description (e.g. ``"red_bin wall"``, ``"object 3 (mug)"``).
        margin: default clearance [m] below which a pair collides.
    """

    def __init__(self, client: BulletClient, robot: int, obstacles: Mapping[int, str],
                 margin: float = 0.0) -> None:
        self.client = client
        self.robot = robot
        self.margin = float(margin)
        self.obstacles: dict[int, str] = dict(obstacles)
        self.link_index: dict[str, int] = {}
        joint_index: dict[str, int] = {}
        for j in range(client.getNumJoints(robot)):
            info = client.getJointInfo(robot, j)
            joint_index[info[1].decode()] = j
            self.link_index[info[12].decode()] = j
        self.link_name = {v: k for k, v in self.link_index.items()}
        self.arm_joints = [joint_index[n] for n in ARM_JOINT_NAMES]
        self.tcp = self.link_index[TCP_LINK]
        self.moving_links = [j for j in range(client.getNumJoints(robot))
                             if client.getCollisionShapeData(robot, j)
                             and self.link_name[j] not in BASE_FIXED_LINKS]
        hand = {self.link_index[n] for n in HAND_LINKS if n in self.link_index}
        self.arm_links_for_attached = [j for j in self.moving_links if j not in hand]
        self.self_pairs = [(self.link_index[a], self.link_index[b])
                           for group_a, group_b in _SELF_PAIRS for a in group_a for b in group_b
                           if a in self.link_index and b in self.link_index]
        self.finger_links = {self.link_index[n] for n in FINGER_LINKS if n in self.link_index}
        self._aabb_links = sorted(set(self.moving_links) | {j for p in self.self_pairs for j in p})
        row = {j: k for k, j in enumerate(self._aabb_links)}  # a link's row in the AABB arrays
        self._moving_rows = np.array([row[j] for j in self.moving_links], dtype=np.int64)
        self._pair_rows = np.array([(row[a], row[b]) for a, b in self.self_pairs],
                                   dtype=np.int64).reshape(-1, 2)
        self.clock = CycleClock()
        self.ignored: set[int] = set()
        self.finger_ignored: set[int] = set()
        self.attached: tuple[int, Array, str] | None = None
        self._aabbs: dict[int, tuple[Array, Array]] = {}

    # ------------------------------------------------------------------ configuration

    def set_obstacles(self, obstacles: Mapping[int, str]) -> None:
        """Replace the obstacle bodies (e.g. after an object was removed)."""
        self.obstacles = dict(obstacles)

    def attach(self, body: int, T_tcp_body: ArrayLike, name: str) -> None:
        """Carry ``body`` rigidly at ``T_tcp_body`` (its PyBullet base frame in the tcp frame)."""
        self.attached = (body, np.asarray(T_tcp_body, dtype=float), name)

    def detach(self) -> None:
        self.attached = None

    @contextmanager
    def probing(self) -> Iterator[CollisionChecker]:
        """Within this block the checker may teleport the arm (and an attached body); on exit
        joint positions, velocities and the attached body's pose and velocity are restored.
        Obstacle boxes are cached for the block (obstacles must not move inside it)."""
        c = self.client
        saved = [c.getJointState(self.robot, j)[:2] for j in self.arm_joints]
        att = None
        if self.attached is not None:
            b = self.attached[0]
            att = (b, c.getBasePositionAndOrientation(b), c.getBaseVelocity(b))
        self._aabbs = {b: self._aabb(b, -1) for b in self.obstacles}
        try:
            yield self
        finally:
            for j, (q, v) in zip(self.arm_joints, saved):
                c.resetJointState(self.robot, j, q, v)
            if att is not None:
                b, (p, o), (v, w) = att
                c.resetBasePositionAndOrientation(b, p, o)
                c.resetBaseVelocity(b, v, w)
            self._aabbs = {}

    def _aabb(self, body: int, link: int) -> tuple[Array, Array]:
        lo, hi = self.client.getAABB(body, link)
        return np.asarray(lo), np.asarray(hi)

    def set_q(self, q: ArrayLike) -> None:
        """Teleport the arm to ``q`` [rad] (and the attached body with it). Use in :meth:`probing`."""
        c = self.client
        for j, v in zip(self.arm_joints, np.asarray(q, dtype=float)):
            c.resetJointState(self.robot, j, float(v), 0.0)
        if self.attached is not None:
            body, T_tcp_body, _ = self.attached
            s = c.getLinkState(self.robot, self.tcp, computeForwardKinematics=True)
            T = pybullet_pose_to_matrix(s[4], s[5]) @ T_tcp_body
            pos, quat = matrix_to_pybullet_pose(T)
            c.resetBasePositionAndOrientation(body, pos, quat)

    def tcp_pose(self) -> Array:
        """``T_world_tcp`` of the current (teleported) joint state."""
        s = self.client.getLinkState(self.robot, self.tcp, computeForwardKinematics=True)
        return pybullet_pose_to_matrix(s[4], s[5])

    # ------------------------------------------------------------------ queries

    def check(self, q: ArrayLike, margin: float | None = None) -> Collision | None:
        """First collision of configuration ``q`` (None if free). Use inside :meth:`probing`."""
        self.set_q(q)
        return self.check_current(margin)

    def check_current(self, margin: float | None = None) -> Collision | None:
        """First collision of the robot as it stands now."""
        t0 = time.perf_counter()
        try:
            return self._check_current(margin)
        finally:
            self.clock.checks += time.perf_counter() - t0
            self.clock.check_calls += 1

    def _check_current(self, margin: float | None) -> Collision | None:
        m = self.margin if margin is None else float(margin)
        c = self.client
        box = np.array([c.getAABB(self.robot, j) for j in self._aabb_links])  # (n, 2, 3)
        links = {j: (box[k, 0], box[k, 1]) for k, j in enumerate(self._aabb_links)}
        active = [(b, self._aabbs.get(b) or self._aabb(b, -1)) for b in self.obstacles
                  if b not in self.ignored and (self.attached is None or b != self.attached[0])]
        if active:
            # AABB pruning of every (moving link, obstacle) pair at once
            lo, hi = box[self._moving_rows, 0], box[self._moving_rows, 1]
            blo = np.array([a[1][0] for a in active])
            bhi = np.array([a[1][1] for a in active])
            near = ((lo[:, None, :] - m <= bhi[None]) & (blo[None] - m <= hi[:, None, :])).all(2)
            for li, bi in zip(*np.nonzero(near)):
                j, b = self.moving_links[li], active[bi][0]
                if b in self.finger_ignored and j in self.finger_links:
                    continue
                hit = _closest(c.getClosestPoints(self.robot, b, m, linkIndexA=j))
                if hit is not None:
                    return Collision(f"robot link {self.link_name[j]}", self.obstacles[b], hit, b)
        # the self pairs' AABBs at once; the overlapping ones in order, as the loop did
        pa, pb = box[self._pair_rows[:, 0]], box[self._pair_rows[:, 1]]
        close = ((pa[:, 0] - m <= pb[:, 1]) & (pb[:, 0] - m <= pa[:, 1])).all(axis=1)
        for k in np.flatnonzero(close):
            ja, jb = self.self_pairs[k]
            hit = _closest(c.getClosestPoints(self.robot, self.robot, m, linkIndexA=ja,
                                              linkIndexB=jb))
            if hit is not None:
                return Collision(f"robot link {self.link_name[ja]}",
                                 f"robot link {self.link_name[jb]}", hit)
        if self.attached is not None:
            body, _, name = self.attached
            lo, hi = self._aabb(body, -1)
            for b, (blo, bhi) in active:
                if _overlap(lo, hi, blo, bhi, m):
                    hit = _closest(c.getClosestPoints(body, b, m))
                    if hit is not None:
                        return Collision(f"held {name}", self.obstacles[b], hit, b)
            for j in self.arm_links_for_attached:
                llo, lhi = links[j]
                if _overlap(lo, hi, llo, lhi, m):
                    hit = _closest(c.getClosestPoints(body, self.robot, m, linkIndexB=j))
                    if hit is not None:
                        return Collision(f"held {name}", f"robot link {self.link_name[j]}", hit)
        return None

    def check_segment(self, qa: ArrayLike, qb: ArrayLike, step: float = 0.01,
                      margin: float | None = None) -> tuple[Array, Collision] | None:
        """First colliding configuration on the straight joint segment ``qa -> qb``, checked
        every ``step`` [rad] (largest joint change), ends included; None if free."""
        a, b = np.asarray(qa, dtype=float), np.asarray(qb, dtype=float)
        n = max(1, int(np.ceil(float(np.max(np.abs(b - a))) / step)))
        for s in np.linspace(0.0, 1.0, n + 1):
            q = a + s * (b - a)
            hit = self.check(q, margin)
            if hit is not None:
                return q, hit
        return None

    def check_path(self, path: Iterable[ArrayLike], step: float = 0.01,
                   margin: float | None = None) -> tuple[Array, Collision] | None:
        """First collision along a polyline of configurations; None if free."""
        pts: Sequence[Array] = [np.asarray(p, dtype=float) for p in path]
        if len(pts) == 1:
            hit = self.check(pts[0], margin)
            return None if hit is None else (pts[0], hit)
        for a, b in itertools.pairwise(pts):
            res = self.check_segment(a, b, step, margin)
            if res is not None:
                return res
        return None


def _overlap(alo: Array, ahi: Array, blo: Array, bhi: Array, m: float) -> bool:
    return bool(np.all(alo - m <= bhi) and np.all(blo - m <= ahi))


def _closest(points: Sequence[tuple] | None) -> float | None:
    """Smallest distance among PyBullet closest-point records, or None if there are none."""
    if not points:
        return None
    return float(min(p[8] for p in points))
