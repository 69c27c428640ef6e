"""The UR5e + 2F-85 in the viser scene, animated from the executor's joint states.

The combined URDF (:func:`robots.assets.combined_urdf_path`) is loaded with yourdfpy;
:class:`viser.extras.ViserUrdf` draws it under ``/robot`` (base at the world origin). Its
actuated joints are the six arm joints and the gripper's ``finger_joint``; yourdfpy moves
the mimic joints (``robots.assets.GRIPPER_MIMIC``) with the driver, so the fingers stay
consistent with PyBullet's gear constraints.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import viser

from robots.assets import ARM_JOINT_NAMES, GRIPPER_DRIVER_JOINT, combined_urdf_path


def cfg_from_joint_state(actuated: tuple[str, ...], q: np.ndarray, gripper: float,
                         names: tuple[str, ...] = ARM_JOINT_NAMES) -> np.ndarray:
    """The URDF configuration (in ``actuated`` order) of arm joints ``q`` (in ``names``
    order) [rad] and gripper driver angle ``gripper`` [rad]; unknown joints stay 0."""
    by_name = dict(zip(names, np.asarray(q, float).tolist()))
    by_name[GRIPPER_DRIVER_JOINT] = float(gripper)
    return np.array([by_name.get(n, 0.0) for n in actuated])


class RobotView:
    """The robot model in ``server``'s scene; :meth:`show` moves it."""

    def __init__(self, server: viser.ViserServer, root: str = "/robot",
                 colour: tuple[float, float, float, float] | None = None) -> None:
        """``colour``: one RGBA (0..1) for every mesh instead of the URDF's (a ghost)."""
        import yourdfpy
        from viser.extras import ViserUrdf

        urdf = yourdfpy.URDF.load(str(combined_urdf_path()), load_meshes=True,
                                  build_scene_graph=True, load_collision_meshes=False,
                                  build_collision_scene_graph=False)
        self.urdf = ViserUrdf(server, urdf_or_path=urdf, root_node_name=root,
                              mesh_color_override=colour)
        self.actuated = tuple(self.urdf.get_actuated_joint_names())
        self._lock = threading.Lock()
        self.updates = 0
        self.last_update = 0.0
        self.times: list[float] = []

    def show(self, q: np.ndarray, gripper: float, names: tuple[str, ...] = ARM_JOINT_NAMES) -> None:
        """Pose the model: arm joints ``q`` [rad] (``names`` order), driver ``gripper`` [rad]."""
        cfg = cfg_from_joint_state(self.actuated, q, gripper, names)
        with self._lock:
            self.urdf.update_cfg(cfg)
            self.updates += 1
            self.last_update = time.perf_counter()
            if len(self.times) < 100_000:
                self.times.append(self.last_update)
