"""2F-85 finger-pad geometry in the tcp frame, from the URDF kinematics (pinocchio).

The 2F-85's pads travel on an arc: closing moves them towards each other *and* forward,
along the approach axis, by 14 mm. ``pad_reach(width)`` is how far past the tcp (along the
approach, z of the tcp frame) the far ends of the pads are when the pad faces are ``width``
apart; a grasp whose pads must not touch the floor needs the tcp that much above it.
Lengths [m], angles [rad] (``finger_joint``, 0 = open, 0.8 = closed).
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from robots.assets import (
    FINGER_PAD_LINKS,
    GRIPPER_CLOSED,
    GRIPPER_OPEN,
    TCP_LINK,
    combined_urdf_string,
    gripper_joint_positions,
)

Array = NDArray[np.float64]

PAD_BOX = (0.022, 0.00635, 0.0375)
"""Collision box of a finger pad [m] (x width, y thickness, z length), pad link frame."""


@functools.cache
def _table() -> tuple[Array, Array, Array, Array]:
    """Driver angles (n,), pad-face gaps (n,), pad reaches (n,), pad corners (n, 16, 3)."""
    model = pin.buildModelFromXML(combined_urdf_string())
    data = model.createData()
    tcp = model.getFrameId(TCP_LINK)
    pads = [model.getFrameId(n) for n in FINGER_PAD_LINKS]
    hx, hy, hz = (0.5 * v for v in PAD_BOX)
    box = np.array([[x, y, z, 1.0] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)])
    angles = np.linspace(GRIPPER_OPEN, GRIPPER_CLOSED, 41)
    gaps, reach, corners = [], [], []
    for a in angles:
        q = pin.neutral(model)
        for name, v in gripper_joint_positions(float(a)).items():
            q[model.joints[model.getJointId(name)].idx_q] = v
        pin.framesForwardKinematics(model, data, q)
        T_tcp_inv = data.oMf[tcp].inverse().homogeneous
        pts = np.vstack([(box @ (T_tcp_inv @ data.oMf[f].homogeneous).T)[:, :3] for f in pads])
        centres = [(T_tcp_inv @ data.oMf[f].homogeneous)[:3, 3] for f in pads]
        gaps.append(max(0.0, float(np.linalg.norm(centres[0] - centres[1])) - PAD_BOX[1]))
        reach.append(float(pts[:, 2].max()))
        corners.append(pts)
    return angles, np.asarray(gaps), np.asarray(reach), np.asarray(corners)


def angle_for_width(width: float) -> float:
    """Driver angle [rad] at which the pad faces are ``width`` [m] apart (clipped)."""
    angles, gaps, _, _ = _table()
    return float(np.interp(np.clip(width, gaps[-1], gaps[0]), gaps[::-1], angles[::-1]))


def width_for_angle(angle: float) -> float:
    """Pad-face gap [m] at driver angle ``angle`` [rad]."""
    angles, gaps, _, _ = _table()
    return float(np.interp(angle, angles, gaps))


def pad_reach(width: float | None = None) -> float:
    """How far [m] past the tcp, along the approach, the pads reach with their faces
    ``width`` [m] apart (None: fully closed, the farthest)."""
    angles, _, reach, _ = _table()
    if width is None:
        return float(reach[-1])
    return float(np.interp(angle_for_width(width), angles, reach))


def pad_corners(width: float | None = None) -> Array:
    """Corners (16, 3) [m] of both pad boxes in the tcp frame (None: fully closed)."""
    angles, _, _, corners = _table()
    a = GRIPPER_CLOSED if width is None else angle_for_width(width)
    k = int(np.argmin(np.abs(angles - a)))
    return corners[k]
