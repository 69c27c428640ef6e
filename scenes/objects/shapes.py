"""Primitive builders for catalog parts. All lengths in [m]; meshes are watertight."""

from __future__ import annotations

import itertools

import numpy as np
import trimesh

from scenes.catalog import Colour


def box(
    ex: float, ey: float, ez: float, at: tuple[float, float, float] = (0, 0, 0)
) -> trimesh.Trimesh:
    """Axis-aligned box of extents (ex, ey, ez) centred at ``at``."""
    m = trimesh.creation.box(extents=(ex, ey, ez))
    m.apply_translation(at)
    return m


def cylinder(
    radius: float,
    height: float,
    at: tuple[float, float, float] = (0, 0, 0),
    axis: str = "z",
    sections: int = 24,
) -> trimesh.Trimesh:
    """Cylinder of ``radius`` and ``height`` along ``axis`` ('x', 'y' or 'z'), centred at ``at``."""
    m = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    _orient(m, axis)
    m.apply_translation(at)
    return m


def cone(
    radius: float, height: float, at: tuple[float, float, float] = (0, 0, 0), axis: str = "z"
) -> trimesh.Trimesh:
    """Cone with its base disc at ``at`` pointing +``axis``."""
    m = trimesh.creation.cone(radius=radius, height=height, sections=24)
    _orient(m, axis)
    m.apply_translation(at)
    return m


def ellipsoid(
    rx: float,
    ry: float,
    rz: float,
    at: tuple[float, float, float] = (0, 0, 0),
    subdivisions: int = 3,
) -> trimesh.Trimesh:
    """Ellipsoid of semi-axes (rx, ry, rz) centred at ``at``."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    m.apply_scale((rx, ry, rz))
    m.apply_translation(at)
    return m


def sphere(
    r: float, at: tuple[float, float, float] = (0, 0, 0), subdivisions: int = 3
) -> trimesh.Trimesh:
    """Sphere of radius ``r`` centred at ``at``."""
    return ellipsoid(r, r, r, at, subdivisions)


def capsule(
    radius: float, length: float, at: tuple[float, float, float] = (0, 0, 0), axis: str = "z"
) -> trimesh.Trimesh:
    """Capsule whose cylinder part is ``length`` long along ``axis``."""
    m = trimesh.creation.capsule(height=length, radius=radius, count=[16, 16])
    _orient(m, axis)
    m.apply_translation(at)
    return m


def bent_tube(
    centreline: np.ndarray, radii: np.ndarray, sections: int = 16
) -> list[trimesh.Trimesh]:
    """A tube along a polyline, as one convex frustum per segment (a concave whole).

    ``centreline`` (n, 3) points [m]; ``radii`` (n,) radius at each point [m]. Returning
    segments lets the catalog keep each as its own convex collision piece.
    """
    pieces = []
    ang = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    for i in range(len(centreline) - 1):
        a, b = centreline[i], centreline[i + 1]
        d = b - a
        d = d / np.linalg.norm(d)
        u = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(d, u)
        ring = np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v
        pts = np.vstack([a + radii[i] * ring, b + radii[i + 1] * ring])
        pieces.append(trimesh.convex.convex_hull(pts))
    return pieces


def _orient(m: trimesh.Trimesh, axis: str) -> None:
    if axis == "z":
        return
    if axis == "x":
        m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    elif axis == "y":
        m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    else:
        raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")


# ----------------------------------------------------------------------------- helpers

Vec3 = tuple[float, float, float]


def hull(*items: trimesh.Trimesh | np.ndarray) -> trimesh.Trimesh:
    """Convex hull of the vertices of meshes and/or point arrays (k, 3) [m]."""
    pts = [
        np.asarray(i.vertices if isinstance(i, trimesh.Trimesh) else i, dtype=float).reshape(-1, 3)
        for i in items
    ]
    return trimesh.convex.convex_hull(np.vstack(pts))


def moved(mesh: trimesh.Trimesh, offset: Vec3) -> trimesh.Trimesh:
    """A copy of ``mesh`` translated by ``offset`` [m]."""
    m = mesh.copy()
    m.apply_translation(offset)
    return m


def rotated(
    mesh: trimesh.Trimesh, angle: float, axis: Vec3 = (0, 0, 1), about: Vec3 = (0, 0, 0)
) -> trimesh.Trimesh:
    """A copy of ``mesh`` rotated by ``angle`` [rad] about the line through ``about`` along ``axis``."""
    m = mesh.copy()
    m.apply_transform(trimesh.transformations.rotation_matrix(angle, axis, about))
    return m


def rounded_box(
    ex: float, ey: float, ez: float, r: float, at: Vec3 = (0, 0, 0), subdivisions: int = 1
) -> trimesh.Trimesh:
    """Box of extents (ex, ey, ez) with edges rounded by radius ``r`` [m], centred at ``at``."""
    r = min(r, 0.49 * min(ex, ey, ez))
    ball = trimesh.creation.icosphere(subdivisions=subdivisions, radius=r)
    corners = [
        np.asarray(ball.vertices)
        + np.array([sx * (ex / 2 - r), sy * (ey / 2 - r), sz * (ez / 2 - r)])
        for sx in (-1, 1)
        for sy in (-1, 1)
        for sz in (-1, 1)
    ]
    return moved(hull(*corners), at)


def prism(polygon: np.ndarray | list, z0: float, z1: float) -> trimesh.Trimesh:
    """Convex prism: the hull of a 2-D polygon (k, 2) [m] swept from height ``z0`` to ``z1``."""
    p = np.asarray(polygon, dtype=float)
    lo = np.column_stack([p, np.full(len(p), z0)])
    hi = np.column_stack([p, np.full(len(p), z1)])
    return hull(lo, hi)


def lathe(profile: np.ndarray | list, sections: int = 24, at: Vec3 = (0, 0, 0)) -> trimesh.Trimesh:
    """Watertight solid of revolution about +z of a profile of (r, z) points [m], bottom to top.

    The first and last points should lie on the axis (r = 0) to close the solid; others
    must have r > 0.
    """
    prof = np.asarray(profile, dtype=float)
    ang = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    verts: list[np.ndarray] = []
    rings: list[list[int]] = []
    for r, z in prof:
        if r <= 1e-9:
            rings.append([len(verts)])
            verts.append(np.array([0.0, 0.0, z]))
        else:
            idx = list(range(len(verts), len(verts) + sections))
            verts.extend(np.column_stack([r * np.cos(ang), r * np.sin(ang), np.full(sections, z)]))
            rings.append(idx)
    faces: list[tuple[int, int, int]] = []
    for a, b in itertools.pairwise(rings):
        for k in range(sections):
            k1 = (k + 1) % sections
            if len(a) == 1 and len(b) > 1:
                faces.append((a[0], b[k1], b[k]))
            elif len(b) == 1 and len(a) > 1:
                faces.append((a[k], a[k1], b[0]))
            elif len(a) > 1:
                faces.append((a[k], a[k1], b[k1]))
                faces.append((a[k], b[k1], b[k]))
    m = trimesh.Trimesh(vertices=np.asarray(verts), faces=np.asarray(faces), process=True)
    if m.volume < 0:
        m.invert()
    m.apply_translation(at)
    return m


def shell(
    profile: np.ndarray | list,
    thickness: float,
    segments: int = 12,
    steps: int = 2,
    at: Vec3 = (0, 0, 0),
) -> list[trimesh.Trimesh]:
    """A thin wall of revolution about +z as convex pieces (a hollow, concave whole).

    ``profile`` (n, 2) is the (r, z) mid-surface polyline [m], bottom to top; the wall is
    ``thickness`` [m] thick. Each profile segment is cut into ``segments`` azimuthal
    wedges sampled at ``steps`` + 1 angles; each wedge is one convex piece.
    """
    prof = np.asarray(profile, dtype=float)
    tang = np.gradient(prof, axis=0)
    norm = np.column_stack([tang[:, 1], -tang[:, 0]])
    norm /= np.linalg.norm(norm, axis=1, keepdims=True)
    pieces = []
    for i in range(len(prof) - 1):
        rz = []
        for j in (i, i + 1):
            for s in (-0.5, 0.5):
                rz.append(prof[j] + s * thickness * norm[j])
        for k in range(segments):
            ang = np.linspace(2 * np.pi * k / segments, 2 * np.pi * (k + 1) / segments, steps + 1)
            pts = [[r * np.cos(a), r * np.sin(a), z] for r, z in rz for a in ang]
            pieces.append(moved(hull(np.asarray(pts)), at))
    return pieces


def ring(
    r_in: float,
    r_out: float,
    height: float,
    at: Vec3 = (0, 0, 0),
    axis: str = "z",
    segments: int = 12,
) -> list[trimesh.Trimesh]:
    """An annulus (hollow cylinder) about ``axis`` centred at ``at``, as convex wedges [m]."""
    rm = 0.5 * (r_in + r_out)
    pieces = shell([(rm, -height / 2), (rm, height / 2)], r_out - r_in, segments=segments)
    for p in pieces:
        _orient(p, axis)
        p.apply_translation(at)
    return pieces


def tube(
    centreline: np.ndarray | list,
    radii: np.ndarray | list | float,
    sections: int = 12,
    closed: bool = False,
) -> list[trimesh.Trimesh]:
    """A tube along a polyline as convex frusta with mitred joints (no gaps at bends).

    ``centreline`` (n, 3) [m]; ``radii`` one radius or (n,) radii [m]; ``closed`` joins the
    last point back to the first (a loop).
    """
    c = np.asarray(centreline, dtype=float)
    n = len(c)
    rad = np.broadcast_to(np.asarray(radii, dtype=float), (n,))
    if closed:
        nxt, prv = np.roll(c, -1, axis=0), np.roll(c, 1, axis=0)
        tang = nxt - prv
    else:
        tang = np.gradient(c, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    # Parallel-transported frame so the rings do not twist along the tube.
    ref = np.array([0.0, 0.0, 1.0]) if abs(tang[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(tang[0], ref)
    u /= np.linalg.norm(u)
    frames = []
    for i in range(n):
        u = u - np.dot(u, tang[i]) * tang[i]
        u /= np.linalg.norm(u)
        frames.append((u.copy(), np.cross(tang[i], u)))
    ang = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    rings = [
        c[i] + rad[i] * (np.cos(ang)[:, None] * frames[i][0] + np.sin(ang)[:, None] * frames[i][1])
        for i in range(n)
    ]
    idx = list(range(n)) + ([0] if closed else [])
    return [hull(rings[a], rings[b]) for a, b in itertools.pairwise(idx)]


def arc(radius: float, a0: float, a1: float, n: int, centre: Vec3 = (0, 0, 0)) -> np.ndarray:
    """``n`` points (n, 3) on a circular arc in the xy plane from angle ``a0`` to ``a1`` [rad]."""
    t = np.linspace(a0, a1, n)
    return np.column_stack([radius * np.cos(t), radius * np.sin(t), np.zeros(n)]) + centre


def segment(
    a: Vec3, b: Vec3, r0: float, r1: float | None = None, sections: int = 16
) -> trimesh.Trimesh:
    """A frustum (or cylinder) from point ``a`` radius ``r0`` to point ``b`` radius ``r1`` [m]."""
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return bent_tube(np.vstack([pa, pb]), np.array([r0, r0 if r1 is None else r1]), sections)[0]


def capsule_between(a: Vec3, b: Vec3, r: float, subdivisions: int = 1) -> trimesh.Trimesh:
    """A capsule (hull of two spheres of radius ``r``) from point ``a`` to point ``b`` [m]."""
    return hull(sphere(r, a, subdivisions), sphere(r, b, subdivisions))


def on_sphere(centre: Vec3, r: float, direction: Vec3) -> Vec3:
    """The point at distance ``r`` [m] from ``centre`` along ``direction``."""
    d = np.asarray(direction, dtype=float)
    p = np.asarray(centre, dtype=float) + r * d / np.linalg.norm(d)
    return (float(p[0]), float(p[1]), float(p[2]))


def band(
    r: float, z0: float, z1: float, a0: float, a1: float, thickness: float = 0.002, steps: int = 8
) -> trimesh.Trimesh:
    """A curved strip (label) on a cylinder of radius ``r`` about +z [m], angles ``a0``-``a1`` [rad].

    The strip spans radii r to r + thickness, heights z0 to z1; meant as a visual decal.
    """
    ang = np.linspace(a0, a1, steps + 1)
    pieces = []
    for t0, t1 in itertools.pairwise(ang):
        pts = [
            [rr * np.cos(t), rr * np.sin(t), z]
            for rr in (r, r + thickness)
            for t in (t0, t1)
            for z in (z0, z1)
        ]
        pieces.append(hull(np.asarray(pts)))
    return trimesh.util.concatenate(pieces)


def scaled(mesh: trimesh.Trimesh, factors: Vec3) -> trimesh.Trimesh:
    """A copy of ``mesh`` scaled per axis about the origin."""
    m = mesh.copy()
    m.apply_scale(np.asarray(factors, dtype=float))
    return m


# ----------------------------------------------------------------------------- colours

RGB = tuple[int, int, int]

PALETTE: dict[str, RGB] = {
    "red": (200, 30, 30),
    "orange": (240, 130, 20),
    "yellow": (240, 210, 30),
    "green": (40, 150, 60),
    "blue": (30, 80, 200),
    "purple": (120, 50, 160),
    "pink": (240, 120, 170),
    "brown": (130, 80, 40),
    "black": (30, 30, 30),
    "white": (235, 235, 235),
    "grey": (128, 128, 128),
    "silver": (195, 195, 200),
}


def mix(a: RGB, b: RGB, t: float) -> RGB:
    """Blend of sRGB colours: ``a`` at t = 0, ``b`` at t = 1."""
    return (
        round(a[0] + (b[0] - a[0]) * t),
        round(a[1] + (b[1] - a[1]) * t),
        round(a[2] + (b[2] - a[2]) * t),
    )


def variants(*spec: str | tuple[str, RGB]) -> tuple[Colour, ...]:
    """Colour variants from palette names or (name, rgb) pairs; the first is the most typical."""
    return tuple(Colour(s, PALETTE[s]) if isinstance(s, str) else Colour(s[0], s[1]) for s in spec)
