"""PyBullet world of the bin: static workcell, dynamic catalog objects, settling, contacts.

Quaternions are (w, x, y, z) everywhere in this code; ``scenes.transforms.wxyz_to_xyzw``
/ ``xyzw_to_wxyz`` are the only conversions to PyBullet's (x, y, z, w).

An object is one multibody: its first convex collision piece is the base, the others are
links on fixed joints, all link frames coincident with the object frame. PyBullet reports
a base pose at the base's centre of mass; ``object_pose`` converts to the object frame.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from scenes.bullet import direct_client, pybullet
from scenes.catalog import ObjectModel
from scenes.transforms import (
    matrix_to_quat_wxyz,
    pose_to_matrix,
    wxyz_to_xyzw,
    xyzw_to_wxyz,
)
from scenes.workcell import Bin, Workcell

TIMESTEP = 1.0 / 240.0
SUBSTEPS = 4
SCENERY_FRICTION = 0.5
ROLLING_FRICTION = 1e-4
SPINNING_FRICTION = 1e-4
ANGULAR_DAMPING = 0.1  # PyBullet's default is 0.04; a little more ends rocking sooner


def random_quaternion(rng: np.random.Generator) -> np.ndarray:
    """Uniformly random unit quaternion (w, x, y, z) (Shoemake's method)."""
    u1, u2, u3 = rng.random(3)
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    q = np.array([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
                  b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)])  # x y z w
    return np.array([q[3], q[0], q[1], q[2]])


@dataclass(frozen=True)
class Contact:
    """A contact between bodies: ``upper`` rests on ``lower`` when ``normal_z`` (the contact
    normal pointing from lower to upper, world z component) is large. Instance ids; 0 is
    the workcell."""

    upper: int
    lower: int
    normal_z: float
    force: float


class BinPhysics:
    """A headless PyBullet world holding the workcell and the objects of one scene."""

    def __init__(self, workcell: Workcell, timestep: float = TIMESTEP, substeps: int = SUBSTEPS,
                 rolling_friction: float = ROLLING_FRICTION, angular_damping: float = ANGULAR_DAMPING):
        self.workcell = workcell
        self.client = direct_client()
        self.client.setGravity(0, 0, -9.81)
        self.client.setPhysicsEngineParameter(fixedTimeStep=timestep, numSubSteps=substeps,
                                              deterministicOverlappingPairs=1)
        self.timestep = timestep
        self.rolling_friction = rolling_friction
        self.angular_damping = angular_damping
        self.scenery: list[int] = []
        self.bodies: dict[int, int] = {}  # instance id -> body id
        self._T_obj_inertial: dict[int, np.ndarray] = {}  # PyBullet's base frame in ours
        self._build_workcell()

    def close(self) -> None:
        if self.client is not None:
            self.client.disconnect()
            self.client = None  # type: ignore[assignment]

    def __enter__(self) -> BinPhysics:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ building

    def _build_workcell(self) -> None:
        c = self.client
        boxes = [self.workcell.table_box()]
        for b in (self.workcell.red_bin, self.workcell.blue_bin):
            boxes.extend(b.boxes())
        for centre, ext in boxes:
            shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=(ext / 2).tolist())
            body = c.createMultiBody(0.0, shape, basePosition=centre.tolist())
            c.changeDynamics(body, -1, lateralFriction=SCENERY_FRICTION)
            self.scenery.append(body)

    def add_guard_walls(self, b: Bin, height: float) -> list[int]:
        """Invisible walls on top of bin ``b``'s walls up to ``height`` [m] above its floor
        (collision only), to keep dropped objects from bouncing out. Returns body ids."""
        out = []
        for centre, ext in b.boxes()[1:]:
            ext = ext.copy()
            c = centre.copy()
            c[2] = b.floor_z + b.wall_height + (height - b.wall_height) / 2
            ext[2] = height - b.wall_height
            shape = self.client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=(ext / 2).tolist())
            out.append(self.client.createMultiBody(0.0, shape, basePosition=c.tolist()))
        return out

    def add_object(self, instance: int, model: ObjectModel, position: np.ndarray,
                   q_wxyz: np.ndarray) -> int:
        """Add ``model`` as instance ``instance`` with its object frame at the given pose.

        One rigid body with a compound of the model's convex pieces, mass at the object
        origin (its centre of mass) and the inertia tensor of the pieces, in principal axes.
        """
        c = self.client
        shape = c.createCollisionShape(pybullet.GEOM_MESH, fileName=hull_file(model))
        inertia, R_obj_inertial = principal_inertia(model)
        q_inertial = matrix_to_quat_wxyz(R_obj_inertial)
        T_obj_inertial = pose_to_matrix(np.zeros(3), q_inertial)
        body = c.createMultiBody(
            baseMass=model.mass, baseCollisionShapeIndex=shape,
            basePosition=np.asarray(position, float).tolist(), baseOrientation=wxyz_to_xyzw(q_wxyz).tolist(),
            baseInertialFramePosition=[0, 0, 0], baseInertialFrameOrientation=wxyz_to_xyzw(q_inertial).tolist())
        c.changeDynamics(body, -1, lateralFriction=model.friction, localInertiaDiagonal=inertia.tolist(),
                         rollingFriction=self.rolling_friction, spinningFriction=SPINNING_FRICTION,
                         angularDamping=self.angular_damping)
        self.bodies[instance] = body
        self._T_obj_inertial[instance] = T_obj_inertial
        return body

    def remove_object(self, instance: int) -> None:
        self.client.removeBody(self.bodies.pop(instance))
        self._T_obj_inertial.pop(instance)

    # ------------------------------------------------------------------ state

    def object_pose(self, instance: int) -> tuple[np.ndarray, np.ndarray]:
        """World position [m] and quaternion (w, x, y, z) of the object frame."""
        p, q = self.client.getBasePositionAndOrientation(self.bodies[instance])
        T = pose_to_matrix(np.asarray(p), xyzw_to_wxyz(q)) @ np.linalg.inv(self._T_obj_inertial[instance])
        return T[:3, 3].copy(), matrix_to_quat_wxyz(T[:3, :3])

    def set_object_pose(self, instance: int, position: np.ndarray, q_wxyz: np.ndarray) -> None:
        """Teleport the object frame to a pose, zero velocity."""
        T = pose_to_matrix(np.asarray(position, float), q_wxyz) @ self._T_obj_inertial[instance]
        body = self.bodies[instance]
        self.client.resetBasePositionAndOrientation(body, T[:3, 3].tolist(),
                                                    wxyz_to_xyzw(matrix_to_quat_wxyz(T[:3, :3])).tolist())
        self.client.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0])

    def max_speed(self) -> tuple[float, float]:
        """Largest linear [m/s] and angular [rad/s] speed over all objects."""
        lin, ang = 0.0, 0.0
        for body in self.bodies.values():
            v, w = self.client.getBaseVelocity(body)
            lin, ang = max(lin, float(np.linalg.norm(v))), max(ang, float(np.linalg.norm(w)))
        return lin, ang

    def step(self, seconds: float) -> None:
        for _ in range(max(1, round(seconds / self.timestep))):
            self.client.stepSimulation()

    def settle(self, max_seconds: float = 4.0, max_move: float = 0.001, max_turn: float = 0.01,
               check_every: float = 0.1, calm_checks: int = 2) -> float:
        """Simulate until every object is at rest or ``max_seconds`` [s] pass.

        At rest: over each of ``calm_checks`` consecutive windows of ``check_every`` [s],
        no object moved more than ``max_move`` [m] nor turned more than ``max_turn`` [rad]
        (displacement, not instantaneous speed, which contact jitter makes noisy).
        Returns the simulated seconds; ``inf`` if the objects never came to rest."""
        t, calm = 0.0, 0
        last = {i: self.object_pose(i) for i in self.bodies}
        while t < max_seconds:
            self.step(check_every)
            t += check_every
            now = {i: self.object_pose(i) for i in self.bodies}
            moving = any(np.linalg.norm(now[i][0] - last[i][0]) > max_move
                         or _angle_between(now[i][1], last[i][1]) > max_turn for i in now)
            calm = 0 if moving else calm + 1
            last = now
            if calm >= calm_checks:
                return t
        return float("inf")

    def contacts(self, min_force: float = 1e-4) -> list[Contact]:
        """Contacts of every object with objects and scenery, one per touching pair
        (the one with the largest force)."""
        c = self.client
        body_to_inst = {b: i for i, b in self.bodies.items()}
        best: dict[tuple[int, int], Contact] = {}
        for inst, body in self.bodies.items():
            for cp in c.getContactPoints(bodyA=body):
                other = body_to_inst.get(cp[2], 0)
                if other == inst:
                    continue
                force, normal_on_b = cp[9], np.asarray(cp[7])  # normal points from B to A
                if force < min_force:
                    continue
                nz = float(normal_on_b[2])
                upper, lower = (inst, other) if nz >= 0 else (other, inst)
                key = (upper, lower)
                if key not in best or best[key].force < force:
                    best[key] = Contact(upper, lower, abs(nz), float(force))
        return list(best.values())


def _angle_between(q1: np.ndarray, q2: np.ndarray) -> float:
    """Rotation angle [rad] between two unit quaternions (w, x, y, z)."""
    return float(2 * np.arccos(min(1.0, abs(float(np.dot(q1, q2))))))


def principal_inertia(model: ObjectModel) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments [kg m^2] (3,) and axes (3, 3), columns in the object frame, of
    the model's convex pieces at uniform density (overlaps counted once per piece)."""
    hulls = [trimesh.convex.convex_hull(v) for v in model.collision_parts]
    volume = sum(h.volume for h in hulls)
    density = model.mass / volume
    inertia = np.zeros((3, 3))
    for h in hulls:
        # moment_inertia is about the piece's own centre of mass at unit density
        d = h.center_mass
        inertia += density * (h.moment_inertia + h.volume * (np.dot(d, d) * np.eye(3) - np.outer(d, d)))
    moments, axes = np.linalg.eigh(inertia)
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1
    return np.maximum(moments, 1e-9), axes


MAX_SHAPE_ARRAY = 16
"""PyBullet's ``createCollisionShapeArray`` keeps only the first 16 shapes (its
``MAX_COMPOUND_COLLISION_SHAPES``) and drops the rest without a word; an OBJ file with one
object per piece has no such limit: PyBullet makes a compound of one convex hull per object."""


def hull_file(model: ObjectModel) -> str:
    """One OBJ file holding each of the model's convex pieces as its own object (``o``), so
    that PyBullet loads it as a compound of convex hulls (every piece, however many; see
    :data:`MAX_SHAPE_ARRAY`); cached by content under the system temp folder."""
    folder = Path(tempfile.gettempdir()) / f"freegrasp-hulls-{os.getuid()}"
    folder.mkdir(exist_ok=True)
    digest = hashlib.sha1()
    for v in model.collision_parts:
        digest.update(np.ascontiguousarray(v, dtype=np.float64).tobytes())
    path = folder / f"{digest.hexdigest()[:20]}.obj"
    if not path.exists():
        lines, first = [], 1
        for k, v in enumerate(model.collision_parts):
            hull = trimesh.convex.convex_hull(np.asarray(v, dtype=np.float64))
            lines.append(f"o piece{k}\n")
            lines += [f"v {x:.7f} {y:.7f} {z:.7f}\n" for x, y, z in hull.vertices]
            lines += [f"f {a + first} {b + first} {c + first}\n" for a, b, c in hull.faces]
            first += len(hull.vertices)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text("".join(lines))
        os.replace(tmp, path)
    return str(path)
