"""Molmo2's processor without torchvision.

transformers' ``Molmo2ImageProcessor`` is a ``TorchvisionBackend``: without torchvision
(whose wheels reachable here are CUDA builds that break the CPU torch) it cannot even be
instantiated, and ``Molmo2Processor`` refuses to start without a video processor, which
needs torchvision too. This module gives both back with plain torch:

- :func:`image_processor_class` builds ``Molmo2TorchImageProcessor``, the same algorithm as
  transformers' class (a square low-resolution view plus overlapping crops of a resized
  canvas, cut into patches, with the pooling indices of the adapter), reusing that
  module's own geometry functions (``compute_crop_geometry``, ``arange_for_pooling``,
  ``batch_pixels_to_patches``); only the two torchvision calls are replaced:
  ``resize(..., bilinear, antialias=False)`` on float images is
  ``torch.nn.functional.interpolate(mode="bilinear", align_corners=False,
  antialias=False)`` and ``normalize`` is ``(x - mean) / std``. A test checks its output
  against the torchvision processor's, stored from a run where torchvision worked
  (``tests/data/molmo2_image_reference.npz``).
- :func:`processor_class` builds a ``Molmo2Processor`` that takes no video processor
  (FreeGrasp sends single images).

Both classes are made on first use, so importing this module needs transformers but
creates nothing; ``import pipeline`` never imports it.
"""

from __future__ import annotations

from functools import cache
from typing import Any, ClassVar

import numpy as np
import torch
import torch.nn.functional as F


def resize_and_normalize(images: torch.Tensor, size: tuple[int, int], mean: list[float],
                         std: list[float], rescale_factor: float) -> torch.Tensor:
    """uint8 images (N, C, H, W) resized to ``size`` (height, width) [px] bilinearly in
    float, rounded back to 0..255 (as transformers does for integer input), then scaled by
    ``rescale_factor`` and normalized with ``mean`` / ``std``; float32 (N, C, h, w)."""
    x = F.interpolate(images.float(), size=list(size), mode="bilinear", align_corners=False,
                      antialias=False)
    x = x.round().clamp(0, 255)
    # transformers fuses rescale into normalize: mean / factor, std / factor
    m = torch.tensor(mean, dtype=torch.float32) * (1.0 / rescale_factor)
    s = torch.tensor(std, dtype=torch.float32) * (1.0 / rescale_factor)
    return (x - m[:, None, None]) / s[:, None, None]


def molmo2_image_inputs(image: torch.Tensor, crop_size: int, patch_size: int, max_crops: int,
                        overlap_margins: list[int], pooling_size: list[int],
                        mean: list[float], std: list[float],
                        rescale_factor: float) -> dict[str, torch.Tensor]:
    """The model inputs for one uint8 image (C, H, W): ``pixel_values`` (1 + crops,
    patches per crop, patch_size^2 * C) float32, ``image_token_pooling`` (pooled tokens,
    pool_h * pool_w) int32 (-1 = padding), ``image_grids`` (4,) = (low-res rows, cols,
    high-res rows, cols) of pooled tokens."""
    from transformers.models.molmo2 import image_processing_molmo2 as tm

    x = image[None]
    H, W = int(x.shape[-2]), int(x.shape[-1])
    left, right = overlap_margins
    crop_patches = crop_size // patch_size
    window = (crop_patches - left - right) * patch_size
    tiling_h, tiling_w, canvas_h, canvas_w = tm.compute_crop_geometry(
        H, W, max_crops=max_crops, overlap_margins=overlap_margins, crop_size=crop_size,
        patch_size=patch_size)
    canvas = resize_and_normalize(x, (canvas_h, canvas_w), mean, std, rescale_factor)
    crops = (canvas.unfold(2, crop_size, window).unfold(3, crop_size, window)
             .permute(0, 2, 3, 4, 5, 1)
             .reshape(1, tiling_h * tiling_w, crop_size, crop_size, x.shape[1]))
    # patch indices of the canvas, with each crop's overlap margins dropped where a
    # neighbouring crop covers them
    grid = torch.arange(tiling_h * tiling_w * crop_patches ** 2, dtype=torch.int32).reshape(
        tiling_h, tiling_w, crop_patches, crop_patches)
    if left:
        grid[1:, :, :left, :] = -1
        grid[:, 1:, :, :left] = -1
    if right:
        grid[:-1, :, -right:, :] = -1
        grid[:, :-1, :, -right:] = -1
    grid = grid.permute(0, 2, 1, 3).reshape(-1)
    grid = grid[grid >= 0].reshape(canvas_h // patch_size, canvas_w // patch_size)
    pool_h, pool_w = pooling_size
    pooling, rows, cols = tm.arange_for_pooling(grid, pool_h, pool_w)
    small = resize_and_normalize(x, (crop_size, crop_size), mean, std, rescale_factor)
    small = small.permute(0, 2, 3, 1).unsqueeze(1)
    small_grid = torch.arange(crop_patches ** 2, dtype=torch.int32).reshape(
        crop_patches, crop_patches)
    small_pooling, small_rows, small_cols = tm.arange_for_pooling(small_grid, pool_h, pool_w)
    per_crop = crop_patches ** 2
    pooling = torch.where(pooling >= 0, pooling + per_crop, -1)
    views = torch.cat([small, crops], dim=1)
    patches = tm.batch_pixels_to_patches(
        views.reshape(-1, crop_size, crop_size, x.shape[1]).contiguous(), patch_size)
    return {"pixel_values": patches,
            "image_token_pooling": torch.cat([small_pooling, pooling]),
            "image_grids": torch.tensor([small_rows, small_cols, rows, cols], dtype=torch.int64)}


@cache
def image_processor_class() -> type:
    """``Molmo2TorchImageProcessor``: a transformers image processor (PIL backend, so no
    torchvision) with Molmo2's settings, ``from_pretrained`` reading a checkpoint's
    ``preprocessor_config.json``."""
    from transformers.image_processing_backends import PilBackend
    from transformers.image_processing_utils import BatchFeature
    from transformers.image_utils import (
        IMAGENET_STANDARD_MEAN,
        IMAGENET_STANDARD_STD,
        PILImageResampling,
    )
    from transformers.models.molmo2.image_processing_molmo2 import Molmo2ImageProcessorKwargs

    class Molmo2TorchImageProcessor(PilBackend):
        """Molmo2's image processing in plain torch (see the module docstring)."""

        valid_kwargs = Molmo2ImageProcessorKwargs
        model_input_names: ClassVar[list[str]] = ["pixel_values", "image_token_pooling", "image_grids",
                             "image_num_crops"]
        resample = PILImageResampling.BILINEAR
        image_mean = IMAGENET_STANDARD_MEAN
        image_std = IMAGENET_STANDARD_STD
        size: ClassVar[dict[str, int]] = {"height": 378, "width": 378}
        do_resize = True
        do_rescale = True
        do_normalize = True
        do_convert_rgb = True
        max_crops = 8
        overlap_margins: ClassVar[list[int]] = [4, 4]
        patch_size = 14
        pooling_size: ClassVar[list[int]] = [2, 2]

        def _preprocess(self, images: list[np.ndarray], size: Any, image_mean: list[float],
                        image_std: list[float], rescale_factor: float, max_crops: int,
                        overlap_margins: list[int], patch_size: int, pooling_size: list[int],
                        return_tensors: Any = None, resample: Any = None,
                        **_: Any) -> Any:
            if size.height != size.width:
                raise ValueError(f"Molmo2 needs a square crop size, got {size.height} x "
                                 f"{size.width}")
            if resample not in (None, PILImageResampling.BILINEAR, int(PILImageResampling.BILINEAR)):
                raise ValueError(f"Molmo2TorchImageProcessor resizes bilinearly only, got "
                                 f"resample {resample!r}")
            per_image = [molmo2_image_inputs(
                torch.from_numpy(np.ascontiguousarray(im)), size.height, patch_size,
                max_crops, list(overlap_margins), list(pooling_size), list(image_mean),
                list(image_std), rescale_factor) for im in images]
            data = {
                "pixel_values": torch.cat([p["pixel_values"] for p in per_image]),
                "image_token_pooling": torch.cat([p["image_token_pooling"] for p in per_image]),
                "image_grids": torch.stack([p["image_grids"] for p in per_image]),
                "image_num_crops": torch.tensor([p["pixel_values"].shape[0] for p in per_image],
                                                dtype=torch.int64),
            }
            return BatchFeature(data=data, tensor_type=return_tensors)

    return Molmo2TorchImageProcessor


@cache
def processor_class() -> type:
    """``Molmo2ImageOnlyProcessor``: transformers' ``Molmo2Processor`` that accepts
    ``video_processor=None`` (its video processor needs torchvision; we send no video)."""
    from transformers.models.molmo2.processing_molmo2 import Molmo2Processor

    class Molmo2ImageOnlyProcessor(Molmo2Processor):
        def check_argument_for_proper_class(self, argument_name: str, argument: Any) -> Any:
            if argument_name == "video_processor" and argument is None:
                return None
            return super().check_argument_for_proper_class(argument_name, argument)

    return Molmo2ImageOnlyProcessor
