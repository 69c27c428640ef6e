"""The Robotiq 2F-85 for grasp planning and model-free collision checks.

Frames: a grasp pose follows graspnetAPI (``pipeline.records``): in the grasp frame x is
the approach (from the gripper into the object), y the jaw-closing axis, z = x × y the
binormal. The origin is the executor's TCP (``robots.assets``: midway between the pads,
at the pad centres), so ``GraspCandidate.T_world_tcp`` places the gripper exactly where
this model was checked. The fingertips lie ``depth`` [m] beyond the origin along x.

The collision volumes are the executor's own: the URDF's collision meshes of the gripper
and the wrist at the commanded opening, cut into bands along the approach
(:mod:`pipeline.grasping.gripper_envelope`). The 2F-85's linkage moves the pads along the
approach while it closes, so :meth:`GripperModel.tip_offset` (TCP to fingertips) depends
on the opening: 12 mm open, 26 mm shut. The parts (:meth:`GripperModel.parts`):

* fingers: the pads and the inner fingers that carry them;
* linkage: knuckles, outer fingers, the gripper's base, coupling and wrist, and the
  approach sweep: everything the gripper passes through in its last ``approach_distance``
  of travel (graspnet's "shifting" box, fingers included);
* closing region: between the pads (x over the pads' length, |y| < w/2, |z| within the
  pads' half width): what the pads squeeze. The target's own points are expected there;
  anything else is a collision.

``pad_width``, ``finger_length`` and ``finger_thickness`` are the pads' box (the slab
rows, Contact-GraspNet's depth and opening fits); the collision check and the slabs'
descent use the envelope.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.grasping.gripper_envelope import gripper_envelope

PAD_LENGTH = 0.0375
"""Length [m] of a 2F-85 pad along the approach (URDF ``left_inner_finger_pad`` box)."""


@dataclass(frozen=True)
class GripperModel:
    """Robotiq 2F-85 dimensions [m] (see the module docstring)."""

    stroke: float = 0.085
    pad_width: float = 0.022
    finger_length: float = PAD_LENGTH  # the pads' length along the approach
    finger_thickness: float = 0.012  # pad and the inner finger behind it

    def tip_offset(self, width: np.ndarray | float) -> np.ndarray:
        """Distance [m] from the TCP to the fingertips along the approach at opening
        ``width`` (the URDF's, interpolated)."""
        w = np.clip(np.asarray(width, dtype=float), 0.0, self.stroke)
        return np.asarray(gripper_envelope().tip_offset(w))

    def part_masks(self, local: np.ndarray, widths: np.ndarray | float,
                   approach_distance: float, margin: float = 0.0,
                   depths: np.ndarray | float | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Which points lie in the gripper body and which in its closing region.

        ``local`` (..., 3): points in grasp frames; ``widths`` (the commanded openings)
        broadcast against ``local[..., 0]`` (e.g. (N, 1) for N grasps x M points). The body
        is grown by ``margin`` [m] on all sides (the closing region, which ends where the
        fingers begin, shrinks by it). ``depths``: where the fingertips end once closed on
        the object (the grasp's ``depth``), when the closing region is to reach them (the
        pads move forward while they close). Returns two bool arrays shaped like
        ``local[..., 0]``: body (fingers, linkage or approach sweep) and closing region.
        """
        fingers, behind, closing = self.parts(local, widths, approach_distance, margin, depths)
        return fingers | behind, closing

    def parts(self, local: np.ndarray, widths: np.ndarray | float, approach_distance: float,
              margin: float = 0.0, depths: np.ndarray | float | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`part_masks` with the body split: fingers, then the linkage and the
        approach sweep, then the closing region."""
        env = gripper_envelope()
        x, ay, az = local[..., 0], np.abs(local[..., 1]), np.abs(local[..., 2])
        w = np.broadcast_to(np.asarray(widths, dtype=float), x.shape)
        k = env.opening_index(w)
        band = env.band_index(x)
        finger_body, swept = env.bodies(margin, approach_distance)
        short = x <= env.tip[k] + margin  # nothing of it ever gets past the fingertips
        fingers = finger_body.contains(k, band, ay, az, margin) & short
        behind = swept.contains(k, band, ay, az, margin) & short & ~fingers
        front = env.tip[k] if depths is None else np.maximum(env.tip[k], depths)
        closing = ((x >= env.pad_back[k]) & (x <= front) & (ay < 0.5 * w - margin)
                   & (az <= env.pad_half))
        return fingers, behind, closing

    @property
    def binormal_reach(self) -> float:
        """Largest |z| [m] of any body volume in the grasp frame (before margins)."""
        env = gripper_envelope()
        return float(max(env.fingers.z_half.max(), env.linkage.z_half.max()))

    @property
    def side_reach(self) -> float:
        """Largest |y| [m] of any body volume at any opening (before margins)."""
        env = gripper_envelope()
        return float(max(env.fingers.y_hi.max(), env.linkage.y_hi.max()))

    @property
    def back_reach(self) -> float:
        """How far [m] behind the TCP, along the approach, the body goes (before the
        approach sweep and margins)."""
        return -gripper_envelope().x0
