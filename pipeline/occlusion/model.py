"""The occlusion network: a small CNN in plain torch over a pair's window and numbers.

``OcclusionNet`` maps a batch of pair windows (N, 7, 48, 48) and their scalars (N, 22)
(:mod:`pipeline.occlusion.pairs`) to one logit per pair, "a lies on b" (a hides part of
b). The window is averaged down by ``input_pool`` (to 24 x 24 px: the border's shape
matters, not its texture), then three 3x3 convolution blocks (batch norm, ReLU, 2x2 max
pool), global average and max pooling, the batch-normed scalars concatenated, one hidden
layer. About 12 k parameters: the 100-200 ordered pairs of a full bin take a few
milliseconds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from pipeline.occlusion.pairs import CHANNELS, SCALAR_NAMES, WINDOW


@dataclass(frozen=True)
class OcclusionNetConfig:
    """Layer widths (``channels`` per convolution block), ``hidden`` units, input sizes."""

    channels: tuple[int, ...] = (8, 16, 32)
    hidden: int = 64
    input_pool: int = 2
    window: int = WINDOW
    in_channels: int = CHANNELS
    n_scalars: int = len(SCALAR_NAMES)
    dropout: float = 0.1

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> OcclusionNetConfig:
        d = dict(d)
        d["channels"] = tuple(int(c) for c in d["channels"])
        return cls(**d)


class OcclusionNet(nn.Module):
    def __init__(self, config: OcclusionNetConfig) -> None:
        super().__init__()
        self.config = config
        widths = (config.in_channels, *config.channels)
        self.features = nn.Sequential(*(
            nn.Sequential(nn.Conv2d(widths[k], widths[k + 1], 3, padding=1, bias=False),
                          nn.BatchNorm2d(widths[k + 1]), nn.ReLU(inplace=True), nn.MaxPool2d(2))
            for k in range(len(config.channels))))
        self.scalar_norm = nn.BatchNorm1d(config.n_scalars)
        self.head = nn.Sequential(
            nn.Linear(2 * config.channels[-1] + config.n_scalars, config.hidden),
            nn.ReLU(inplace=True), nn.Dropout(config.dropout), nn.Linear(config.hidden, 1))

    def forward(self, images: torch.Tensor, scalars: torch.Tensor) -> torch.Tensor:
        """(N,) logits of a batch: images (N, C, S, S) float in [0, 1], scalars (N, n)."""
        if self.config.input_pool > 1:
            images = nn.functional.avg_pool2d(images, self.config.input_pool)
        x = self.features(images)
        x = torch.cat([x.mean(dim=(2, 3)), x.amax(dim=(2, 3)), self.scalar_norm(scalars)], dim=1)
        return self.head(x)[:, 0]


def to_tensors(images, scalars) -> tuple[torch.Tensor, torch.Tensor]:
    """Float tensors of stored pair inputs (uint8 images -> [0, 1])."""
    return (torch.from_numpy(images).float().div_(255.0),
            torch.from_numpy(scalars).float())
