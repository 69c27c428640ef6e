"""Grasp estimation on a masked single-view point cloud: the ``antipodal`` backend.

``AntipodalGrasper(config).estimate(obs, mask)`` returns ``GraspCandidate``s best first;
``plan_grasps`` is the same as a pure function that also reports stage timings;
``GripperModel`` is the Robotiq 2F-85 box model it checks collisions with.
"""

from pipeline.grasping.antipodal import AntipodalConfig, AntipodalGrasper, GraspPlan, plan_grasps
from pipeline.grasping.gripper_model import GripperModel

__all__ = ["AntipodalConfig", "AntipodalGrasper", "GraspPlan", "GripperModel", "plan_grasps"]
