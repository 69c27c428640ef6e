"""Pushes for objects no grasp can reach: where to press the closed gripper on the object's
top and which way to drag it, from one RGB-D view and the object's mask (no truth).

An object flush against the bin wall, in a corner or against a taller neighbour often has
no grasp: the fingers, and the 75 mm gripper base above them, cannot come down between it
and what it leans on. Dragging it a few centimetres into the open makes room. The robot
side (:mod:`robots.push`) presses the closed pads a few millimetres into the object's top
and drags; the pads' friction on the object (PyBullet multiplies 2.0 with the object's)
is four times the floor's (0.5), so the object follows.

Planning, all in the world frame [m]:

1. **Where it can go.** An occupancy grid of the bin floor (``cell``): the red bin's known
   walls, and every scene point of the crop that is not the object's and stands more than
   ``floor_band`` above the floor. Its distance transform is each cell's clearance. For
   ``n_directions`` directions and each of ``distances``, the object's footprint (its
   points' xy) is shifted; the drag is kept when the footprint stays clear of everything
   along the way (after its first ``free_after``) and its clearance at the end is the
   largest, less ``distance_cost`` per metre dragged. A drag whose end leaves less than
   ``min_gain`` more clearance than the start is not worth the motion.
2. **Where to press.** Points of the object's top (within ``cap_depth`` of its highest),
   nearest their centroid first, at ``n_yaws`` closing directions: the closed pads' lowest
   point goes ``press`` below the highest object point under them (never lower than
   ``floor_clearance`` above the floor); the pads must rest on the object over at least
   ``min_cover`` of their footprint; the closed gripper (the executor's URDF hulls,
   :class:`pipeline.grasping.gripper_model.GripperModel`) must come down clear of the
   walls and neighbours (fingers and body, swept over ``approach_distance``) and of the
   object itself but for the pads, and stay clear of the walls along the drag.

:func:`plan_pushes` returns up to ``max_pushes`` :class:`PushCandidate` (best first), or
none with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from pipeline.grasping.clouds import bin_wall_points, build_clouds
from pipeline.grasping.gripper_model import GripperModel
from robots.push import push_pose
from scenes.camera import Camera
from scenes.errors import FreeGraspError
from scenes.workcell import Bin, Workcell

__all__ = ["PushCandidate", "PushPlan", "PushPlannerConfig", "plan_pushes"]

WALL_BAND = 0.003
"""Scene points this close [m] to the red bin's inner walls are the walls (which the
clearance grid models exactly), never an object's own sides."""


@dataclass(frozen=True)
class PushCandidate:
    """A drag: the closed pads' lowest point from ``start`` to ``end`` (world [m], same
    height), the closing direction at ``yaw`` [rad] about world z, leant ``lean``;
    ``clearance_before`` / ``_after`` [m] the object's free space before and after (the
    grid's); ``why`` in words."""

    start: tuple[float, float, float]
    end: tuple[float, float, float]
    yaw: float
    clearance_before: float
    clearance_after: float
    why: str
    lean: float = 0.0
    """[rad] the gripper's top tipped towards the drag (``robots.push.push_pose``)."""

    @property
    def distance(self) -> float:
        """Length of the drag [m]."""
        return float(math.dist(self.start[:2], self.end[:2]))

    def to_json(self) -> dict[str, object]:
        return {"start": list(self.start), "end": list(self.end), "yaw": self.yaw,
                "lean": self.lean, "clearance_before": self.clearance_before,
                "clearance_after": self.clearance_after, "why": self.why}

    @classmethod
    def from_json(cls, d: dict[str, object]) -> PushCandidate:
        try:
            start = tuple(float(v) for v in d["start"])  # type: ignore[attr-defined]
            end = tuple(float(v) for v in d["end"])  # type: ignore[attr-defined]
            if len(start) != 3 or len(end) != 3:
                raise ValueError("start and end must be 3 numbers each")
            return cls(start, end, float(d["yaw"]),  # type: ignore[arg-type]
                       float(d.get("clearance_before", 0.0)),  # type: ignore[arg-type]
                       float(d.get("clearance_after", 0.0)),  # type: ignore[arg-type]
                       str(d.get("why", "")), float(d.get("lean", 0.0)))  # type: ignore[arg-type]
        except (KeyError, TypeError, ValueError) as err:
            raise FreeGraspError(f"not a push record ({err}): {d!r:.200}") from err


@dataclass(frozen=True)
class PushPlannerConfig:
    """Settings of :func:`plan_pushes` (see the module doc). Lengths [m]."""

    bin: Bin = field(default_factory=lambda: Workcell.default().red_bin)
    crop_margin: float = 0.12
    cell: float = 0.002
    floor_band: float = 0.006
    own_band: float = 0.006
    """Scene points beside the mask within this distance [m] of its footprint are taken for
    the object's own sides (a region often holds only its top): they move with it, not
    against it."""
    n_directions: int = 16
    distances: tuple[float, ...] = (0.04, 0.06, 0.08)
    free_after: float = 0.01
    min_path_clearance: float = 0.002
    distance_cost: float = 0.1
    min_gain: float = 0.015
    wanted_clearance: float = 0.05
    """Clearance beyond which more is not better (room for the fingers and the base)."""
    cap_depth: float = 0.006
    press: float = 0.004
    floor_clearance: float = 0.003
    min_cover: float = 0.3
    n_yaws: int = 8
    leans_deg: tuple[float, ...] = (0.0, 20.0, 35.0, 45.0)
    """Leans tried in turn at each press point. A push is not a grasp: the paper's 30
    degree limit on approaches is for grasps, and a small object in a corner needs 35-45
    degrees for the gripper's body to clear both walls."""
    max_press_points: int = 24
    approach_distance: float = 0.10
    collision_margin: float = 0.003
    max_pushes: int = 4

    def __post_init__(self) -> None:
        if self.cell <= 0 or self.press < 0 or not self.distances or min(self.distances) <= 0:
            raise FreeGraspError("PushPlannerConfig: cell and distances must be > 0, press "
                                 ">= 0")
        if self.n_directions < 1 or self.n_yaws < 1 or self.max_pushes < 1:
            raise FreeGraspError("PushPlannerConfig: n_directions, n_yaws and max_pushes "
                                 "must be >= 1")


@dataclass(frozen=True)
class PushPlan:
    """What :func:`plan_pushes` found: ``pushes`` best first, or none and ``reason``."""

    pushes: tuple[PushCandidate, ...]
    reason: str = ""


def plan_pushes(depth: np.ndarray, camera: Camera, mask: np.ndarray,
                config: PushPlannerConfig | None = None,
                gripper: GripperModel | None = None) -> PushPlan:
    """Drags that would bring the object under ``mask`` into the open (see the module doc)."""
    cfg = config or PushPlannerConfig()
    gripper = gripper or GripperModel()
    clouds = build_clouds(depth, camera, mask, cfg.crop_margin)
    if clouds is None or len(clouds.object_points) < 10:
        return PushPlan((), "the mask holds too few depth points to plan a push")
    obj = clouds.object_points
    b = cfg.bin
    floor = b.floor_z
    others = clouds.scene_points[~clouds.scene_near_mask]
    others = others[others[:, 2] > floor + cfg.floor_band]
    inner = np.array([b.inner_x, b.inner_y]) / 2 - WALL_BAND
    own = _beside(others[:, :2], obj[:, :2], cfg.own_band, cfg.cell) & \
        (np.abs(others[:, :2] - b.centre) < inner).all(axis=1)
    sides, others = others[own], others[~own]
    lo = np.minimum(obj.min(axis=0), clouds.scene_points.min(axis=0)) - 0.05
    hi = np.maximum(obj.max(axis=0), clouds.scene_points.max(axis=0)) + 0.05
    walls = bin_wall_points(b, lo, hi, 0.002)

    grid = _Clearance.build(b, others, cfg.cell)
    foot = np.unique(grid.index(obj[:, :2]), axis=0)
    before = grid.clearance(foot, np.zeros(2))
    drag = _best_drag(grid, foot, before, cfg)
    if drag is None:
        return PushPlan((), f"no drag of {', '.join(f'{d * 100:.0f}' for d in cfg.distances)} "
                            f"cm gives the object more room (clearance now {before * 1e3:.0f} mm)")
    shift, after = drag
    top = float(obj[:, 2].max())
    if top - floor < cfg.press + cfg.floor_clearance + 0.002:
        return PushPlan((), f"the object is {(top - floor) * 1e3:.0f} mm high: too flat to press on")
    pushes = _press_points(obj, sides, others, walls, shift, cfg, gripper)
    if not pushes:
        return PushPlan((), "the closed gripper cannot come down on the object's top clear of "
                            "the walls and its neighbours")
    d = math.hypot(*shift)
    direction = _compass(shift)
    why = (f"no grasp reaches it: drag it {d * 100:.0f} cm {direction} "
           f"(free space around it {before * 1e3:.0f} -> {after * 1e3:.0f} mm)")
    out = tuple(PushCandidate(tuple(map(float, s)), tuple(map(float, e)), float(y),
                              float(before), float(after), why, float(lean))
                for s, e, y, lean in pushes[:cfg.max_pushes])
    return PushPlan(out)


@dataclass(frozen=True)
class PushAttempt:
    """What :func:`first_accepted_push` did: ``made`` the push the world took (None if it
    refused every one), ``result`` the world's answer to it (or to the last refusal),
    ``refusals`` why each refused push was refused, in order."""

    made: PushCandidate | None
    result: Any
    refusals: tuple[str, ...]


def first_accepted_push(world: Any, pushes: Sequence[PushCandidate], expected: int | None,
                        tries: int | None = None, **kw: object) -> PushAttempt:
    """Hand ``pushes`` (best first, at most ``tries``) to ``world.push`` in turn until the
    world does not refuse one (``result.refused`` false). ``expected`` is the instance
    the world judges the push by; ``kw`` go to ``world.push`` (callbacks, stop event)."""
    refusals: list[str] = []
    result: Any = None
    for c in pushes[:tries]:
        result = world.push(c.start, c.end, c.yaw, c.lean, expected=expected, **kw)
        if not result.refused:
            return PushAttempt(c, result, tuple(refusals))
        refusals.append(str(result.reason))
    return PushAttempt(None, result, tuple(refusals))


def _compass(shift: np.ndarray) -> str:
    """The drag's direction in the world frame, as the console's top view shows it."""
    ang = math.degrees(math.atan2(shift[1], shift[0])) % 360
    names = ("along +x", "towards +x +y", "along +y", "towards -x +y", "along -x",
             "towards -x -y", "along -y", "towards +x -y")
    return names[int(((ang + 22.5) % 360) // 45)]


@dataclass(frozen=True)
class _Clearance:
    """Distance [m] from each cell of the bin floor to the nearest obstacle (walls and
    neighbours); cells outside the bin are obstacles."""

    x0: float
    y0: float
    cell: float
    dist: np.ndarray

    @classmethod
    def build(cls, b: Bin, others: np.ndarray, cell: float) -> _Clearance:
        x0, y0 = b.centre[0] - b.inner_x / 2, b.centre[1] - b.inner_y / 2
        n = (int(math.ceil(b.inner_x / cell)) + 2, int(math.ceil(b.inner_y / cell)) + 2)
        free = np.ones(n, np.uint8)
        free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = 0  # the walls
        if len(others):
            ij = np.floor((others[:, :2] - [x0 - cell, y0 - cell]) / cell).astype(int)
            ok = (ij >= 0).all(axis=1) & (ij[:, 0] < n[0]) & (ij[:, 1] < n[1])
            free[ij[ok, 0], ij[ok, 1]] = 0
        dist = cv2.distanceTransform(free, cv2.DIST_L2, 5).astype(float) * cell
        return cls(x0 - cell, y0 - cell, cell, dist)

    def index(self, xy: np.ndarray) -> np.ndarray:
        return np.floor((xy - [self.x0, self.y0]) / self.cell).astype(int)

    def clearance(self, foot: np.ndarray, shift: np.ndarray) -> float:
        """Smallest clearance [m] under the footprint cells ``foot`` moved by ``shift`` [m]
        (0 where it leaves the grid)."""
        ij = foot + np.round(np.asarray(shift) / self.cell).astype(int)
        n0, n1 = self.dist.shape
        if (ij < 0).any() or (ij[:, 0] >= n0).any() or (ij[:, 1] >= n1).any():
            return 0.0
        return float(self.dist[ij[:, 0], ij[:, 1]].min())


def _best_drag(grid: _Clearance, foot: np.ndarray, before: float,
               cfg: PushPlannerConfig) -> tuple[np.ndarray, float] | None:
    """The (shift (2,) [m], clearance after [m]) scoring best, or None."""
    best: tuple[float, np.ndarray, float] | None = None
    for k in range(cfg.n_directions):
        a = 2 * math.pi * k / cfg.n_directions
        u = np.array([math.cos(a), math.sin(a)])
        for d in sorted(cfg.distances):
            steps = np.arange(cfg.free_after, d + 1e-9, grid.cell * 2)
            if any(grid.clearance(foot, s * u) < cfg.min_path_clearance for s in steps):
                break  # blocked on the way: longer drags along u are too
            after = grid.clearance(foot, d * u)
            if after - before < cfg.min_gain:
                continue
            score = min(after, cfg.wanted_clearance) - cfg.distance_cost * d
            if best is None or score > best[0]:
                best = (score, d * u, after)
    return None if best is None else (best[1], best[2])


def _press_points(obj: np.ndarray, sides: np.ndarray, others: np.ndarray, walls: np.ndarray,
                  shift: np.ndarray, cfg: PushPlannerConfig, gripper: GripperModel
                  ) -> list[tuple[np.ndarray, np.ndarray, float, float]]:
    """(start, end, yaw, lean) of the press points that pass the checks, best first.
    ``sides``: scene points beside the mask taken for the object's own (only the pads may
    touch them, as the object's)."""
    top = float(obj[:, 2].max())
    cap = obj[obj[:, 2] >= top - cfg.cap_depth]
    centre = cap[:, :2].mean(axis=0)
    order = np.argsort(np.linalg.norm(cap[:, :2] - centre, axis=1))
    step = max(1, len(order) // cfg.max_press_points)
    picks = [centre] + [cap[i, :2] for i in order[::step][:cfg.max_press_points]]
    obstacles = np.concatenate([others, walls]) if len(walls) else others
    itself = np.concatenate([obj, sides])
    half_w = 0.5 * gripper.pad_width
    half_t = gripper.finger_thickness  # both closed pads, side by side
    out: list[tuple[np.ndarray, np.ndarray, float, float]] = []
    for xy in picks:
        found = None
        for lean in np.radians(cfg.leans_deg):
            for k in range(cfg.n_yaws):
                yaw = math.pi * k / cfg.n_yaws
                start = _press_start(obj, xy, yaw, half_t, half_w, cfg)
                if start is None:
                    continue
                T = push_pose(start, yaw, float(lean), shift)
                R, origin = T[:3, [2, 0, 1]], T[:3, 3]  # tcp axes -> grasp axes
                if _hits(gripper, obstacles, origin, R, cfg.approach_distance,
                         cfg.collision_margin):
                    continue
                # the object itself: only the pads may touch it
                _, behind, _ = gripper.parts((itself - origin) @ R, 0.0, 0.0,
                                             cfg.collision_margin)
                if behind.any():
                    continue
                moved = [np.r_[f * shift, 0.0] for f in (0.5, 1.0)]
                if any(_hits(gripper, walls, origin + m, R, 0.0, cfg.collision_margin)
                       for m in moved):
                    continue
                found = (start, start + np.r_[shift, 0.0], yaw, float(lean))
                break
            if found is not None:
                break
        if found is not None:
            out.append(found)
        if len(out) >= cfg.max_pushes:
            break
    return out


def _press_start(obj: np.ndarray, xy: np.ndarray, yaw: float, half_t: float, half_w: float,
                 cfg: PushPlannerConfig) -> np.ndarray | None:
    """Where the closed pads' lowest point goes when pressing at ``xy`` with the closing
    direction at ``yaw`` (``press`` below the highest object point under the pads), or
    None when the pads would rest on the object over less than ``min_cover``."""
    c, s = math.cos(yaw), math.sin(yaw)
    rel = obj[:, :2] - xy
    under = obj[(np.abs(rel @ [c, s]) < half_t) & (np.abs(rel @ [-s, c]) < half_w)]
    if len(under) == 0:
        return None
    z_tip = max(float(under[:, 2].max()) - cfg.press, cfg.bin.floor_z + cfg.floor_clearance)
    cover = _covered(under[under[:, 2] >= z_tip + 0.001], cfg.cell) / (4 * half_t * half_w)
    if cover < cfg.min_cover:
        return None
    return np.array([xy[0], xy[1], z_tip])


def _hits(gripper: GripperModel, pts: np.ndarray, origin: np.ndarray, R: np.ndarray,
          sweep: float, margin: float) -> bool:
    """Whether any of ``pts`` (world [m]) lies in the gripper's fingers or body at the
    grasp frame ``origin``, ``R`` (approach first). Points farther from the approach
    axis, at their height, than the gripper reaches sideways are skipped unchecked."""
    if len(pts) == 0:
        return False
    a = R[:, 0]
    slope = float(np.hypot(a[0], a[1]) / max(abs(a[2]), 1e-6))  # axis drift per metre up
    rise = max(0.0, float(pts[:, 2].max()) - float(origin[2]))
    reach = math.hypot(gripper.side_reach, gripper.binormal_reach) + rise * slope + margin
    near = pts[np.linalg.norm(pts[:, :2] - origin[:2], axis=1) < reach]
    if len(near) == 0:
        return False
    fingers, behind, _ = gripper.parts((near - origin) @ R, 0.0, sweep, margin)
    return bool((fingers | behind).any())


def _beside(xy: np.ndarray, footprint: np.ndarray, band: float, cell: float) -> np.ndarray:
    """Which of the points ``xy`` (N, 2) [m] lie within ``band`` [m] of the footprint
    points (M, 2), on a grid of ``cell`` [m] (none for a ``band`` <= 0)."""
    if len(xy) == 0 or len(footprint) == 0 or band <= 0:
        return np.zeros(len(xy), dtype=bool)
    lo = np.minimum(xy.min(axis=0), footprint.min(axis=0)) - band - cell
    ij = np.floor((footprint - lo) / cell).astype(int)
    grid = np.zeros(tuple(np.floor((np.maximum(xy.max(axis=0), footprint.max(axis=0)) + band
                                    + cell - lo) / cell).astype(int) + 1), np.uint8)
    grid[ij[:, 0], ij[:, 1]] = 1
    r = int(math.ceil(band / cell))
    grid = cv2.dilate(grid, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
    q = np.floor((xy - lo) / cell).astype(int)
    return grid[q[:, 0], q[:, 1]].astype(bool)


def _covered(points: np.ndarray, cell: float) -> float:
    """Area [m^2] of the floor-plane cells of size ``cell`` holding at least one point."""
    if len(points) == 0:
        return 0.0
    return float(len(np.unique(np.floor(points[:, :2] / cell).astype(int), axis=0))) * cell ** 2
