"""Errors of the robot layer. Every message says what was wrong and, where it helps, what to do."""

from __future__ import annotations

from scenes.errors import FreeGraspError, InvalidPose

__all__ = ["AssetError", "InvalidPose", "RobotError", "Unreachable"]


class RobotError(FreeGraspError):
    """Root of the errors raised on purpose by :mod:`robots`."""


class AssetError(RobotError):
    """A robot description file is missing or cannot be combined."""


class Unreachable(RobotError):
    """Inverse kinematics found no in-limit configuration for a pose. The message names the pose."""
