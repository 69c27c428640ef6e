"""Top-down grasps of a known object from its geometry (for benchmarks, tests and oracles).

Given an object's collision pieces at ``T_world_obj``, :func:`top_down_grasps` proposes tcp
poses in the executor's convention (z = approach = world -z, x = closing direction, origin
between the pads) through, or as near as possible to, the object's centre of mass:

* closing directions every ``yaw_step_deg`` about world z; grasp points at the centre and
  on a small grid around it;
* the pads (22 mm wide) pinch the slice of the object within +-14 mm of the grasp line (the
  pad and a margin, :data:`STRIP_HALF_WIDTH`); the
  grasp point is centred on that slice along the closing direction and the slice must fit
  the open gripper with room to spare (``max_width``) and not be a sliver (``min_width``);
* height: the pad centres at the height where the slice is widest (where the pads touch;
  an object pinched below its widest section wedges the fingers open when lifted), but high
  enough that the pads, closed on the slice, stay above the floor
  (:func:`robots.gripper_geometry.pad_reach`),
  the palm stays above the object, and the object stays clear of the inner knuckles, which
  lean in past the pad faces from about 11 mm above the tcp: a point at distance ``a`` from
  the grasp plane, in a grasp of width ``w``, may rise ``11 mm + 1.8 (w/2 - |a|)`` above the
  tcp.

Candidates come best first by :func:`grasp_cost`: the closing line near the centre of mass (``offset``: gravity's lever about the closing
axis, which only the pads' torsional friction resists), the grasp point not far along that
line from it (``along``: a lever the pads' pressure over their 37 mm length resists, so a
bowl's rim with the line through the bowl's centre is a fair grasp), narrow but not a thin
feature (a slice the pads cover over less than :data:`MIN_OVERLAP` of their height, a
trigger or an ear, slips) and not near the full opening, not high above the centre of mass, and with the pad contacts on the
pad centre lines (``skew``; a contact on a pad's side edge pushes the object sideways and
lets it twist). Lengths [m].

The search starts from the whole slice and, separately, from the object's top (pads just
below it), so that walls (a bowl's rim) are found as well as bodies.

A grasp whose pads would touch a surface that faces up more steeply than friction can hold
is dropped: squeezed, such a surface is pushed down and out of the pads when lifted (a spoon
lying on its back, whose domed bowl the pads, kept above the floor, can only touch on its
45 degree flank). A contact on a surface facing ``theta`` above the horizontal holds a
lifted object only while ``tan(theta) < mu`` (pad force ``N`` along the normal pushes it
down by ``N sin(theta)``; friction lifts it by at most ``mu N cos(theta)``), with ``mu`` the
pad's friction times the object's (PyBullet multiplies them). The opposite contact only
helps when it faces down (a bowl's wall, whose inner face looks up as much as its outer face
looks down, holds); a spoon pinched between its bowl's flank and its neck's vertical side
slipped out as surely as one pinched on both flanks, so the measure is the steeper contact's
angle less the other's downward one, not the wedge's half-angle.
:data:`FRICTION_SAFETY` keeps a margin for the lift's acceleration and the contact's
placement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import NDArray

from robots.gripper import PAD_FRICTION
from robots.gripper_geometry import pad_reach
from scenes.catalog import ObjectModel

Array = NDArray[np.float64]

PAD_LENGTH = 0.0375
"""Length [m] of a pad along the finger (along the approach axis)."""
PAD_HALF_WIDTH = 0.011
"""Half the pad width [m] across the closing direction."""
STRIP_HALF_WIDTH = 0.014
"""Half width [m] of the strip whose points count as pinched or as in a finger's way: the
pad's half width and 3 mm for the tcp's and the object's placement errors (with no margin a
finger landed on a teddy's paw that lay 1-2 mm beside the strip)."""
KNUCKLE_HEIGHT = 0.011
"""Height [m] above the tcp (towards the palm) from which the inner knuckles reach inside
the pad faces (measured on the airo-models collision hulls, 0.1-0.5 rad closed)."""
KNUCKLE_SLOPE = 1.8
"""Height [m] gained per metre of inward reach of the inner knuckles above ``KNUCKLE_HEIGHT``
(their inner surface leans in by about 0.55 mm per mm; 1.8 < 1 / 0.55 is conservative)."""
KNUCKLE_HALF_WIDTH = 0.025
"""Half width [m] of the knuckles across the closing direction."""
PALM_HALF_WIDTH = 0.045
"""Half side [m] of the square about the tcp under the palm (the widest zone looked at)."""
ALONG_WEIGHT = 0.25
"""Metres of ``offset`` (closing line to centre of mass) traded for one metre of ``along``
(grasp point to centre of mass along the closing line)."""
WIDTH_WEIGHT = 0.5
"""Metres of offset from the centre of mass traded for one metre of grasp width ..."""
WIDE = 0.065
WIDE_WEIGHT = 3.0
"""... and for each metre beyond ``WIDE``: a narrow part a little off-centre (scissor blades)
beats a wide one at the centre (the finger rings), since a grasp near the 2F-85's full
opening leaves the fingers no room."""
MIN_OVERLAP = 0.02
OVERLAP_WEIGHT = 2.0
"""Cost per metre that the pinched slice's height within the pads falls short of
``MIN_OVERLAP``."""
RISE_WEIGHT = 0.5
"""Cost per metre of tcp height above the centre of mass: held far above it, an object
swings under the transfer's accelerations (a spray bottle by its trigger)."""
FINGER_GAP = 0.025
"""Free gap [m] a finger needs beside the pinched part (pad, finger, pre-opening margin)."""
CONTACT_TOLERANCE = 0.0015
"""How near [m] the slice's extreme a point must be to count as where a pad touches."""
FRICTION_SAFETY = 0.5
"""Fraction of the friction coefficient that a grasp's ``slope`` (``tan(theta)``) may use
(a spoon's bowl at 33-35 degrees, with mu 0.8 (tan 0.65-0.70), slipped out)."""
MAX_ITERATIONS = 4
"""Rounds of (slice at this height -> height for this slice) before giving up on a grasp."""
PALM_HEIGHT = 0.040
"""Height [m] above the tcp of the palm (gripper body, 46 mm) less a 6 mm clearance."""


@dataclass(frozen=True)
class TopDownGrasp:
    """A proposed grasp: ``T_world_tcp`` (4x4), the pinched ``width`` [m], the horizontal
    distance ``offset`` [m] of the closing line (through the tcp along x) from the centre of
    mass, and how far along that line the tcp is from it (``along`` [m])."""

    T_world_tcp: Array
    width: float
    offset: float
    along: float = 0.0
    skew: float = 0.0
    """How far [m] the pad contacts are from ideal: over both pads, how far across the pad the
    object's extreme point lies, plus the height difference of the two contacts (0: both on
    the pad centre lines, facing each other)."""
    overlap: float = 0.0
    """Height [m] of the pinched slice within the pads' height."""
    rise: float = 0.0
    """Height [m] of the tcp above the centre of mass (0 when below)."""
    slope: float = 0.0
    """``tan`` of the angle above the horizontal that the steeper pressed surface faces,
    less how far the opposite one faces down (0 for walls, a tilted wall, an undercut)."""


def grasp_cost(g: TopDownGrasp) -> float:
    """The ranking cost [m] of a grasp (lower is better; see the module docstring)."""
    return (g.offset + ALONG_WEIGHT * g.along + WIDTH_WEIGHT * g.width
            + WIDE_WEIGHT * max(0.0, g.width - WIDE) + g.skew
            + OVERLAP_WEIGHT * max(0.0, MIN_OVERLAP - g.overlap) + RISE_WEIGHT * g.rise)


_POINT_CACHE: dict[tuple[str, str, float, int], tuple[Array, Array]] = {}


def surface_points(model: ObjectModel, count: int = 2500) -> Array:
    """Points (N, 3) [m] on and at the corners of the model's convex collision pieces
    (object frame), spread evenly by area; deterministic, cached per class/colour/size."""
    return _surface(model, count)[0]


def surface_normals(model: ObjectModel, count: int = 2500) -> Array:
    """Outward unit normals (N, 3) of :func:`surface_points` (object frame); NaN at the
    pieces' corners, where the normal is not defined."""
    return _surface(model, count)[1]


def _surface(model: ObjectModel, count: int) -> tuple[Array, Array]:
    key = (model.class_name, model.colour.name, round(model.size, 6), count)
    cached = _POINT_CACHE.get(key)
    if cached is None:
        hulls = [trimesh.convex.convex_hull(v) for v in model.collision_parts]
        mesh = trimesh.util.concatenate(hulls)
        sampled, faces = trimesh.sample.sample_surface(mesh, count, seed=0)
        corners = np.asarray(mesh.vertices)
        cached = (np.vstack([np.asarray(sampled), corners]),
                  np.vstack([np.asarray(mesh.face_normals)[faces],
                             np.full(corners.shape, np.nan)]))
        _POINT_CACHE[key] = cached
    return cached


def top_down_grasps(model: ObjectModel, T_world_obj: Array, floor_z: float, *,
                    max_width: float = 0.080, min_width: float = 0.006,
                    yaw_step_deg: float = 7.5,
                    floor_clearance: float = 0.002, finger_gap: float = FINGER_GAP,
                    limit: int = 8) -> list[TopDownGrasp]:
    """Top-down grasp candidates for ``model`` at ``T_world_obj``, best first (see module)."""
    P = surface_points(model) @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]
    N = surface_normals(model) @ T_world_obj[:3, :3].T
    max_slope = FRICTION_SAFETY * PAD_FRICTION * model.friction
    com = T_world_obj[:3, 3]
    z_floor = floor_z + floor_clearance
    reach = float(np.max(np.linalg.norm((P - com)[:, :2], axis=1)))
    fine = [0.0, -0.01, 0.01, -0.02, 0.02, -0.03, 0.03]
    s_grid = fine + [v for k in np.arange(0.05, reach + 0.01, 0.02) for v in (-k, k)]
    t_grid = [0.0, -0.005, 0.005, -0.01, 0.01, -0.02, 0.02, -0.03, 0.03]
    out: list[TopDownGrasp] = []
    rel = P - com
    for yaw in np.radians(np.arange(0.0, 180.0, yaw_step_deg)):
        d = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        e = np.array([-d[1], d[0], 0.0])
        a0, b0 = rel @ d, rel @ e
        for t in t_grid:
            b = b0 - t
            if not (np.abs(b) < PAD_HALF_WIDTH).any():
                continue
            near = np.abs(b) < PALM_HALF_WIDTH  # the only points _grasp_at looks at
            Pn, an, bn, Nn = P[near], a0[near], b[near], N[near]
            for sv in s_grid:
                for from_top in (False, True):
                    g = _grasp_at(Pn, an - sv, bn, com + sv * d + t * e, d, z_floor,
                                  finger_gap, from_top, Nn)
                    if (g is None or not min_width <= g.width <= max_width
                            or g.slope > max_slope):
                        continue
                    r = g.T_world_tcp[:3, 3] - com
                    out.append(TopDownGrasp(g.T_world_tcp, g.width, abs(float(r @ e)),
                                            abs(float(r @ d)), g.skew, g.overlap,
                                            max(0.0, float(r[2])), g.slope))
    out.sort(key=grasp_cost)
    unique: list[TopDownGrasp] = []
    for g in out:
        if all(np.linalg.norm(g.T_world_tcp[:3, 3] - u.T_world_tcp[:3, 3]) > 0.004
               or abs(g.T_world_tcp[:3, 0] @ u.T_world_tcp[:3, 0]) < math.cos(math.radians(20))
               for u in unique):
            unique.append(g)
        if len(unique) >= limit:
            break
    return unique


def _grasp_at(P: Array, a: Array, b: Array, p: Array, d: Array, z_floor: float,
              finger_gap: float, from_top: bool, normals: Array) -> TopDownGrasp | None:
    """The grasp of closing direction ``d`` on the object slice nearest point ``p``, or None;
    ``a``, ``b``: coordinates of the points ``P`` from ``p`` along ``d`` and across it.
    ``from_top``: start with the pads just below the top of the object near ``p`` rather
    than on the whole slice. ``normals``: the points' outward unit normals (NaN where
    undefined), for the contacts' ``slope``."""
    in_strip = np.abs(b) < STRIP_HALF_WIDTH
    if not in_strip.any():
        return None
    z: float | None = None
    reach = pad_reach(None)
    if from_top:
        near = in_strip & (np.abs(a) < finger_gap)
        if not near.any():
            return None
        z = float(P[near, 2].max()) - KNUCKLE_HEIGHT
    for _ in range(MAX_ITERATIONS):
        # the pads reach ``reach`` past the tcp: lower points cannot block them
        reach_sel = reach
        sel = in_strip if z is None else in_strip & (P[:, 2] > z - reach_sel - 0.005)
        if not sel.any():
            return None
        seg = _segment(a[sel], finger_gap)
        if seg is None:
            return None
        lo, hi = seg
        width = hi - lo
        mid = 0.5 * (lo + hi)
        ac = np.abs(a - mid)
        pinched = sel & (a >= lo - 1e-9) & (a <= hi + 1e-9)
        reach = pad_reach(max(width - 0.005, 0.0))
        # centre the pads on the height where the slice is widest (where they touch): pinched
        # below its widest section, a lifted object wedges the fingers open
        touch = pinched & ((a <= lo + 0.0015) | (a >= hi - 0.0015))
        z_touch = float(P[touch, 2].mean())
        z_new = max(z_touch + reach - 0.5 * PAD_LENGTH, z_floor + reach)
        knuckle = (np.abs(b) < KNUCKLE_HALF_WIDTH) & (ac < 0.5 * width + 0.03)
        if knuckle.any():
            slack = KNUCKLE_HEIGHT + KNUCKLE_SLOPE * np.maximum(0.5 * width - ac[knuckle], 0.0)
            z_new = max(z_new, float(np.max(P[knuckle, 2] - slack)))
        palm = (ac < PALM_HALF_WIDTH) & (np.abs(b) < PALM_HALF_WIDTH)
        if palm.any():
            z_new = max(z_new, float(P[palm, 2].max()) - PALM_HEIGHT)
        if z is not None and abs(z_new - z) < 5e-4 and reach <= reach_sel + 1e-3:
            z = z_new
            break
        z = z_new
    else:
        # the height (or the pads' reach, which grows as they close) keeps moving: the slice
        # pinched at the last height is not the one it was chosen for (a finger would land
        # on the object)
        return None
    assert z is not None
    # where the pads touch: the extreme points of the pinched slice within the pad height
    band = pinched & (P[:, 2] > z - reach) & (P[:, 2] < z + KNUCKLE_HEIGHT)
    if not band.any():
        return None  # the slice lies above the pads: they would close under it
    ab, bb, zb = a[band], b[band], P[band, 2]
    nb = normals[band]
    skew = 0.0
    heights: list[float] = []
    angles: list[float] = []
    for side in (-1.0, 1.0):
        outward = side * ab  # distance towards this side's pad
        near = outward > outward.max() - CONTACT_TOLERANCE
        skew += abs(float(bb[near].mean()))
        heights.append(float(zb[near].mean()))
        angles.append(_contact_angle(nb[near] @ (side * d), nb[near, 2]))
    skew += abs(heights[0] - heights[1])  # contacts at different heights: a twisting couple
    # an up-facing contact pushes the object down, unless the other one is an undercut
    # facing down as much (a tilted wall); a vertical wall opposite does not help
    up = max(angles[0] + min(angles[1], 0.0), angles[1] + min(angles[0], 0.0))
    slope = math.tan(min(max(0.0, up), 1.5))
    centre = p + mid * d
    T = np.eye(4)
    T[:3, 0] = d
    T[:3, 2] = [0.0, 0.0, -1.0]
    T[:3, 1] = np.cross(T[:3, 2], d)
    T[:3, 3] = [centre[0], centre[1], z]
    return TopDownGrasp(T, width, 0.0, skew=skew, overlap=float(zb.max() - zb.min()),
                        slope=slope)


def _contact_angle(n_out: Array, n_z: Array) -> float:
    """The angle [rad] above the horizontal that the surface one pad presses faces
    (negative: an undercut, facing down).

    ``n_out`` / ``n_z``: the components towards the pad and up of the normals (NaN where
    undefined) of the points within :data:`CONTACT_TOLERANCE` of the slice's extreme. The
    pad presses those that face it (a normal within 60 degrees of the pad's; not a flat top
    beside the extreme, nor the rim of a dome's undercut below the pad's edge): a wall on
    the pad's face, or the up-facing flank of a slice widest below the pad's lower edge."""
    with np.errstate(invalid="ignore"):
        pressed = n_out > 0.5
    if not pressed.any():
        return 0.0
    return math.atan2(float(n_z[pressed].mean()), float(n_out[pressed].mean()))


def _segment(a: Array, gap: float) -> tuple[float, float] | None:
    """The run of sorted positions ``a`` (split where neighbours are more than ``gap`` apart)
    that contains 0, else the one nearest 0."""
    v = np.sort(a)
    cuts = np.flatnonzero(np.diff(v) > gap)
    starts = np.concatenate([[0], cuts + 1])
    ends = np.concatenate([cuts, [len(v) - 1]])
    best, best_d = None, math.inf
    for s0, e0 in zip(starts, ends):
        lo, hi = float(v[s0]), float(v[e0])
        dist = 0.0 if lo <= 0.0 <= hi else min(abs(lo), abs(hi))
        if dist < best_d:
            best, best_d = (lo, hi), dist
    return best
