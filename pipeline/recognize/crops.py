"""What the recognizer sees of one mark: an image crop of its region and its size in metres.

The crop is the square around the region's bounding box (widened by :data:`MARGIN`),
resized to ``size`` x ``size`` pixels, with five channels:

0-2. RGB in [0, 1];
3.   the region (1 inside, 0 outside): which object of a cluttered crop is meant;
4.   height above the bin floor, ``(floor_depth - depth) / HEIGHT_SCALE``, clipped to
     [0, 1] (``HEIGHT_SCALE`` [m]); NaN depth reads as the floor.

Resizing to a fixed size loses scale, which tells a tennis ball from an orange and a die
from a Rubik's cube, so :class:`CropInput` also carries the region's physical extents
(:data:`SCALAR_NAMES`), from its pixel extents, its median depth and the focal length.

Crops are stored as uint8 (RGB, mask, height quantised to 1/255 of ``HEIGHT_SCALE``) and
turned into float tensors by :func:`to_tensor`. Top-down views have no preferred
orientation, so the eight flips and quarter turns of a crop are the same object
(:func:`dihedral`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

CROP_SIZE = 48  # [px]
MARGIN = 0.15  # fraction of the box side added around the region
HEIGHT_SCALE = 0.15  # [m] of height mapped to 1.0
MIN_REGION_PIXELS = 12  # below this a region is "nothing": no crop is made
SCALAR_NAMES = ("log_long_m", "log_short_m", "log_area_m2", "top_height_m")
CHANNELS = 5


@dataclass(frozen=True)
class CropInput:
    """One mark's input: ``image`` (CHANNELS, S, S) uint8 and ``scalars`` (4,) float32 (see
    :data:`SCALAR_NAMES`; lengths in [m], ``top_height_m`` scaled by 10)."""

    image: np.ndarray
    scalars: np.ndarray


def floor_depth_of(depth: np.ndarray) -> float:
    """The bin floor's depth [m] as seen from a top-down camera: the farthest common
    depth (99th percentile of the finite depths)."""
    d = depth[np.isfinite(depth)]
    return float(np.percentile(d, 99)) if len(d) else 1.0


def make_crop(rgb: np.ndarray, depth: np.ndarray, region: np.ndarray, fx: float,
              floor_depth: float, size: int = CROP_SIZE,
              jitter: np.random.Generator | None = None) -> CropInput | None:
    """The crop of ``region`` (H, W) bool in an RGB-D image, or None when the region has
    fewer than :data:`MIN_REGION_PIXELS` pixels. ``fx`` focal length [px], ``floor_depth``
    [m]. ``jitter`` (training only) shifts and scales the box by a few per cent."""
    x, y, w, h = cv2.boundingRect(region.view(np.uint8))  # of the non-zero pixels
    if w == 0:
        return None
    box = np.s_[y:y + h, x:x + w]
    vs, us = np.nonzero(region[box])
    if len(us) < MIN_REGION_PIXELS:
        return None
    cu, cv = x + 0.5 * w, y + 0.5 * h  # the bounding box is that of the region's pixels
    side = max(w, h) * (1 + 2 * MARGIN) + 4
    if jitter is not None:
        side *= float(jitter.uniform(0.9, 1.15))
        cu += float(jitter.uniform(-0.06, 0.06)) * side
        cv += float(jitter.uniform(-0.06, 0.06)) * side
    half = 0.5 * side
    # only the window the crop reads from (a few pixels wider than its box) is converted
    H, W = region.shape
    a0, b0 = max(0, int(np.floor(cu - half)) - 2), max(0, int(np.floor(cv - half)) - 2)
    a1, b1 = min(W, int(np.ceil(cu + half)) + 3), min(H, int(np.ceil(cv + half)) + 3)
    if a1 <= a0 or b1 <= b0:
        return None
    win = np.s_[b0:b1, a0:a1]
    # an affine map from the box (window pixels) to the crop; pixels outside the image read
    # as zero
    scale = size / side
    M = np.array([[scale, 0.0, (half - cu + a0) * scale], [0.0, scale, (half - cv + b0) * scale]])
    d = depth[win]
    height = np.clip((floor_depth - np.nan_to_num(d, nan=floor_depth)) / HEIGHT_SCALE, 0, 1)
    flags = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR

    def warp(plane: np.ndarray) -> np.ndarray:  # channels are resampled independently
        out = cv2.warpAffine(np.ascontiguousarray(plane), M, (size, size), flags=flags,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return out.reshape(size, size, -1)

    warped = np.concatenate([warp(rgb[win].astype(np.uint8)),
                             warp((region[win] * 255).astype(np.uint8)),
                             warp((height * 255).astype(np.uint8))], axis=2).transpose(2, 0, 1)
    warped = np.ascontiguousarray(warped)
    return CropInput(warped, region_scalars(depth[box], region[box], us, vs, fx, floor_depth))


def region_scalars(depth: np.ndarray, region: np.ndarray, us: np.ndarray, vs: np.ndarray,
                   fx: float, floor_depth: float) -> np.ndarray:
    """Physical size of a region: log of its long and short extents [m] (principal axes of
    its pixels ``us``, ``vs``, in any frame shifted from the image's), log of its area
    [m^2], and the height of its top above the floor [m x 10]. ``depth`` and ``region`` may
    be any window holding the region.

    The moments and extents are taken over the two coordinate vectors separately: a
    reduction along the short axis of an (N, 2) array is several times slower in numpy."""
    z = depth[region]
    z = z[np.isfinite(z)]
    if len(z):
        top_z, zm = np.percentile(z, (5, 50))  # one partial sort for both
    else:
        top_z = zm = floor_depth
    m_per_px = max(float(zm), 1e-3) / fx
    if len(us) > 2:
        du = us - us.mean()
        dv = vs - vs.mean()
        uv = float((du * dv).sum())  # (not BLAS dot products: their threads wait on each other)
        cov = np.array([[(du * du).sum(), uv], [uv, (dv * dv).sum()]]) / (len(us) - 1)
        _, evecs = np.linalg.eigh(cov)  # ascending: short axis first
        short, long_ = (float(p.max() - p.min()) + 1
                        for p in (du * evecs[0, k] + dv * evecs[1, k] for k in (0, 1)))
    else:
        short = long_ = 1.0
    top = float(floor_depth - top_z)  # 0 without depth
    return np.array([np.log(long_ * m_per_px), np.log(short * m_per_px),
                     np.log(len(us) * m_per_px**2), 10 * max(top, 0.0)], dtype=np.float32)


def to_tensor(images: np.ndarray) -> np.ndarray:
    """(N, CHANNELS, S, S) uint8 -> float32 in [0, 1], RGB centred on 0."""
    x = images.astype(np.float32) / 255.0
    x[:, :3] -= 0.5
    return x


def dihedral(images: np.ndarray, k: int) -> np.ndarray:
    """One of the eight flips and quarter turns (``k`` in 0..7) of (N, C, S, S) crops."""
    out = np.rot90(images, k % 4, axes=(2, 3))
    return out[..., ::-1] if k >= 4 else out
