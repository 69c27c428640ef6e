"""The simulated world for the pipeline: a bin scene, the UR5e + 2F-85, a camera.

``SimWorld`` loads a :class:`scenes.generate.Scene` (generated, or read from a dataset folder
by :func:`scenes.scene_store.load_scene`) into a headless PyBullet world
(:class:`scenes.physics.BinPhysics`: table, red and blue bins, the scene's objects; 1/240 s
steps with 4 substeps, :data:`SOLVER_ITERATIONS` solver iterations) and adds the robot, its
base fixed at the world origin.

Parking and the camera: the renderer of :func:`scenes.views.observe` draws the workcell and
the objects only, never the robot. Between motions the arm rests at :data:`PARK_Q`, above
the blue bin and out of the top-down camera's view (the tests check the default 640 x 480 and
the D415 presets), so an observation is what a real camera would see with the arm parked;
:meth:`SimWorld.arm_in_view` checks it for any camera. ``observe()`` renders the objects at
their *current* simulated poses.

Threads: every method takes one lock, so a pick running in a worker thread and an
``observe()`` from another wait for each other (PyBullet clients are not thread-safe); only
the ``stop`` event of :meth:`SimWorld.pick_and_place` is meant to be set from elsewhere.

Frames: world = robot base, z up, table top at z = 0 (see :mod:`scenes.workcell`). Poses are
4x4 ``T_world_x`` [m]; quaternions wxyz.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robots.assets import ARM_JOINT_NAMES, GRIPPER_OPEN, combined_urdf_path
from robots.collision import CollisionChecker
from robots.executor import Executor, JointState, JointStateCallback
from robots.gripper import Gripper2F85
from robots.kinematics import ArmKinematics
from robots.pick import PickOutcome, go_home, pick_and_place
from robots.pick_plan import PARK_Q, PickConfig
from robots.pick_preview import PickPreview, preview_pick
from robots.push import PushConfig, PushOutcome, push_object
from robots.timing import CycleClock
from scenes.bullet import pybullet
from scenes.camera import Camera
from scenes.catalog import ObjectModel
from scenes.errors import FreeGraspError
from scenes.generate import Pose, Scene, generate_scene
from scenes.physics import BinPhysics
from scenes.scene_store import load_scene
from scenes.transforms import pose_to_matrix
from scenes.views import Observation, default_camera, observe
from scenes.workcell import Bin

Array = NDArray[np.float64]


SOLVER_ITERATIONS = 300
"""PyBullet solver iterations per substep (default 50). With 50, a 20 N pinch of a light
object (a 8 g pen) sank 3.4 mm into it and squeezed it out; with 150, under 0.7 mm, but a
7 g, 19 mm die pinched face to face still turned between the pads during the lift in 2 of
20 benchmark seeds (the contact impulses had not converged); with 300, 20 of 20 held
(``freegrasp bench pick --classes dice``), wall/sim 0.55 instead of 0.36."""
SOLVER_RESIDUAL = 1e-5
"""The solver stops iterating a substep once its residual (squared impulse change per
iteration) falls below this (PyBullet's default 1e-7 is never reached in a full bin, so
every substep ran all :data:`SOLVER_ITERATIONS`): a 20-object bin ticks 3.8x faster, and
a pinch that has not converged still gets every iteration."""
IN_BIN_HEIGHT = 0.15
"""Highest an object's centre may be above a bin's floor [m] to count as in the bin."""


class SimWorld:
    """A headless simulated bin-picking cell.

    Args:
        scene: the scene to load (None: an empty bin).
        camera: the observation camera (default: :func:`scenes.views.default_camera`).
        config: motion and grasp settings of :meth:`pick_and_place`.
        settle: simulate up to this many seconds [s] after loading so that objects placed
            by hand (or settled by another simulator) come to rest; 0 keeps the poses as given.
    """

    def __init__(self, scene: Scene | None = None, camera: Camera | None = None,
                 config: PickConfig | None = None, settle: float = 1.0) -> None:
        self.config = config or PickConfig()
        self._settle = float(settle)
        self.scene: Scene = scene if scene is not None else Scene(0, (), {})
        self.camera = camera or default_camera(self.scene.workcell)
        self.workcell = self.scene.workcell
        self.sim = BinPhysics(self.workcell)
        c = self.sim.client
        self.client = c
        c.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS,
                                    solverResidualThreshold=SOLVER_RESIDUAL)
        self.robot = c.loadURDF(str(combined_urdf_path()), basePosition=[0, 0, 0],
                                useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        joints = {c.getJointInfo(self.robot, j)[1].decode(): j
                  for j in range(c.getNumJoints(self.robot))}
        self.arm_joints = [joints[n] for n in ARM_JOINT_NAMES]
        self.gripper = Gripper2F85(c, self.robot)
        self.kin = ArmKinematics()
        self.executor = Executor(c, self.robot, self.arm_joints, self.gripper, self.sim.timestep,
                                 stream_every=max(1, round(1.0 / (self.config.stream_hz
                                                                  * self.sim.timestep))))
        self._scenery_names = self._name_scenery()
        self.checker = CollisionChecker(c, self.robot, {}, margin=0.0)
        self.clock = CycleClock()  # physics, planning and check seconds of every pick
        self.executor.clock = self.checker.clock = self.clock
        self._models: dict[int, ObjectModel] = {}
        self._lock = threading.RLock()
        self._loads = 0  # reloads and removals, for :attr:`revision`
        self._load_objects()

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_folder(cls, folder: str | Path, **kw: object) -> SimWorld:
        """Load a dataset scene folder (``scene.json``); observe through its first camera."""
        scene, cams = load_scene(Path(folder))
        kw.setdefault("camera", cams[0] if cams else None)
        return cls(scene, **kw)  # type: ignore[arg-type]

    @classmethod
    def generated(cls, seed: int, n_objects: int | None = None, **kw: object) -> SimWorld:
        """Generate the scene of ``seed`` (:func:`scenes.generate.generate_scene`) and load it."""
        return cls(generate_scene(seed, n_objects=n_objects), **kw)  # type: ignore[arg-type]

    def _name_scenery(self) -> dict[int, str]:
        names = ["table"]
        for b in (self.workcell.red_bin, self.workcell.blue_bin):
            names += [f"{b.name} floor"] + [f"{b.name} wall" for _ in b.boxes()[1:]]
        return dict(zip(self.sim.scenery, names))

    def _load_objects(self) -> None:
        for o in self.scene.objects:
            model = o.model()
            pose = self.scene.poses[o.instance]
            self.sim.add_object(o.instance, model, np.asarray(pose.position),
                                np.asarray(pose.quaternion))
            self._models[o.instance] = model
        self.executor.time = 0.0
        self.executor.ticks = 0
        self.executor.teleport(PARK_Q)
        self.gripper.reset(GRIPPER_OPEN)
        # collision filtering: the fixed base sits on the table
        table = self.sim.scenery[0]
        for link in (-1, 0):
            self.client.setCollisionFilterPair(self.robot, table, link, -1, 0)
        self._sync_checker()
        if self._settle > 0 and self.scene.objects:
            self.executor.wait(self._settle, "settle")
        self.executor.ticks = 0
        self.executor.time = 0.0
        self.executor.phase = "idle"

    def _sync_checker(self) -> None:
        obstacles = dict(self._scenery_names)
        for i, body in self.sim.bodies.items():
            obstacles[body] = f"object {i} ({self._models[i].class_name})"
        self.checker.set_obstacles(obstacles)
        self.checker.ignored = set()
        self.checker.detach()

    def close(self) -> None:
        """Disconnect the PyBullet client."""
        self.sim.close()

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ state

    @property
    def sim_time(self) -> float:
        """Simulated time [s] since loading or the last :meth:`reset`."""
        return self.executor.time

    @property
    def revision(self) -> tuple[int, float]:
        """Changes whenever the world may have: a reload or removal of objects, or any
        simulated time (the only way anything moves). A plan made at one revision holds
        while it is unchanged (:meth:`plan_pick`)."""
        return (self._loads, round(self.sim_time, 9))

    def reset(self) -> None:
        """Back to the loaded scene: objects at their loaded poses, arm parked, gripper open."""
        with self._lock:
            self._loads += 1
            for i in list(self.sim.bodies):
                self.sim.remove_object(i)
            self._models.clear()
            self._load_objects()

    @property
    def bodies(self) -> dict[int, int]:
        """The objects present: instance id -> PyBullet body id."""
        return self.sim.bodies

    def object_ids(self) -> tuple[int, ...]:
        """Instance ids of the objects in the world (in either bin or anywhere)."""
        return tuple(sorted(self.sim.bodies))

    def model(self, instance: int) -> ObjectModel:
        """The catalog model (mesh, collision pieces, mass, friction) of an object."""
        self._require(instance)
        return self._models[instance]

    def body(self, instance: int) -> int:
        """PyBullet body id of an object."""
        self._require(instance)
        return self.sim.bodies[instance]

    def instance_of_body(self, body: int) -> int | None:
        for i, b in self.sim.bodies.items():
            if b == body:
                return i
        return None

    def _require(self, instance: int) -> None:
        if instance not in self.sim.bodies:
            raise FreeGraspError(f"no object {instance} in the world; present: "
                                 f"{list(self.object_ids())}")

    def object_pose(self, instance: int) -> Array:
        """``T_world_obj`` (4, 4) of an object (its catalog frame, origin at its centre of mass)."""
        self._require(instance)
        p, q = self.sim.object_pose(instance)
        return pose_to_matrix(p, q)

    def in_blue_bin(self, instance: int) -> bool:
        """Whether the object's centre lies inside the blue bin: within its inner footprint and
        at most :data:`IN_BIN_HEIGHT` above its floor (a tall object may stand in it)."""
        return _in_bin(self.workcell.blue_bin, self.object_pose(instance)[:3, 3])

    def in_red_bin(self, instance: int) -> bool:
        """Whether the object's centre lies inside the red bin."""
        return _in_bin(self.workcell.red_bin, self.object_pose(instance)[:3, 3])

    def remove_object(self, instance: int) -> None:
        """Take an object out of the world (it is not in later observations)."""
        with self._lock:
            self._require(instance)
            self._loads += 1
            self.sim.remove_object(instance)
            self._models.pop(instance)
            self._sync_checker()

    def joint_state(self) -> JointState:
        """The robot's current joint state."""
        return self.executor.joint_state()

    def current_scene(self) -> Scene:
        """A :class:`Scene` of the objects present, at their current poses."""
        specs = tuple(o for o in self.scene.objects if o.instance in self.sim.bodies)
        poses = {}
        for o in specs:
            p, q = self.sim.object_pose(o.instance)
            poses[o.instance] = Pose(tuple(float(v) for v in p), tuple(float(v) for v in q))
        return Scene(self.scene.seed, specs, poses, tuple(self.sim.contacts()),
                     self.scene.attempts, self.scene.settle_time, self.workcell)

    # ------------------------------------------------------------------ camera

    def observe(self, camera: Camera | None = None) -> Observation:
        """Render the current scene (objects at their simulated poses; the arm is not drawn
        and is parked out of view between motions) with its ground truth."""
        with self._lock:
            scene = self.current_scene()
        return Observation.from_view(observe(scene, camera or self.camera))

    def arm_in_view(self, camera: Camera | None = None, pad_px: float = 0.0) -> bool:
        """Whether any corner of any robot link's bounding box projects into the image
        (grown by ``pad_px`` pixels) in front of ``camera``."""
        cam = camera or self.camera
        k = cam.intrinsics
        for link in range(-1, self.client.getNumJoints(self.robot)):
            lo, hi = (np.asarray(v) for v in self.client.getAABB(self.robot, link))
            corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                                for z in (lo[2], hi[2])])
            uv, depth = cam.project(corners)
            inside = ((depth > 0) & (uv[:, 0] >= -pad_px) & (uv[:, 0] < k.width + pad_px)
                      & (uv[:, 1] >= -pad_px) & (uv[:, 1] < k.height + pad_px))
            if bool(inside.any()):
                return True
        return False

    # ------------------------------------------------------------------ motion

    def plan_pick(self, T_world_tcp: ArrayLike, width: float | None = None,
                  expected: int | None = None) -> PickPreview:
        """Check and plan the pick of :meth:`pick_and_place` without moving anything (the
        preview of :mod:`robots.pick_preview`); pass it back as ``plan`` to run it."""
        with self._lock:
            return preview_pick(self, T_world_tcp, width, expected, self.revision)

    def pick_and_place(self, T_world_tcp: ArrayLike, width: float | None = None,
                       expected: int | None = None,
                       on_joint_state: JointStateCallback | None = None,
                       stop: threading.Event | None = None,
                       plan: PickPreview | None = None) -> PickOutcome:
        """Pick with the grasp ``T_world_tcp`` and drop the object in the blue bin.

        See :func:`robots.pick.pick_and_place` for the grasp convention (tcp z = approach,
        x = closing direction, origin between the pads), the motion, the outcome, and how
        a ``plan`` from :meth:`plan_pick` is run.
        """
        with self._lock:
            return pick_and_place(self, T_world_tcp, width, expected, on_joint_state, stop,
                                  plan)

    def push(self, start: ArrayLike, end: ArrayLike, yaw: float | None = None,
             lean: float = 0.0, expected: int | None = None, config: PushConfig | None = None,
             on_joint_state: JointStateCallback | None = None,
             stop: threading.Event | None = None) -> PushOutcome:
        """Drag an object with the closed gripper's pads from ``start`` to ``end``; see
        :func:`robots.push.push_object` for the convention, the checks and the outcome."""
        with self._lock:
            return push_object(self, start, end, yaw, lean, expected, config, on_joint_state,
                               stop)

    def go_home(self, on_joint_state: JointStateCallback | None = None,
                stop: threading.Event | None = None) -> bool:
        """Open the gripper and return to :data:`PARK_Q` (after a stop). True when parked."""
        with self._lock:
            return go_home(self, on_joint_state, stop)

    def at_park(self, tol: float = 1e-2) -> bool:
        """Whether the arm is within ``tol`` [rad] of :data:`PARK_Q` on every joint."""
        return bool(np.max(np.abs(self.executor.q() - PARK_Q)) < tol)


def _in_bin(b: Bin, p: Array) -> bool:
    return b.contains_xy(p) and b.floor_z - 0.02 < float(p[2]) < b.floor_z + IN_BIN_HEIGHT
