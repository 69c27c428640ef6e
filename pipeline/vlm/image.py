"""Images for a chat request: RGB (H, W, 3) uint8 -> PNG bytes -> base64 data URL."""

from __future__ import annotations

import base64
import hashlib

import numpy as np

from pipeline.vlm.errors import ModelCallError


def encode_png(rgb: np.ndarray) -> bytes:
    """Lossless PNG bytes of ``rgb`` (H, W, 3) uint8, channels in RGB order."""
    import cv2

    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ModelCallError(f"a model call takes an RGB image of shape (H, W, 3) and dtype uint8; "
                             f"got shape {a.shape} and dtype {a.dtype}", "bad_input")
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(a[..., ::-1]))
    if not ok:  # pragma: no cover - cv2 encodes any uint8 image
        raise ModelCallError(f"could not encode a {a.shape} image as PNG", "bad_input")
    return buf.tobytes()


def png_data_url(png: bytes) -> str:
    """``data:image/png;base64,...``: what OpenAI-compatible servers take in ``image_url``."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()
