"""Box model of the Robotiq 2F-85 for grasp planning and model-free collision checks.

Frames: a grasp pose follows graspnetAPI (``pipeline.records``): in the grasp frame x is
the approach (from the gripper into the object), y the jaw-closing axis, z = x × y the
binormal. The origin is the executor's TCP (``robots.assets``: midway between the pads,
at the pad centres), so ``GraspCandidate.T_world_tcp`` places the gripper exactly where
this model was checked. The fingertips lie ``depth`` [m] beyond the origin along x.

The 2F-85 linkage moves the pads along the approach while it closes: the fingertips are
``tip_offset_open`` beyond the TCP when open (86 mm) and ``tip_offset_closed`` when shut
(measured from the airo-models URDF: pad centres 0.1303 / 0.1443 m above the gripper
base, 37.5 mm pads, TCP at their mean, 0.1373 m). :meth:`GripperModel.tip_offset`
interpolates linearly in the opening.

Volumes (all in the grasp frame, ``w`` the commanded opening, ``d`` the tip depth):

* fingers: x in [d - finger_length, d], |y| in [w/2, w/2 + finger_thickness],
  |z| <= pad_width/2 (pad plus the distal inner finger);
* linkage ("palm"): x in [d - finger_length - palm_length, d - finger_length],
  |y| <= w/2 + linkage_thickness, |z| <= palm_width/2 (knuckles, outer fingers, base);
* approach sweep: the linkage cross-section extended ``approach_distance`` further back
  (the path of the last centimetres of the approach, graspnet's "shifting" box);
* closing region: x in [d - finger_length, d], |y| < w/2, |z| <= pad_width/2: what the
  pads squeeze. The target's own points are expected there; anything else is a collision.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PAD_LENGTH = 0.0375
"""Length [m] of a 2F-85 pad along the approach (URDF ``left_inner_finger_pad`` box)."""


@dataclass(frozen=True)
class GripperModel:
    """Robotiq 2F-85 dimensions [m] (see the module docstring for the volumes)."""

    stroke: float = 0.085
    pad_width: float = 0.022
    finger_length: float = 0.038
    finger_thickness: float = 0.012
    linkage_thickness: float = 0.031
    palm_length: float = 0.065
    palm_width: float = 0.04
    tip_offset_open: float = 0.0118
    tip_offset_closed: float = 0.0257

    def tip_offset(self, width: np.ndarray | float) -> np.ndarray:
        """Distance [m] from the TCP to the fingertips along the approach at opening ``width``."""
        w = np.clip(np.asarray(width, dtype=float), 0.0, self.stroke) / self.stroke
        return self.tip_offset_closed + w * (self.tip_offset_open - self.tip_offset_closed)

    def part_masks(self, local: np.ndarray, widths: np.ndarray | float,
                   depths: np.ndarray | float, approach_distance: float,
                   margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Which points lie in the gripper body and which in its closing region.

        ``local`` (..., 3): points in grasp frames; ``widths`` and ``depths`` broadcast
        against ``local[..., 0]`` (e.g. (N, 1) for N grasps x M points). Every body volume
        is grown by ``margin`` [m] on all sides (the closing region, which ends where the
        fingers begin, shrinks by it). Returns two bool arrays shaped like ``local[..., 0]``:
        body (fingers, linkage or approach sweep) and closing region.
        """
        fingers, behind, closing = self.parts(local, widths, depths, approach_distance, margin)
        return fingers | behind, closing

    def parts(self, local: np.ndarray, widths: np.ndarray | float, depths: np.ndarray | float,
              approach_distance: float, margin: float = 0.0
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`part_masks` with the body split: fingers, then the linkage and the
        approach sweep behind them, then the closing region."""
        x, y, z = local[..., 0], local[..., 1], local[..., 2]
        ay, az = np.abs(y), np.abs(z)
        half_w = 0.5 * np.asarray(widths, dtype=float)
        d = np.asarray(depths, dtype=float)
        finger_back = d - self.finger_length
        pad_z = az <= 0.5 * self.pad_width + margin
        fingers = ((x >= finger_back - margin) & (x <= d + margin) & pad_z
                   & (ay >= half_w - margin) & (ay <= half_w + self.finger_thickness + margin))
        behind = ((x < finger_back + margin)
                  & (x >= finger_back - self.palm_length - approach_distance - margin)
                  & (ay <= half_w + self.linkage_thickness + margin)
                  & (az <= 0.5 * self.palm_width + margin))
        closing = (x >= finger_back) & (x <= d) & (ay < half_w - margin) & pad_z
        return fingers, behind, closing

    @property
    def binormal_reach(self) -> float:
        """Largest |z| [m] of any body volume in the grasp frame (before margins)."""
        return 0.5 * max(self.pad_width, self.palm_width)
