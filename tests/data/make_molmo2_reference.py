"""Writes ``molmo2_image_reference.json``: what transformers' own ``Molmo2ImageProcessor``
(a torchvision backend) makes of a few test images, for
``tests/pipeline/test_molmo_local.py``, which checks our torch-only port against it.

It needs a venv where torchvision imports (not this project's: the torchvision wheels
reachable here break its CPU torch), e.g. ``python3 -m venv /tmp/tv && /tmp/tv/bin/pip
install torch==2.14.1 torchvision==0.29.1 transformers==5.27.1 pillow``, then
``/tmp/tv/bin/python tests/data/make_molmo2_reference.py tests/data/molmo2_image_reference.json``.
"""

from __future__ import annotations

import hashlib
import json
import sys

import numpy as np

SMALL = {"size": {"height": 56, "width": 56}, "patch_size": 14, "overlap_margins": [1, 1],
         "max_crops": 4, "pooling_size": [2, 2]}
CASES = [(0, 48, 64, SMALL), (1, 90, 70, SMALL), (2, 480, 640, SMALL), (3, 120, 160, {}),
         (4, 480, 640, {})]
"""(seed, height, width, processor options): the small crop size of the test's tiny
models, and the released checkpoints' defaults (378 px crops, up to 8 of them)."""


def reference_image(seed: int, h: int, w: int) -> np.ndarray:
    """A (h, w, 3) uint8 image: colour ramps plus seeded noise (no flat areas)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    base = np.stack([xx * 255 / max(w - 1, 1), yy * 255 / max(h - 1, 1), (xx + yy) % 256], -1)
    return np.clip(base + rng.normal(0, 30, (h, w, 3)), 0, 255).astype(np.uint8)


def main(out_path: str) -> None:
    import torch
    import torchvision
    import transformers
    from PIL import Image
    from transformers.models.molmo2.image_processing_molmo2 import Molmo2ImageProcessor

    out = {"transformers": transformers.__version__, "torch": torch.__version__,
           "torchvision": torchvision.__version__, "cases": []}
    for seed, h, w, kw in CASES:
        r = Molmo2ImageProcessor(**kw)(images=[Image.fromarray(reference_image(seed, h, w))],
                                       return_tensors="pt")
        pv = r["pixel_values"].float().contiguous().numpy()
        out["cases"].append({
            "seed": seed, "height": h, "width": w, "kwargs": kw,
            "pixel_values_shape": list(pv.shape),
            "pixel_values_sha256": hashlib.sha256(pv.tobytes()).hexdigest(),
            "pixel_values_head": pv.reshape(-1)[:64].tolist(),
            "image_token_pooling": r["image_token_pooling"].tolist(),
            "image_grids": r["image_grids"].tolist(),
            "image_num_crops": r["image_num_crops"].tolist()})
    with open(out_path, "w", encoding="utf-8") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main(sys.argv[1])
