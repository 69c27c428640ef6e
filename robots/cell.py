"""What a pick needs of the world it runs in: the narrow interface between
:mod:`robots.pick` / :mod:`robots.pick_plan` and :class:`robots.world.SimWorld`.

A pick plans with the kinematics and the collision checker, drives the executor and
the gripper in the PyBullet client, and reads the objects (instance id -> body) and the
workcell. :class:`robots.world.SimWorld` is one; a real cell (a robot driver and a
camera) would be another. Frames: world = robot base, z up [m].
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from robots.collision import CollisionChecker
    from robots.executor import Executor
    from robots.gripper import Gripper2F85
    from robots.kinematics import ArmKinematics
    from robots.pick_config import PickConfig
    from robots.timing import CycleClock
    from scenes.bullet import BulletClient
    from scenes.catalog import ObjectModel
    from scenes.workcell import Workcell


class PickCell(Protocol):
    """The members of a world that a pick uses (and nothing else)."""

    config: PickConfig
    client: BulletClient
    robot: int
    gripper: Gripper2F85
    executor: Executor
    kin: ArmKinematics
    checker: CollisionChecker
    workcell: Workcell
    clock: CycleClock

    @property
    def bodies(self) -> Mapping[int, int]:
        """The objects present: instance id -> PyBullet body id."""
        ...

    @property
    def sim_time(self) -> float:
        """Simulated time [s]."""
        ...

    def object_ids(self) -> tuple[int, ...]: ...

    def body(self, instance: int) -> int: ...

    def object_pose(self, instance: int) -> NDArray[np.float64]:
        """``T_world_obj`` (4, 4)."""
        ...

    def in_blue_bin(self, instance: int) -> bool: ...

    def model(self, instance: int) -> ObjectModel:
        """The object's catalog model (its mesh in the object frame [m])."""
        ...
