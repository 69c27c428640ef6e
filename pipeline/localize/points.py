"""Where to put an object's point: deep inside its visible region."""

from __future__ import annotations

import cv2
import numpy as np


def interior_point(mask: np.ndarray) -> tuple[float, float]:
    """The pixel (u, v) of ``mask`` farthest from its border (the distance-transform
    maximum): near the centre for convex shapes, and always on the object."""
    m = np.pad(mask.astype(np.uint8), 1)
    dist = cv2.distanceTransform(m, cv2.DIST_L2, 5)[1:-1, 1:-1]
    v, u = np.unravel_index(int(np.argmax(dist)), dist.shape)
    return float(u), float(v)
