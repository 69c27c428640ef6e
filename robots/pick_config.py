"""The settings of a pick-and-place cycle, and where the arm parks between picks."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, get_args

import numpy as np
from numpy.typing import NDArray

from robots.trajectory import JointLimits

Array = NDArray[np.float64]


PARK_Q: Array = np.array([-1.534, -1.653, 1.750, -1.668, -math.pi / 2, 0.0])
"""Parking configuration [rad]: tcp about (0.15, -0.45, 0.30) m pointing down, above the
blue bin, every link outside the default top-down camera's view."""


FreezeMode = Literal["idle", "away", "off"]
FREEZE_MODES: tuple[str, ...] = get_args(FreezeMode)


@dataclass(frozen=True)
class PickConfig:
    """Settings of a pick-and-place cycle. Lengths [m], speeds [m/s], times [s]."""

    limits: JointLimits = field(default_factory=JointLimits)
    pregrasp_distance: float = 0.15
    approach_speed: float = 0.15
    lift_speed: float = 0.20
    lift_height: float = 0.30
    min_lift: float = 0.10
    place_clearance: float = 0.04
    max_tilt_deg: float = 60.0
    bin_margin: float = 0.0
    floor_clearance: float = 0.002
    preshape_margin: float = 0.02
    plan_margin: float = 0.005
    approach_margin: float = 0.0
    close_timeout: float = 1.5
    firm_grip_width: float = 0.03
    """Objects at least this wide [m] (the grasp's width) are squeezed with
    ``firm_grip_torque``; narrower ones with the gripper's own driver torque
    (:data:`robots.gripper.DRIVER_FORCE`, 10-12 N per pad), which keeps gram-weight objects
    from squirting out of rigid pads."""
    firm_grip_torque: float = 1.2
    """Driver torque limit [N m] of a firm grip, 20-22 N per pad on a fixed box (the 2F-85's
    force is set per grasp, 20-235 N): bottles and cans pinched above their widest section
    slid out of the softer grip in the lift."""
    release_timeout: float = 1.5
    stream_hz: float = 60.0
    plan_time: float = 2.0
    freeze: FreezeMode = "idle"
    """Objects at rest made static during a pick (:mod:`robots.freeze`): "idle" for the
    whole pick, each woken when something comes near or moves under it; "away" only while
    the arm is out of the bin (every object dynamic for descend, close and lift); "off"
    never."""

    def grip_torque(self, width: float) -> float | None:
        """The driver torque limit [N m] to close with on an object ``width`` [m] wide;
        None: the gripper's own."""
        return self.firm_grip_torque if width >= self.firm_grip_width else None

    def __post_init__(self) -> None:
        if self.firm_grip_torque <= 0:
            raise ValueError(f"PickConfig.firm_grip_torque must be > 0 [N m], got "
                             f"{self.firm_grip_torque}")
        if self.freeze not in FREEZE_MODES:
            raise ValueError(f"PickConfig.freeze must be one of {FREEZE_MODES}, got {self.freeze!r}")


