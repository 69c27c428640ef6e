"""The 2F-85 and the UR5e's wrist as the grasp planner sees them: the URDF's collision
meshes, cut into bands along the approach.

Frames: the grasp frame of ``pipeline.records`` (x the approach, y the closing axis,
z = x × y the binormal), origin at the executor's TCP (``robots.assets``). For each of
``N_OPENINGS`` openings w from 0 to the stroke (the pad faces w apart,
:func:`robots.gripper_geometry.angle_for_width`), every collision mesh from ``wrist_3_link``
to the pads is placed by forward kinematics (pinocchio), its convex hull (what PyBullet
collides) sampled on its surface, and cut into
bands ``BAND`` [m] thick along x. The gripper is symmetric about the closing plane, so a
band keeps, for the side y >= 0 (mirrored for y < 0), the span ``y_lo``..``y_hi`` and the
half extent ``z_half`` of what lies in it. Two bodies are kept apart, to say which part a
point hits: the *fingers* (pads and inner fingers, which travel with the pads) and the
*linkage* (knuckles, outer fingers, the gripper's base, the coupling, the wrist).

``tip`` is the x of the pads' far ends at each opening (the pads move forward as the
gripper closes, 12 mm past the TCP open, 26 mm shut), ``pad_back`` the x of their near
ends. :func:`build_envelope` makes the tables from the URDF the executor simulates (a
few seconds); the package ships them (``pipeline/data/gripper_envelope.npz``, written by
:func:`write_envelope`) and a test checks they match a fresh build.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

BAND = 0.002
"""Thickness [m] of a band along the approach."""
N_OPENINGS = 86
"""Openings in the tables, 0 to the stroke (1 mm apart for the 85 mm stroke)."""
SAMPLES_PER_MESH = 2000
"""Surface samples per collision mesh (with its vertices)."""
REACH_BACK = 0.22
"""How far back [m] along the approach from the TCP the tables go (the wrist's far side)."""
FINGER_LINKS = ("left_inner_finger", "left_inner_finger_pad", "right_inner_finger",
                "right_inner_finger_pad")


@dataclass(frozen=True)
class BandTable:
    """One body's bands: ``y_lo``, ``y_hi``, ``z_half`` (openings, bands) [m]; an empty
    band has ``y_lo`` = +inf, ``y_hi`` = -inf, ``z_half`` = -inf."""

    y_lo: np.ndarray
    y_hi: np.ndarray
    z_half: np.ndarray

    def grown(self, bands: int) -> BandTable:
        """Each band also covering its ``bands`` neighbours on either side (a margin along
        the approach)."""
        if bands <= 0:
            return self
        n = self.y_lo.shape[1]
        lo, hi, zh = self.y_lo.copy(), self.y_hi.copy(), self.z_half.copy()
        for s in range(1, bands + 1):
            for a, b in ((slice(s, n), slice(0, n - s)), (slice(0, n - s), slice(s, n))):
                lo[:, a] = np.minimum(lo[:, a], self.y_lo[:, b])
                hi[:, a] = np.maximum(hi[:, a], self.y_hi[:, b])
                zh[:, a] = np.maximum(zh[:, a], self.z_half[:, b])
        return BandTable(lo, hi, zh)

    def swept(self, bands: int) -> BandTable:
        """What the body passes through while it advances the last ``bands`` bands along
        the approach: band b also covers bands b+1..b+``bands`` (the body is behind a point
        before it reaches it)."""
        n = self.y_lo.shape[1]
        lo, hi, zh = self.y_lo.copy(), self.y_hi.copy(), self.z_half.copy()
        for s in range(1, bands + 1):
            lo[:, :n - s] = np.minimum(lo[:, :n - s], self.y_lo[:, s:])
            hi[:, :n - s] = np.maximum(hi[:, :n - s], self.y_hi[:, s:])
            zh[:, :n - s] = np.maximum(zh[:, :n - s], self.z_half[:, s:])
        return BandTable(lo, hi, zh)

    def contains(self, opening: np.ndarray, band: np.ndarray, ay: np.ndarray, az: np.ndarray,
                 margin: float) -> np.ndarray:
        """Whether points at |y| ``ay``, |z| ``az`` in band indices ``band`` (-1 or past
        the end: outside) lie in the body at opening indices ``opening``, grown by
        ``margin`` [m] across the approach."""
        n = self.y_lo.shape[1]
        ok = (band >= 0) & (band < n)
        b = np.clip(band, 0, n - 1)
        return (ok & (ay >= self.y_lo[opening, b] - margin) & (ay <= self.y_hi[opening, b] + margin)
                & (az <= self.z_half[opening, b] + margin))


@dataclass(frozen=True)
class GripperEnvelope:
    """The banded gripper (see the module doc). ``openings`` (W,) [m]; band b covers
    x in [``x0`` + b ``band``, ``x0`` + (b+1) ``band``); ``tip``, ``pad_back`` (W,) [m];
    ``pad_half`` half the pads' width across the closing plane [m]."""

    openings: np.ndarray
    x0: float
    band: float
    tip: np.ndarray
    pad_back: np.ndarray
    pad_half: float
    fingers: BandTable
    linkage: BandTable
    _zones: dict[tuple[float, ...], tuple[np.ndarray, ...]] = field(
        default_factory=dict, init=False, repr=False, compare=False)
    _bodies: dict[tuple[float, float], tuple[BandTable, BandTable]] = field(
        default_factory=dict, init=False, repr=False, compare=False)

    def opening_index(self, width: np.ndarray | float) -> np.ndarray:
        """Index of the table opening nearest ``width`` [m] (clipped to the stroke)."""
        w = np.asarray(width, dtype=float)
        step = self.openings[1] - self.openings[0]
        return np.clip(np.rint(w / step), 0, len(self.openings) - 1).astype(np.int64)

    def band_index(self, x: np.ndarray) -> np.ndarray:
        return np.floor((np.asarray(x) - self.x0) / self.band).astype(np.int64)

    def tip_offset(self, width: np.ndarray | float) -> np.ndarray:
        """x [m] of the pads' far ends at opening ``width`` (interpolated)."""
        return np.interp(np.asarray(width, dtype=float), self.openings, self.tip)

    def zones(self, edges: tuple[float, ...]) -> tuple[np.ndarray, ...]:
        """The whole body (fingers and linkage) merged over zones back from the
        fingertips: zone j spans ``edges[j]``..``edges[j+1]`` [m] behind the tip. Returns
        ``y_lo``, ``y_hi``, ``z_half`` and ``front`` (W, J): the zone's span across the
        closing plane per side, its half extent along the binormal, and the x [m] of its
        front (its end nearest the tip). Empty zones have ``y_lo`` > ``y_hi``."""
        key = tuple(map(float, edges))
        if key not in self._zones:
            n_w, n_b = self.fingers.y_lo.shape
            x_mid = self.x0 + (np.arange(n_b) + 0.5) * self.band
            lo = np.minimum(self.fingers.y_lo, self.linkage.y_lo)
            hi = np.maximum(self.fingers.y_hi, self.linkage.y_hi)
            zh = np.maximum(self.fingers.z_half, self.linkage.z_half)
            out = np.zeros((4, n_w, len(edges) - 1))
            for j, (near, far) in enumerate(itertools.pairwise(edges)):
                back = self.tip[:, None] - x_mid[None, :]  # distance behind the tip
                sel = (back >= near) & (back < far)
                out[0, :, j] = np.where(sel, lo, np.inf).min(axis=1)
                out[1, :, j] = np.where(sel, hi, -np.inf).max(axis=1)
                out[2, :, j] = np.maximum(np.where(sel, zh, 0.0).max(axis=1), 0.0)
                out[3, :, j] = self.tip - near
            self._zones[key] = tuple(out)
        return self._zones[key]

    def bodies(self, margin: float, sweep: float) -> tuple[BandTable, BandTable]:
        """(fingers, linkage and sweep): the fingers grown by ``margin`` [m] along the
        approach; everything the gripper passes through in its last ``sweep`` [m] of
        approach, fingers included, grown likewise. Kept per (margin, sweep)."""
        key = (float(margin), float(sweep))
        if key not in self._bodies:
            grow = int(np.ceil(margin / self.band))
            both = BandTable(np.minimum(self.fingers.y_lo, self.linkage.y_lo),
                             np.maximum(self.fingers.y_hi, self.linkage.y_hi),
                             np.maximum(self.fingers.z_half, self.linkage.z_half))
            steps = int(np.ceil(sweep / self.band))
            self._bodies[key] = (self.fingers.grown(grow), both.swept(steps).grown(grow))
        return self._bodies[key]


def _sample(mesh: object, count: int, seed: int) -> np.ndarray:
    """Points on the convex hull of ``mesh`` (PyBullet collides a URDF mesh as its hull):
    its vertices and ``count`` seeded surface samples."""
    import trimesh

    assert isinstance(mesh, trimesh.Trimesh)
    hull = mesh.convex_hull
    pts, _ = trimesh.sample.sample_surface(hull, count, seed=seed)
    return np.concatenate([np.asarray(hull.vertices), pts])


ENVELOPE_FILE = Path(__file__).resolve().parent.parent / "data" / "gripper_envelope.npz"
_TABLE_FIELDS = ("y_lo", "y_hi", "z_half")


@functools.cache
def gripper_envelope() -> GripperEnvelope:
    """The shipped tables (:data:`ENVELOPE_FILE`), read once per process."""
    with np.load(ENVELOPE_FILE) as f:
        body = {part: BandTable(*(f[f"{part}_{k}"].astype(float) for k in _TABLE_FIELDS))
                for part in ("fingers", "linkage")}
        return GripperEnvelope(f["openings"].astype(float), float(f["x0"]), float(f["band"]),
                               f["tip"].astype(float), f["pad_back"].astype(float),
                               float(f["pad_half"]), body["fingers"], body["linkage"])


def write_envelope(path: Path = ENVELOPE_FILE) -> Path:
    """Build the tables from the URDF and write them to ``path`` (float64, compressed)."""
    e = build_envelope()
    arrays = {"openings": e.openings, "x0": e.x0, "band": e.band, "tip": e.tip,
              "pad_back": e.pad_back, "pad_half": e.pad_half}
    for part in ("fingers", "linkage"):
        table = getattr(e, part)
        arrays.update({f"{part}_{k}": getattr(table, k) for k in _TABLE_FIELDS})
    np.savez_compressed(path, **arrays)
    return path


def build_envelope() -> GripperEnvelope:
    """The executor's gripper and wrist, banded from its URDF (see the module doc)."""
    import pinocchio as pin
    import yourdfpy

    from pipeline.records import R_GRASPNET_TCP
    from robots.assets import (
        TCP_LINK,
        combined_urdf_path,
        combined_urdf_string,
        gripper_joint_positions,
    )
    from robots.gripper_geometry import angle_for_width, width_for_angle

    urdf = yourdfpy.URDF.load(str(combined_urdf_path()), build_scene_graph=False,
                              load_meshes=False, build_collision_scene_graph=True,
                              load_collision_meshes=True)
    scene = urdf.collision_scene
    keep = _links_from_wrist(urdf)
    model = pin.buildModelFromXML(combined_urdf_string())
    data = model.createData()
    meshes = []  # (link frame id, is a finger, is a pad, points in the link frame)
    for k, node in enumerate(scene.graph.nodes_geometry):
        link = scene.graph.transforms.parents.get(node)
        if link not in keep:
            continue
        T_link_node = np.linalg.inv(urdf.get_transform(link, collision_geometry=True)) \
            @ scene.graph[node][0]
        pts = _sample(scene.geometry[scene.graph[node][1]], SAMPLES_PER_MESH, k)
        meshes.append((model.getFrameId(link), link in FINGER_LINKS, link.endswith("_pad"),
                       pts @ T_link_node[:3, :3].T + T_link_node[:3, 3]))
    tcp = model.getFrameId(TCP_LINK)
    stroke = width_for_angle(0.0)
    openings = np.linspace(0.0, stroke, N_OPENINGS)
    n_bands = int(np.ceil((REACH_BACK + 0.04) / BAND))
    x0 = -REACH_BACK
    shape = (N_OPENINGS, n_bands)
    tables = {part: (np.full(shape, np.inf), np.full(shape, -np.inf), np.full(shape, -np.inf))
              for part in (True, False)}
    tip, pad_back = np.zeros(N_OPENINGS), np.zeros(N_OPENINGS)
    pad_half = 0.0
    for i, w in enumerate(openings):
        q = pin.neutral(model)
        for name, v in gripper_joint_positions(angle_for_width(w)).items():
            q[model.joints[model.getJointId(name)].idx_q] = v
        pin.framesForwardKinematics(model, data, q)
        T_grasp_base = np.linalg.inv(data.oMf[tcp].homogeneous)
        T_grasp_base[:3] = R_GRASPNET_TCP @ T_grasp_base[:3]  # tcp axes to grasp axes
        pad_x = []
        for frame, is_finger, is_pad, pts in meshes:
            T = T_grasp_base @ data.oMf[frame].homogeneous
            p = pts @ T[:3, :3].T + T[:3, 3]
            if is_pad:
                pad_x.append(p[:, 0])
                pad_half = max(pad_half, float(np.abs(p[:, 2]).max()))
            # a hull with points on both sides of the closing plane in a band spans it
            # there (it is convex): |y| from 0
            b = np.floor((p[:, 0] - x0) / BAND).astype(np.int64)
            lo, hi, zh = tables[is_finger]
            ok = (b >= 0) & (b < n_bands)
            y_min = np.full(n_bands, np.inf)
            y_max = np.full(n_bands, -np.inf)
            np.minimum.at(y_min, b[ok], p[ok, 1])
            np.maximum.at(y_max, b[ok], p[ok, 1])
            a_min = np.full(n_bands, np.inf)
            np.minimum.at(a_min, b[ok], np.abs(p[ok, 1]))
            a_min[(y_min < 0) & (y_max > 0)] = 0.0
            lo[i] = np.minimum(lo[i], a_min)
            far = np.where(np.isfinite(y_min), np.maximum(-y_min, y_max), -np.inf)
            hi[i] = np.maximum(hi[i], far)
            z_max = np.full(n_bands, -np.inf)
            np.maximum.at(z_max, b[ok], np.abs(p[ok, 2]))
            zh[i] = np.maximum(zh[i], z_max)
        xs = np.concatenate(pad_x)
        tip[i], pad_back[i] = xs.max(), xs.min()
    return GripperEnvelope(openings, x0, BAND, tip, pad_back, pad_half,
                           BandTable(*tables[True]), BandTable(*tables[False]))


def _links_from_wrist(urdf: object) -> set[str]:
    """The links at or below ``wrist_3_link`` in the URDF's tree."""
    children: dict[str, list[str]] = {}
    for j in urdf.robot.joints:  # type: ignore[attr-defined]
        children.setdefault(j.parent, []).append(j.child)
    out, todo = set(), ["wrist_3_link"]
    while todo:
        link = todo.pop()
        out.add(link)
        todo.extend(children.get(link, []))
    return out
