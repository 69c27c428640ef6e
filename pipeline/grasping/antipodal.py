"""``antipodal`` grasp estimator: parallel-jaw grasps on a masked single-view point cloud.

Two generators feed one filter chain:

1. **Top-down slabs** (approach = world -z). A camera above the bin sees an object's top,
   not its underside, so two-contact search alone finds little. For ``n_angles`` closing
   directions, starting at the minor principal axis of the object's top-view footprint,
   the object points are cut into slabs one pad wide (``pad_width``) across the closing
   direction, stepped ``row_stride`` cells apart. A slab gives the object's extent along
   the closing axis (the contacts), its top height, how much of the pad it fills, and the
   slope of both contact edges. The fingers open to extent + 2 ``clearance`` (at most the
   stroke) and descend beside the object as far as the scene allows: the highest surface
   under the footprint of each zone of the opened gripper (pads, knuckles, base: the
   URDF's bodies, :mod:`pipeline.grasping.gripper_envelope`) sets the lowest TCP height
   (``tip_clearance`` above it), the grasp goes at most ``max_insertion`` below the
   object's top, and at least ``min_insertion``. A slab whose straight descent is blocked
   (an object against the bin wall, a taller neighbour) is tried again leaning about its
   closing axis (``tilts_deg``, within the paper's 30 degrees) at a few depths
   (``tilt_insertions``): the gripper's body then clears what blocked it.
2. **Antipodal pairs** (any approach within ``max_approach_deg`` of vertical). On a
   voxel-downsampled object cloud with open3d normals (oriented towards the camera, so
   outward), ``n_samples`` seed points are paired with the nearest point such that both
   normals lie within the friction cone of the line joining them (only points whose
   normal can do so for a closing axis within ``max_approach_deg`` of horizontal take
   part: a top face never does). The approach is world -z projected perpendicular to the
   closing axis; the TCP goes to the contact midpoint (and ``pair_lifts`` along the
   approach around it, to dodge collisions).

Poses follow ``pipeline.records`` (graspnetAPI axes) with the origin at the executor's
TCP, the pad centres: ``GraspCandidate.T_world_tcp`` is the checked pose. ``depth`` is the
TCP-to-fingertip distance at the object's width (:meth:`GripperModel.tip_offset`),
``height`` the pad width, ``object_id`` the mask's mark id (-1 if none).

**Score** (each factor in [0, 1], the product ranks candidates):

* friction cone: a contact whose surface normal makes angle phi with the closing axis
  holds if tan(phi) <= mu (Coulomb); factor ``(1 - tan(phi_1)/mu)(1 - tan(phi_2)/mu)``,
  zero outside either cone. For slabs, tan(phi) of each contact is the least-squares slope
  of that edge of the slab (the outline of the object's top view) along the pad: a face
  square to the closing axis has slope 0, a convex outline (a cylinder, a sphere)
  touched at its extreme point has symmetric rows, hence slope 0 too; a slanted face, or a
  round object gripped off its centre line, tilts the edge and loses the factor.
* pad cover (slabs): the fraction of the pad's width over the object.
* width margin: ``clip((stroke - 2 min_clearance - extent) / width_margin, 0, 1)``: an
  object close to the stroke leaves no room for error.
* insertion: ``clip(insertion / good_insertion, 0, 1)``, how far the fingertips reach past
  the object's top (slabs) or past the contact line (pairs): the pad's contact length.
* gravity torque: ``exp(-r^2 / 2 com_sigma^2)``, r the horizontal distance from the
  centroid of the object points to the closing line (the lever arm of the object's weight
  about the axis the object would swing around).
* principal axes: ``1 - e sin^2(delta)``, e = 1 - lambda_min/lambda_max the elongation of
  the footprint and delta the angle of the closing axis from its minor axis: across a
  long object, not along it (no effect on round objects).
* pairs are multiplied by ``pair_confidence``: their contacts are single points, one of
  them often seen at a grazing angle.

**Filters**, in order: a positive score; the paper's approach within ``max_approach_deg``
of straight down and grasp centre projecting inside the mask; then, on the
``max_checked`` best, the collision check of :class:`GripperModel` (the executor's
collision meshes at the commanded opening) against the cropped scene cloud (voxel
``voxel_size``) and points on the red bin's known inner walls, its volumes grown by
``collision_margin``: no point in the fingers, linkage or approach sweep, no point outside the mask (dilated by
``mask_dilate_px``) between the fingers, at least ``min_inner_points`` target points between them. Survivors are
deduplicated (``nms_distance``, ``nms_angle_deg``) and the best ``max_grasps`` returned,
highest score first. Deterministic for a given ``seed``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from scipy.ndimage import correlate1d, maximum_filter1d, minimum_filter1d

from pipeline.grasping.clouds import (
    HeightMap,
    bin_wall_points,
    build_clouds,
    collision_points,
    voxel_representatives,
)
from pipeline.grasping.funnel import OBSTACLES, FunnelBuilder, GraspFunnel
from pipeline.grasping.gripper_envelope import gripper_envelope
from pipeline.grasping.gripper_model import PAD_LENGTH, GripperModel
from pipeline.records import GraspCandidate, Mask
from scenes.camera import Camera
from scenes.errors import FreeGraspError
from scenes.views import Observation
from scenes.workcell import Bin, Workcell

DOWN = np.array([0.0, 0.0, -1.0])
REFUSED_SHOWN = 3
"""How many of the best candidates the collision check refused a plan keeps to show."""
GENERATORS = ("slabs", "pairs")
DESCENT_ZONES = (0.0, PAD_LENGTH, 0.08, 0.16)
"""Zones of the gripper [m behind the fingertips] whose footprints set how low a top-down
grasp may go: the pads, the knuckles and outer fingers, the base."""
DESCENT_SPACING = (1, 2, 2)
"""Footprint sample spacing of each zone, in height-map cells."""
PAD_THICKNESS = 0.0064
"""Thickness [m] of a 2F-85 pad across the closing plane (the URDF's pad box)."""


@dataclass(frozen=True)
class AntipodalConfig:
    """Knobs of :class:`AntipodalGrasper`; lengths [m], angles [deg]."""

    gripper: GripperModel = field(default_factory=GripperModel)
    generators: tuple[str, ...] = ("slabs", "pairs")  # candidate sources, see the module doc
    friction: float = 0.5  # Coulomb mu of the friction cone
    max_approach_deg: float = 30.0  # approach within this of straight down (paper)
    clearance: float = 0.01  # opening beyond the object, per side
    min_clearance: float = 0.004  # at least this per side, else no grasp
    max_object_points: int = 20000  # the paper samples 20000 points
    min_object_points: int = 30
    crop_margin: float = 0.08  # scene crop around the mask's box
    scene_spacing: float = 0.002  # pixel stride of the scene crop, in metres at the object
    mask_dilate_px: int = 1  # points this near the mask [px] may be the target's
    # top-down slabs
    n_angles: int = 12
    cell: float = 0.002  # slab row and height-map cell
    row_stride: int = 2
    min_pad_cover: float = 0.4
    tip_clearance: float = 0.003  # fingertips above the highest surface under them
    max_insertion: float = 0.03
    min_insertion: float = 0.006
    good_insertion: float = 0.02
    # slabs leaning away from what blocks their straight descent
    tilts_deg: tuple[float, ...] = (15.0, 25.0)
    tilt_insertions: tuple[float, ...] = (0.03, 0.022, 0.014, 0.006)
    max_tilted: int = 128
    # antipodal pairs
    n_samples: int = 128
    normal_voxel: float = 0.003
    normal_radius: float = 0.008
    max_pair_targets: int = 1024
    min_pair_width: float = 0.004
    pair_lifts: tuple[float, ...] = (0.0, 0.006, -0.008)  # TCP offsets back along the approach
    pair_confidence: float = 0.75
    # scoring
    width_margin: float = 0.01
    com_sigma: float = 0.03
    # collision check
    voxel_size: float = 0.004
    approach_distance: float = 0.05  # paper
    collision_margin: float = 0.002
    max_collision_points: int = 0
    min_inner_points: int = 3
    max_checked: int = 384
    # output
    nms_distance: float = 0.01
    nms_angle_deg: float = 15.0
    max_grasps: int = 32
    seed: int = 0
    # where the cell's red bin stands, to say which obstacle refused a grasp
    bin: Bin = field(default_factory=lambda: Workcell.default().red_bin)
    wall_band: float = 0.004  # points this near the inner wall faces, or beyond, are wall
    floor_band: float = 0.004  # points this near the bin floor are floor

    def __post_init__(self) -> None:
        g = self.gripper
        problems = []
        if self.friction <= 0:
            problems.append(f"friction must be > 0, got {self.friction}")
        if not 0 < self.max_approach_deg <= 90:
            problems.append(f"max_approach_deg must be in (0, 90], got {self.max_approach_deg}")
        if not 0 <= self.min_clearance <= self.clearance:
            problems.append("need 0 <= min_clearance <= clearance")
        if 2 * self.min_clearance >= g.stroke:
            problems.append("2 min_clearance must be below the stroke")
        if self.max_insertion >= g.finger_length:
            problems.append("max_insertion must be below the finger length")
        if not 0 < self.min_insertion <= self.max_insertion:
            problems.append("need 0 < min_insertion <= max_insertion")
        for name in ("cell", "normal_voxel", "normal_radius", "voxel_size",
                     "good_insertion", "width_margin", "com_sigma"):
            if getattr(self, name) <= 0:
                problems.append(f"{name} must be > 0")
        for name in ("n_angles", "row_stride", "max_object_points", "max_checked", "max_grasps"):
            if getattr(self, name) < 1:
                problems.append(f"{name} must be >= 1")
        unknown = sorted(set(self.generators) - set(GENERATORS))
        if unknown or not self.generators:
            problems.append(f"generators must be a non-empty subset of {GENERATORS}, got "
                            f"{self.generators}")
        if problems:
            raise FreeGraspError("invalid AntipodalConfig: " + "; ".join(problems))


@dataclass(frozen=True)
class GraspPlan:
    """What :func:`plan_grasps` found: ``grasps`` best first, seconds per stage, counts,
    and the ``funnel`` that says what removed the other candidates."""

    grasps: tuple[GraspCandidate, ...]
    timings: dict[str, float]
    counts: dict[str, int]
    funnel: GraspFunnel = field(default_factory=GraspFunnel)
    refused: tuple[GraspCandidate, ...] = ()
    """The best few candidates the collision check refused (for the operator, in grey)."""


class AntipodalGrasper:
    """The ``antipodal`` GraspEstimator (see the module docstring).

    ``AntipodalGrasper(config)``, or keyword overrides of the default config
    (``AntipodalGrasper(n_samples=128)``), as ``pipeline.backends`` passes them.
    ``last_plan`` keeps the latest :class:`GraspPlan` (stage timings, counts)."""

    name = "antipodal"

    def __init__(self, config: AntipodalConfig | None = None, **overrides: Any) -> None:
        config = config or AntipodalConfig()
        valid = {f.name for f in fields(AntipodalConfig)}
        unknown = sorted(set(overrides) - valid)
        if unknown:
            raise FreeGraspError(f"unknown AntipodalConfig options {unknown}; valid: "
                                 f"{', '.join(sorted(valid))}")
        self.config = replace(config, **overrides) if overrides else config
        self.last_plan: GraspPlan | None = None

    def __repr__(self) -> str:
        return f"AntipodalGrasper({self.config!r})"

    @property
    def last_refused(self) -> tuple[GraspCandidate, ...]:
        """The best candidates the collision check refused in the latest estimate."""
        return self.last_plan.refused if self.last_plan is not None else ()

    @property
    def last_funnel(self) -> GraspFunnel | None:
        """What removed the candidates of the latest estimate (None before the first)."""
        return self.last_plan.funnel if self.last_plan is not None else None

    def estimate(self, obs: Observation, mask: Mask) -> list[GraspCandidate]:
        """Grasps on the object under ``mask``, best first (possibly none)."""
        object_id = -1 if mask.mark_id is None else int(mask.mark_id)
        self.last_plan = plan_grasps(obs.depth, obs.camera, mask.mask, self.config, object_id)
        return list(self.last_plan.grasps)


# ----------------------------------------------------------------------------- candidates


@dataclass(frozen=True)
class Candidates:
    """N grasps as arrays: TCP ``origin`` (N, 3), ``R`` (N, 3, 3) columns approach,
    closing, binormal; ``width`` opening, ``depth`` tip beyond the TCP, ``score``;
    ``centre`` (N, 3) the point between the pads where they close on the object (world
    [m]; what the paper's in-mask filter tests: the TCP can lie centimetres above the
    object and, seen from an oblique ray, beside its mask)."""

    origin: np.ndarray
    R: np.ndarray
    width: np.ndarray
    depth: np.ndarray
    score: np.ndarray
    centre: np.ndarray

    @classmethod
    def empty(cls) -> Candidates:
        z = np.zeros(0)
        return cls(np.zeros((0, 3)), np.zeros((0, 3, 3)), z, z, z, np.zeros((0, 3)))

    def __len__(self) -> int:
        return len(self.score)

    def take(self, idx: np.ndarray) -> Candidates:
        return Candidates(self.origin[idx], self.R[idx], self.width[idx], self.depth[idx],
                          self.score[idx], self.centre[idx])

    @staticmethod
    def concat(parts: list[Candidates]) -> Candidates:
        return Candidates(*(np.concatenate([getattr(p, f.name) for p in parts])
                             for f in fields(Candidates)))

    def grasps(self, camera: Camera, pad_width: float,
               object_id: int = -1) -> tuple[GraspCandidate, ...]:
        """The candidates as :class:`GraspCandidate` records, in world and ``camera``
        frames, in their order."""
        out = []
        for k in range(len(self)):
            T = np.eye(4)
            T[:3, :3] = self.R[k]
            T[:3, 3] = self.origin[k]
            out.append(GraspCandidate(T, camera.T_cam_world @ T, float(self.width[k]),
                                      float(self.depth[k]), float(self.score[k]),
                                      float(pad_width), int(object_id)))
        return tuple(out)


class StageClock:
    """Wall seconds [s] per stage of a grasp plan: :meth:`lap` closes the stage since the
    previous lap, :meth:`finish` adds the total."""

    def __init__(self) -> None:
        self.times: dict[str, float] = {}
        self._start = self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.times[name] = now - self._t
        self._t = now

    def finish(self) -> dict[str, float]:
        self.times["total"] = time.perf_counter() - self._start
        return self.times


@dataclass(frozen=True)
class _Footprint:
    """The object's top-view frame: ``centroid`` xy, ``theta0`` angle of the minor
    principal axis, ``elongation`` 1 - lambda_min / lambda_max."""

    centroid: np.ndarray
    theta0: float
    elongation: float

    @classmethod
    def of(cls, points: np.ndarray) -> _Footprint:
        xy = points[:, :2]
        c = xy.mean(axis=0)
        d = xy - c
        evals, evecs = np.linalg.eigh(d.T @ d / max(len(d), 1))
        minor = evecs[:, 0]
        e = 0.0 if evals[1] <= 1e-12 else float(1.0 - max(evals[0], 0.0) / evals[1])
        return cls(c, float(np.arctan2(minor[1], minor[0])), e)

    def axis_factor(self, closing_xy: np.ndarray) -> np.ndarray:
        """``1 - e sin^2(delta)`` for unit closing directions (N, 2) in the plane."""
        major = np.array([-np.sin(self.theta0), np.cos(self.theta0)])
        return 1.0 - self.elongation * (closing_xy @ major) ** 2


def _common_factors(cfg: AntipodalConfig, fp: _Footprint, extent: np.ndarray,
                    line_point_xy: np.ndarray, closing_xy: np.ndarray) -> np.ndarray:
    """Width margin x gravity torque x principal-axis factors (N,)."""
    g = cfg.gripper
    m_w = np.clip((g.stroke - 2 * cfg.min_clearance - extent) / cfg.width_margin, 0.0, 1.0)
    rel = fp.centroid - line_point_xy
    lever = np.abs(closing_xy[:, 0] * rel[:, 1] - closing_xy[:, 1] * rel[:, 0])
    m_c = np.exp(-0.5 * (lever / cfg.com_sigma) ** 2)
    return m_w * m_c * fp.axis_factor(closing_xy)


def _topdown_rotations(closing_xy: np.ndarray) -> np.ndarray:
    """(N, 3, 3) frames with approach -z and horizontal closing axes (N, 2)."""
    n = len(closing_xy)
    R = np.zeros((n, 3, 3))
    R[:, 2, 0] = -1.0
    R[:, 0, 1], R[:, 1, 1] = closing_xy[:, 0], closing_xy[:, 1]
    R[:, 0, 2], R[:, 1, 2] = closing_xy[:, 1], -closing_xy[:, 0]  # approach x closing
    return R


def _slab_candidates(obj: np.ndarray, fp: _Footprint, hmap: HeightMap, cfg: AntipodalConfig,
                     pixel: float, funnel: FunnelBuilder | None = None,
                     wall_map: HeightMap | None = None,
                     others_map: HeightMap | None = None) -> Candidates:
    """Top-down grasps from slabs of the object cloud (see the module docstring); what
    each internal test removes goes to ``funnel``; ``others_map`` (the scene without the
    target; default ``hmap``) is what the pads, closed on the object, must stay above; a
    blocked descent is blamed on the bin
    wall when ``wall_map`` (the wall's heights alone) blocks it too."""
    funnel = funnel or FunnelBuilder()
    g, r = cfg.gripper, cfg.cell
    K = cfg.n_angles
    theta = fp.theta0 + np.arange(K) * np.pi / K
    C = np.stack([np.cos(theta), np.sin(theta)], axis=1)  # closing directions
    B = np.stack([-np.sin(theta), np.cos(theta)], axis=1)  # along the pad, in the plane
    d = obj[:, :2] - fp.centroid
    S, T = np.einsum("nk,jk->nj", d, C), np.einsum("nk,jk->nj", d, B)  # (n, K)
    tmin = T.min(axis=0)
    rows = ((T - tmin) / r).astype(np.int64)
    nr = int(rows.max()) + 1
    flat = (rows + np.arange(K) * nr).ravel()
    smin = np.full(K * nr, np.inf)
    smax = np.full(K * nr, -np.inf)
    zmax = np.full(K * nr, -np.inf)
    np.minimum.at(smin, flat, S.ravel())
    np.maximum.at(smax, flat, S.ravel())
    np.maximum.at(zmax, flat, np.repeat(obj[:, 2], K))
    smin, smax, zmax = (a.reshape(K, nr) for a in (smin, smax, zmax))
    occ = np.isfinite(smin)

    nw = max(3, int(round(g.pad_width / r)) | 1)  # rows under one pad (odd)
    offs = (np.arange(nw) - nw // 2) * r
    ones = np.ones(nw)
    smin_w = minimum_filter1d(smin, nw, axis=1, mode="constant", cval=np.inf)
    smax_w = maximum_filter1d(smax, nw, axis=1, mode="constant", cval=-np.inf)
    ztop = maximum_filter1d(zmax, nw, axis=1, mode="constant", cval=-np.inf)
    w = occ.astype(float)
    cnt = correlate1d(w, ones, axis=1, mode="constant")
    sx = correlate1d(w, offs, axis=1, mode="constant")
    sxx = correlate1d(w, offs**2, axis=1, mode="constant")
    den = cnt * sxx - sx**2

    def edge_slope(edge: np.ndarray) -> np.ndarray:
        y = np.where(occ, edge, 0.0)
        sy = correlate1d(y, ones, axis=1, mode="constant")
        sxy = correlate1d(y, offs, axis=1, mode="constant")
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(den > 1e-12, (cnt * sxy - sx * sy) / np.where(den > 1e-12, den, 1.0),
                            np.inf)

    cover = cnt / nw
    rows = occ.copy()
    rows[:, (np.arange(nr) % cfg.row_stride) != 0] = False
    keep = rows & (cover >= cfg.min_pad_cover)
    kk, ii = np.nonzero(keep)
    funnel.made("slabs", int(rows.sum()))
    funnel.drop("pads cover too little of the object", int(rows.sum()) - len(kk))
    if len(kk) == 0:
        return Candidates.empty()
    s0 = smin_w[kk, ii] - 0.5 * pixel  # sampled points lie up to half a pixel inside
    s1 = smax_w[kk, ii] + 0.5 * pixel
    extent = s1 - s0
    mu = cfg.friction
    f = (np.clip(1.0 - np.abs(edge_slope(smin)[kk, ii]) / mu, 0.0, 1.0)
         * np.clip(1.0 - np.abs(edge_slope(smax)[kk, ii]) / mu, 0.0, 1.0))
    tc = tmin[kk] + (ii + 0.5) * r
    Ck, Bk = C[kk], B[kk]
    mid_xy = fp.centroid + 0.5 * (s0 + s1)[:, None] * Ck + tc[:, None] * Bk
    score = f * cover[kk, ii] * _common_factors(cfg, fp, extent, mid_xy, Ck)
    wide = extent + 2 * cfg.min_clearance > g.stroke
    score[wide] = 0.0
    ok = score > 0
    funnel.drop("wider than the gripper's stroke", int(wide.sum()))
    funnel.drop("contact faces outside the friction cone", int(((f <= 0) & ~wide).sum()))
    funnel.drop("scored zero", int((~ok & ~wide & (f > 0)).sum()))
    if not ok.any():
        return Candidates.empty()
    s0, s1, extent, tc, Ck, Bk, mid_xy, score = (a[ok] for a in (s0, s1, extent, tc, Ck, Bk,
                                                                 mid_xy, score))
    zt = ztop[kk, ii][ok]
    width = np.minimum(extent + 2 * cfg.clearance, g.stroke)

    # how low the TCP may go: every zone of the opened gripper (the pads, then the
    # knuckles, then the base; the URDF's bodies) above what lies under it, on the whole
    # scene and on the wall alone
    env = gripper_envelope()
    y_lo, y_hi, z_half, front = (a[env.opening_index(width)]
                                 for a in env.zones(DESCENT_ZONES))
    mid_s = 0.5 * (s0 + s1)
    maps = (hmap,) if wall_map is None else (hmap, wall_map)
    tcp_min = np.full((len(maps), len(score)), -np.inf)
    for j, spacing in enumerate(DESCENT_SPACING):
        lo_j, hi_j, zh_j = y_lo[:, j], y_hi[:, j], z_half[:, j]
        has = lo_j <= hi_j
        if not has.any():
            continue
        n_s = int(np.ceil(np.max(np.where(has, hi_j - lo_j, 0.0)) / (spacing * r))) + 1
        n_t = int(np.ceil(2 * np.max(zh_j) / (spacing * r))) + 1
        us, ut = np.meshgrid(np.linspace(0.0, 1.0, n_s), np.linspace(-1.0, 1.0, n_t),
                             indexing="ij")
        us, ut = us.ravel(), ut.ravel()
        t = tc[:, None] + ut[None, :] * zh_j[:, None]
        for side in (-1.0, 1.0):
            s = mid_s[:, None] + side * (lo_j[:, None] + us[None, :] * (hi_j - lo_j)[:, None])
            xy = (fp.centroid + s[..., None] * Ck[:, None, :] + t[..., None] * Bk[:, None, :])
            for k, m in enumerate(maps):
                h = m.lookup(xy).max(axis=1)
                tcp_min[k] = np.where(has, np.maximum(tcp_min[k], h + front[:, j]), tcp_min[k])
    depth = g.tip_offset(extent)
    # and the pads closed on the object, their tips that much further along the approach
    us, ut = (a.ravel() for a in np.meshgrid(
        np.linspace(0.0, 1.0, int(np.ceil(PAD_THICKNESS / r)) + 1),
        np.linspace(-1.0, 1.0, int(np.ceil(g.pad_width / r)) + 1), indexing="ij"))
    t = tc[:, None] + ut[None, :] * 0.5 * g.pad_width
    closed_maps = (others_map or hmap,) + maps[1:]  # the pads touch the target: not it
    for edge, side in ((s0, -1.0), (s1, 1.0)):
        s = edge[:, None] + side * us[None, :] * PAD_THICKNESS
        xy = fp.centroid + s[..., None] * Ck[:, None, :] + t[..., None] * Bk[:, None, :]
        for k, m in enumerate(closed_maps):
            tcp_min[k] = np.maximum(tcp_min[k], m.lookup(xy).max(axis=1) + depth)
    # the lowest the fingertips (closed on the object) may go, from the scene and the wall
    lowest = tcp_min + cfg.tip_clearance - depth
    z_tip = np.maximum(lowest[0], zt - cfg.max_insertion)
    insertion = zt - z_tip
    unscaled = score
    score = score * np.clip(insertion / cfg.good_insertion, 0.0, 1.0)
    ok = insertion >= cfg.min_insertion
    blocked = ~ok
    by_wall = blocked & (zt - lowest[-1] < cfg.min_insertion) if wall_map is not None \
        else np.zeros_like(blocked)
    flat = blocked & ~by_wall & (zt - cfg.bin.floor_z - cfg.tip_clearance < cfg.min_insertion)
    funnel.drop("fingers meet the bin wall before reaching down beside the object",
                int(by_wall.sum()))
    funnel.drop("too flat: the fingertips cannot get below its top above the floor",
                int(flat.sum()))
    funnel.drop("fingers meet a neighbour before reaching down beside the object",
                int((blocked & ~by_wall & ~flat).sum()))
    origin = np.column_stack([mid_xy, z_tip + depth])
    centre = np.column_stack([mid_xy, 0.5 * (zt + z_tip)])
    straight = Candidates(origin[ok], _topdown_rotations(Ck[ok]), width[ok], depth[ok],
                          score[ok], centre[ok])
    lean = blocked & ~flat  # leaning does not take the fingertips below the floor
    if not cfg.tilts_deg or not lean.any():
        return straight
    tilted = _tilted_slabs(cfg, mid_xy[lean], Ck[lean], zt[lean], width[lean], depth[lean],
                           unscaled[lean])
    funnel.made("tilted slabs", len(tilted))
    return Candidates.concat([straight, tilted])


def _tilted_slabs(cfg: AntipodalConfig, mid_xy: np.ndarray, closing_xy: np.ndarray,
                  top: np.ndarray, width: np.ndarray, depth: np.ndarray,
                  score: np.ndarray) -> Candidates:
    """Slabs whose straight descent is blocked (by the bin wall or a neighbour), tried
    again leaning about their closing axis by each of ``cfg.tilts_deg`` either way, at
    each of ``cfg.tilt_insertions`` below the slab's top. The closing axis stays
    horizontal, so the contacts and their friction are the slab's; the collision check
    decides which lean and depth the scene allows. The TCP moves against the lean so
    that the stretch of the pads below the slab's top stays on the slab's row. ``score``
    is the slab's before its insertion factor, times cos^2 of the lean; the best
    ``cfg.max_tilted`` are kept."""
    ins = np.asarray(cfg.tilt_insertions, dtype=float)
    thetas = np.radians(np.concatenate([[t, -t] for t in cfg.tilts_deg]))
    n, nt, ni = len(mid_xy), len(thetas), len(ins)
    k = np.repeat(np.arange(n), nt * ni)
    R = _topdown_rotations(closing_xy[k])
    a, b = R[:, :, 0].copy(), R[:, :, 2].copy()
    th = np.repeat(np.tile(thetas, n), ni)
    insertion = np.tile(ins, n * nt)
    c, s_ = np.cos(th)[:, None], np.sin(th)[:, None]
    R[:, :, 0] = c * a + s_ * b
    R[:, :, 2] = c * b - s_ * a
    # the pads' lowest point: the fingertips' edge on the side the gripper leans to
    drop = depth[k] * np.cos(th) + 0.5 * cfg.gripper.pad_width * np.abs(np.sin(th))
    z_tcp = top[k] - insertion + drop
    above_floor = z_tcp - drop >= cfg.bin.floor_z + cfg.tip_clearance
    sc = (score[k] * np.clip(insertion / cfg.good_insertion, 0.0, 1.0) * np.cos(th) ** 2)
    # along the pads' centre line: from where it passes the slab's top to the tips
    d_top = np.clip((z_tcp - top[k]) / np.cos(th), 0.0, depth[k])
    d_mid = 0.5 * (d_top + depth[k])
    tilted_a = R[:, :, 0]
    centre = np.column_stack([mid_xy[k], z_tcp + d_mid * tilted_a[:, 2]])
    origin = centre - d_mid[:, None] * tilted_a
    keep = np.nonzero(above_floor & (insertion >= cfg.min_insertion))[0]
    keep = keep[np.argsort(-sc[keep], kind="stable")[: cfg.max_tilted]]
    return Candidates(origin[keep], R[keep], width[k][keep], depth[k][keep], sc[keep],
                      centre[keep])


def _pair_candidates(obj: np.ndarray, fp: _Footprint, cfg: AntipodalConfig,
                     rng: np.random.Generator, camera_position: np.ndarray,
                     pixel: float) -> tuple[Candidates, float]:
    """Two-contact antipodal grasps; also returns the seconds spent on normals."""
    from scenes.o3d import open3d as o3d

    g = cfg.gripper
    pn = obj[voxel_representatives(obj, cfg.normal_voxel)]
    if len(pn) < 10:
        return Candidates.empty(), 0.0
    t0 = time.perf_counter()
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(pn)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=cfg.normal_radius, max_nn=30))
    pcd.orient_normals_towards_camera_location(np.asarray(camera_position, dtype=float))
    nrm = np.asarray(pcd.normals)
    t_normals = time.perf_counter() - t0

    # a contact can close a pair only if its normal lies within the friction cone of a
    # closing axis that is itself within max_approach_deg of horizontal: top faces cannot
    nz_max = np.sin(min(np.radians(cfg.max_approach_deg) + np.arctan(cfg.friction), np.pi / 2))
    eligible = np.nonzero(np.abs(nrm[:, 2]) <= nz_max + 1e-9)[0]
    if len(eligible) < 2:
        return Candidates.empty(), t_normals

    def pick(n_max: int) -> np.ndarray:
        if len(eligible) <= n_max:
            return eligible
        return np.sort(rng.choice(eligible, size=n_max, replace=False))

    seeds, targets = pick(cfg.n_samples), pick(cfg.max_pair_targets)
    p, n = pn[seeds], nrm[seeds]
    u = (pn[targets][None, :, :] - p[:, None, :]).astype(np.float32)
    length = np.linalg.norm(u, axis=-1)
    u /= np.maximum(length, 1e-9)[..., None]
    c1 = -np.einsum("stk,sk->st", u, n.astype(np.float32))  # inward normal at the seed vs the line
    c2 = (u * nrm[targets][None].astype(np.float32)).sum(-1)  # far contact's outward normal
    cone = np.cos(np.arctan(cfg.friction))
    max_len = g.stroke - 2 * cfg.min_clearance
    ok = (length >= cfg.min_pair_width) & (length <= max_len) & (c1 >= cone) & (c2 >= cone)
    has = ok.any(axis=1)
    if not has.any():
        return Candidates.empty(), t_normals
    # the nearest opposing point: where the closing line first leaves the object
    a_i = np.nonzero(has)[0]
    first = np.where(ok[a_i], length[a_i], np.inf).argmin(axis=1)
    pa, pb = p[a_i], pn[targets[first]]
    u = u[a_i, first].astype(float)
    u /= np.linalg.norm(u, axis=1)[:, None]
    c1, c2 = c1[a_i, first].astype(float), c2[a_i, first].astype(float)
    length = np.linalg.norm(pb - pa, axis=1)

    # approach: world down, made perpendicular to the closing axis
    a = DOWN[None, :] - (u @ DOWN)[:, None] * u
    na = np.linalg.norm(a, axis=1)
    upright = na >= np.cos(np.radians(cfg.max_approach_deg))
    a = a / np.maximum(na, 1e-9)[:, None]
    R = np.stack([a, u, np.cross(a, u)], axis=2)
    mid = 0.5 * (pa + pb)
    extent = length + pixel
    width = np.minimum(extent + 2 * cfg.clearance, g.stroke)
    tan1 = np.sqrt(np.clip(1 - c1**2, 0, None)) / c1
    tan2 = np.sqrt(np.clip(1 - c2**2, 0, None)) / c2
    f = np.clip(1 - tan1 / cfg.friction, 0, 1) * np.clip(1 - tan2 / cfg.friction, 0, 1)
    cxy = u[:, :2] / np.maximum(np.linalg.norm(u[:, :2], axis=1), 1e-9)[:, None]
    base = cfg.pair_confidence * f * _common_factors(cfg, fp, extent, mid[:, :2], cxy)
    base[~upright | (extent + 2 * cfg.min_clearance > g.stroke)] = 0.0
    depth = g.tip_offset(extent)
    # seeds close together find the same pair: keep the best of each (finer than the
    # final suppression, so collision-free neighbours of a colliding pair survive)
    first = Candidates(mid, R, width, depth, base, mid)
    order = np.argsort(-base, kind="stable")
    keep = order[nms(first.take(order), 0.5 * cfg.nms_distance, 0.5 * cfg.nms_angle_deg)]
    mid, R, a, width, depth, base = mid[keep], R[keep], a[keep], width[keep], depth[keep], base[keep]
    parts = []
    for lift in cfg.pair_lifts:
        m_d = np.clip((depth - lift) / cfg.good_insertion, 0.0, 1.0)
        parts.append(Candidates(mid - lift * a, R, width, depth, base * m_d, mid))
    return Candidates.concat(parts), t_normals


# ----------------------------------------------------------------------------- checks


def in_mask(camera: Camera, mask: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N,) bool: which world ``points`` (N, 3) [m] project into ``mask`` (H, W) in front
    of ``camera`` (the paper's in-mask filter on grasp centres)."""
    uv, z = camera.project(points)
    with np.errstate(invalid="ignore"):
        ui = np.rint(uv[:, 0])
        vi = np.rint(uv[:, 1])
    h, w = mask.shape
    ok = np.isfinite(ui) & np.isfinite(vi) & (z > 0) & (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
    out = np.zeros(len(points), dtype=bool)
    out[ok] = mask[vi[ok].astype(int), ui[ok].astype(int)]
    return out


def _project(points: np.ndarray, axes: np.ndarray, origins: np.ndarray) -> np.ndarray:
    """(M, n) coordinates ``(p_m - o_j) . axis_j``, by three outer products (faster here
    than einsum, and than BLAS, whose threads thrash on a busy 2-core machine)."""
    out = np.multiply.outer(points[:, 0], axes[:, 0])
    out += np.multiply.outer(points[:, 1], axes[:, 1])
    out += np.multiply.outer(points[:, 2], axes[:, 2])
    out -= (origins * axes).sum(axis=1)
    return out


COLLISION_REASONS = ("", "fingers hit", "linkage or approach sweep hits",
                     "points outside the mask between the jaws",
                     "too few object points between the jaws")
"""What :func:`collision_check` codes 1-4 mean (0: the grasp is free)."""


@dataclass(frozen=True)
class CollisionReport:
    """Per grasp (N,): ``code`` an index into :data:`COLLISION_REASONS`, 0 when free;
    ``obstacle`` for a body hit the index into :data:`~pipeline.grasping.funnel.OBSTACLES`
    of what was hit (the wall before the floor before another object), else -1."""

    code: np.ndarray
    obstacle: np.ndarray

    @property
    def free(self) -> np.ndarray:
        return self.code == 0

    def drop_into(self, funnel: FunnelBuilder) -> None:
        for code in (1, 2):
            for k, what in enumerate(OBSTACLES):
                funnel.drop(f"{COLLISION_REASONS[code]} {what}",
                            int(((self.code == code) & (self.obstacle == k)).sum()))
        for code in (3, 4):
            funnel.drop(COLLISION_REASONS[code], int((self.code == code).sum()))


def collision_free(c: Candidates, pts: np.ndarray, near: np.ndarray, inside: np.ndarray,
                   cfg: AntipodalConfig) -> np.ndarray:
    """(N,) bool: nothing in the gripper body, nothing foreign between the fingers, and
    at least ``min_inner_points`` target points between them (:func:`collision_check`)."""
    return collision_check(c, pts, near, inside, cfg).free


def collision_check(c: Candidates, pts: np.ndarray, near: np.ndarray, inside: np.ndarray,
                    cfg: AntipodalConfig, labels: np.ndarray | None = None) -> CollisionReport:
    """Why each grasp of ``c`` collides (a :class:`CollisionReport`): a point of ``pts``
    in the fingers, else in the linkage or approach sweep, else a point not ``near`` the
    mask between the fingers, else fewer than ``min_inner_points`` ``inside`` it there.
    ``labels`` (M,) name each point's obstacle (:func:`obstacle_labels`; default: all
    another object).

    Two culls keep this cheap: grasps go in chunks sorted by the lowest corner of their
    volumes, and a chunk ignores points below its lowest corner (the floor, for top-down
    grasps); every volume lies within ``binormal_reach`` of the grasp's closing plane, so
    only point-grasp pairs near that plane are tested further."""
    g, m = cfg.gripper, cfg.collision_margin
    code = np.zeros(len(c), dtype=np.int8)
    obstacle = np.full(len(c), -1, dtype=np.int8)
    if len(c) == 0:
        return CollisionReport(code, obstacle)
    if len(pts) == 0:
        code[:] = 0 if cfg.min_inner_points <= 0 else 4
        return CollisionReport(code, obstacle)
    if labels is None:
        labels = np.full(len(pts), len(OBSTACLES) - 1, dtype=np.int8)
    # lowest world z of each grasp's body: the bounding box of its volumes, rotated
    hw = np.full(len(c), g.side_reach + m)
    hz = g.binormal_reach + m
    x_ends = np.stack([g.tip_offset(c.width) + m, np.full(len(c), -g.back_reach - m)], axis=1)
    low = ((c.origin[:, 2][:, None] + x_ends * c.R[:, 2, 0][:, None]).min(axis=1)
           - np.abs(c.R[:, 2, 1]) * hw - np.abs(c.R[:, 2, 2]) * hz)
    order = np.argsort(-low, kind="stable")
    P = pts.astype(np.float32)
    z_sorted = np.argsort(P[:, 2], kind="stable")
    Pz = P[z_sorted, 2]
    chunk = 64
    for s in range(0, len(c), chunk):
        idx = order[s:s + chunk]
        keep = z_sorted[np.searchsorted(Pz, low[idx].min(), side="left"):]
        if len(keep) == 0:
            code[idx] = 0 if cfg.min_inner_points <= 0 else 4
            continue
        Q = P[keep]
        R = c.R[idx].astype(np.float32)
        o = c.origin[idx].astype(np.float32)
        n = len(idx)
        zc = _project(Q, R[:, :, 2], o)  # (M, n) binormal coordinates
        flat = np.flatnonzero(np.abs(zc) <= hz)
        mi, ni = flat // n, flat % n
        d = Q[mi] - o[ni]
        local = np.stack([np.einsum("ik,ik->i", d, R[:, :, 0][ni]),
                          np.einsum("ik,ik->i", d, R[:, :, 1][ni]), zc.reshape(-1)[flat]], axis=1)
        fingers, behind, closing = g.parts(local, c.width[idx][ni], cfg.approach_distance, m,
                                           c.depth[idx][ni])
        body = fingers | behind
        foreign = closing & ~near[keep][mi]
        bad = np.bincount(ni[body | foreign], minlength=n) > cfg.max_collision_points
        full = np.bincount(ni[closing & inside[keep][mi]], minlength=n)
        chunk_code = np.select(
            [bad & (np.bincount(ni[fingers], minlength=n) > 0),
             bad & (np.bincount(ni[behind], minlength=n) > 0), bad,
             full < cfg.min_inner_points], [1, 2, 3, 4], 0).astype(np.int8)
        hit = np.full(n, len(OBSTACLES), dtype=np.int16)
        np.minimum.at(hit, ni[body], labels[keep][mi[body]].astype(np.int16))
        code[idx] = chunk_code
        obstacle[idx] = np.where((chunk_code == 1) | (chunk_code == 2), hit, -1).astype(np.int8)
    return CollisionReport(code, obstacle)


def obstacle_labels(points: np.ndarray, cfg: AntipodalConfig) -> np.ndarray:
    """(M,) int8 per world point (M, 3) [m]: 0 the bin wall (within ``wall_band`` of the
    cell's red bin's inner wall faces, or beyond them), 1 its floor (within
    ``floor_band`` of it), 2 another object; indices into
    :data:`~pipeline.grasping.funnel.OBSTACLES`."""
    b = cfg.bin
    dx = np.abs(points[:, 0] - b.centre[0]) - (0.5 * b.inner_x - cfg.wall_band)
    dy = np.abs(points[:, 1] - b.centre[1]) - (0.5 * b.inner_y - cfg.wall_band)
    out = np.full(len(points), 2, dtype=np.int8)
    out[points[:, 2] <= b.floor_z + cfg.floor_band] = 1
    out[(dx >= 0) | (dy >= 0)] = 0
    return out


def nms(c: Candidates, dist: float, angle_deg: float) -> np.ndarray:
    """Indices kept by greedy suppression, ``c`` sorted best first: a grasp within
    ``dist`` [m] of a kept one whose approach and (unsigned) closing axes are both within
    ``angle_deg`` of it is dropped."""
    n = len(c)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    cos_t = np.cos(np.radians(angle_deg))
    close = np.linalg.norm(c.origin[:, None] - c.origin[None], axis=-1) < dist
    close &= np.einsum("ik,jk->ij", c.R[:, :, 0], c.R[:, :, 0]) > cos_t
    close &= np.abs(np.einsum("ik,jk->ij", c.R[:, :, 1], c.R[:, :, 1])) > cos_t
    suppressed = np.zeros(n, dtype=bool)
    kept = []
    for i in range(n):
        if not suppressed[i]:
            kept.append(i)
            suppressed |= close[i]
    return np.asarray(kept, dtype=np.int64)


# ----------------------------------------------------------------------------- plan


def plan_grasps(depth: np.ndarray, camera: Camera, mask: np.ndarray,
                config: AntipodalConfig | None = None, object_id: int = -1) -> GraspPlan:
    """Grasps on the object under ``mask`` (H, W) bool in the view ``depth`` (H, W) [m]
    from ``camera``; best first (maybe none). Pure: the same inputs give the same plan."""
    cfg = config or AntipodalConfig()
    g = cfg.gripper
    clock = StageClock()
    lap = clock.lap
    counts: dict[str, int] = {}
    mask = np.asarray(mask, dtype=bool)
    clouds = build_clouds(depth, camera, mask, cfg.crop_margin, cfg.mask_dilate_px,
                          cfg.scene_spacing)
    if clouds is None or len(clouds.object_points) < cfg.min_object_points:
        counts["object_points"] = 0 if clouds is None else len(clouds.object_points)
        return GraspPlan((), clock.finish(), counts,
                         GraspFunnel(object_points=counts["object_points"]))
    rng = np.random.default_rng(cfg.seed)
    obj = clouds.object_points
    if len(obj) > cfg.max_object_points:
        obj = obj[np.sort(rng.choice(len(obj), size=cfg.max_object_points, replace=False))]
    fp = _Footprint.of(obj)
    reach = g.side_reach + 4 * cfg.cell
    lo, hi = obj[:, :2].min(axis=0) - reach, obj[:, :2].max(axis=0) + reach
    span = obj[:, :2].min(axis=0) - cfg.crop_margin, obj[:, :2].max(axis=0) + cfg.crop_margin
    walls = bin_wall_points(cfg.bin, *span, cfg.voxel_size)
    scene_labels = obstacle_labels(clouds.scene_points, cfg)
    hmap = HeightMap.build(np.concatenate([clouds.scene_points, walls]), lo, hi, cfg.cell)
    wall_map = HeightMap.build(np.concatenate([clouds.scene_points[scene_labels == 0], walls]),
                               lo, hi, cfg.cell)
    others_map = HeightMap.build(np.concatenate([clouds.scene_points[~clouds.scene_near_mask],
                                                 walls]), lo, hi, cfg.cell)
    check_points, near, inside, vox = collision_points(clouds, cfg.voxel_size, walls)
    labels = np.concatenate([scene_labels[vox], np.zeros(len(walls), dtype=np.int8)])
    counts.update(object_points=len(obj), scene_points=len(clouds.scene_points),
                  collision_points=len(check_points), wall_points=len(walls))
    lap("clouds")

    funnel = FunnelBuilder(object_points=len(obj))
    slabs = pairs = Candidates.empty()
    if "slabs" in cfg.generators:
        slabs = _slab_candidates(obj, fp, hmap, cfg, clouds.pixel_size, funnel, wall_map,
                                 others_map)
    lap("slabs")
    clock.times["normals"] = 0.0
    if "pairs" in cfg.generators:
        pairs, clock.times["normals"] = _pair_candidates(obj, fp, cfg, rng,
                                                         camera.position, clouds.pixel_size)
        funnel.made("pairs", len(pairs))
    lap("pairs")
    cand = Candidates.concat([slabs, pairs])
    counts.update(slab_candidates=len(slabs), pair_candidates=len(pairs))

    upright = cand.R[:, :, 0] @ DOWN >= np.cos(np.radians(cfg.max_approach_deg)) - 1e-9
    funnel.drop(f"approach over {cfg.max_approach_deg:g} degrees from straight down",
                int((~upright).sum()))
    funnel.drop("scored zero", int((upright & (cand.score <= 0)).sum()))
    ok = (cand.score > 0) & upright
    n_ok = int(ok.sum())
    ok[ok] = in_mask(camera, mask, cand.centre[ok])
    funnel.drop("centre outside the mask", n_ok - int(ok.sum()))
    cand = cand.take(np.nonzero(ok)[0])
    order = np.argsort(-cand.score, kind="stable")[: cfg.max_checked]
    funnel.drop(f"not checked (only the best {cfg.max_checked} are)", len(cand) - len(order))
    cand = cand.take(order)
    counts["checked"] = len(cand)
    lap("filters")

    report = collision_check(cand, check_points, near, inside, cfg, labels)
    report.drop_into(funnel)
    refused = cand.take(np.nonzero(~report.free)[0][:REFUSED_SHOWN]).grasps(
        camera, g.pad_width, object_id)  # already best first
    cand = cand.take(np.nonzero(report.free)[0])
    counts["collision_free"] = len(cand)
    lap("collision")

    kept = nms(cand, cfg.nms_distance, cfg.nms_angle_deg)
    funnel.drop("near duplicates of a better grasp", len(cand) - len(kept))
    funnel.drop(f"beyond the best {cfg.max_grasps}", len(kept) - cfg.max_grasps)
    cand = cand.take(kept[: cfg.max_grasps])
    grasps = cand.grasps(camera, g.pad_width, object_id)
    counts["grasps"] = len(grasps)
    lap("nms")
    return GraspPlan(grasps, clock.finish(), counts, funnel.finish(len(grasps)), refused)
