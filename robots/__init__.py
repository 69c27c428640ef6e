"""UR5e + Robotiq 2F-85: assets, kinematics, motion, PyBullet executor.

The motion and simulation names (``SimWorld``, ``PickOutcome``, planners, trajectories)
are imported lazily on first use, so ``import robots`` stays light (they pull in PyBullet
worlds, OMPL and the renderer). The benchmarks live in :mod:`robots.tools`.
"""

from robots.assets import (
    ARM_JOINT_NAMES,
    BASE_LINK,
    FINGER_PAD_LINKS,
    GRIPPER_BASE_LINK,
    GRIPPER_CLOSED,
    GRIPPER_DRIVER_JOINT,
    GRIPPER_MIMIC,
    GRIPPER_OPEN,
    TCP_LINK,
    TOOL0_LINK,
    combined_urdf_path,
    combined_urdf_string,
    gripper_joint_positions,
    write_combined_urdf,
)
from robots.dh import ur5e_dh_fk, ur5e_dh_fk_base_link_tool0
from robots.errors import AssetError, InvalidPose, RobotError, Unreachable
from robots.kinematics import HOME_Q, ArmKinematics, IkResult
from scenes.transforms import (
    matrix_to_pose,
    matrix_to_pybullet_pose,
    pose_error,
    pose_to_matrix,
    pybullet_pose_to_matrix,
    wxyz_to_xyzw,
    xyzw_to_wxyz,
)

_LAZY = {
    "SimWorld": "robots.world",
    "IN_BIN_HEIGHT": "robots.world",
    "PARK_Q": "robots.pick_plan",
    "PickConfig": "robots.pick_plan",
    "PickOutcome": "robots.pick",
    "PickPreview": "robots.pick_preview",
    "preview_pick": "robots.pick_preview",
    "JointState": "robots.executor",
    "Executor": "robots.executor",
    "Stopped": "robots.executor",
    "Gripper2F85": "robots.gripper",
    "GraspContact": "robots.gripper",
    "Collision": "robots.collision",
    "CollisionChecker": "robots.collision",
    "PlanningError": "robots.planning",
    "plan_joint_path": "robots.planning",
    "cartesian_path": "robots.planning",
    "JointLimits": "robots.trajectory",
    "Trajectory": "robots.trajectory",
    "retime_dense": "robots.trajectory",
    "retime_waypoints": "robots.trajectory",
    "TopDownGrasp": "robots.grasp_oracle",
    "top_down_grasps": "robots.grasp_oracle",
}


def __getattr__(name: str) -> object:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'robots' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)


__all__ = [
    *sorted(_LAZY),
    "ARM_JOINT_NAMES",
    "BASE_LINK",
    "FINGER_PAD_LINKS",
    "GRIPPER_BASE_LINK",
    "GRIPPER_CLOSED",
    "GRIPPER_DRIVER_JOINT",
    "GRIPPER_MIMIC",
    "GRIPPER_OPEN",
    "HOME_Q",
    "TCP_LINK",
    "TOOL0_LINK",
    "ArmKinematics",
    "AssetError",
    "IkResult",
    "InvalidPose",
    "RobotError",
    "Unreachable",
    "combined_urdf_path",
    "combined_urdf_string",
    "gripper_joint_positions",
    "matrix_to_pose",
    "matrix_to_pybullet_pose",
    "pose_error",
    "pose_to_matrix",
    "pybullet_pose_to_matrix",
    "ur5e_dh_fk",
    "ur5e_dh_fk_base_link_tool0",
    "write_combined_urdf",
    "wxyz_to_xyzw",
    "xyzw_to_wxyz",
]
