"""The recognizer network: a small CNN in plain torch over a mark's crop and size.

``RecognizerNet`` maps a batch of crops (N, 5, S, S) (see :mod:`pipeline.recognize.crops`)
and their physical sizes (N, 4) to class logits (N, n_classes), colour logits
(N, n_colours) and a feature vector (N, width) (used to tell unseen objects apart, see
:mod:`pipeline.recognize.recognizer`). Four 3x3 convolution blocks (batch norm, ReLU,
2x2 max pool after the first three), global average pooling, the sizes concatenated,
one hidden layer, two heads. About 0.36 M parameters (1.5 MB): the 20 marks of a full bin
take about 13 ms on this machine's two CPU cores.

:func:`forward_views` averages the outputs over turns of each crop (test-time views): a
top-down view has no preferred orientation, so a crop and its half turn show the same
object; the mean of the two is right more often than either (the shipped weights'
held-out class top-1: 0.952 with two views, 0.948 with one) and takes twice the time.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass

import torch
from torch import nn

from pipeline.recognize.crops import CHANNELS, CROP_SIZE, SCALAR_NAMES

# the quarter turns averaged for each number of test-time views
VIEW_TURNS: dict[int, tuple[int, ...]] = {1: (0,), 2: (0, 2), 4: (0, 1, 2, 3)}


@dataclass(frozen=True)
class NetConfig:
    """Layer widths (``channels`` per convolution block), ``hidden`` units, input size."""

    n_classes: int
    n_colours: int
    channels: tuple[int, ...] = (32, 64, 128, 192)
    hidden: int = 192
    crop_size: int = CROP_SIZE
    in_channels: int = CHANNELS
    n_scalars: int = len(SCALAR_NAMES)
    dropout: float = 0.2

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> NetConfig:
        d = dict(d)
        d["channels"] = tuple(int(c) for c in d["channels"])
        return cls(**d)


def _block(cin: int, cout: int, pool: bool) -> nn.Sequential:
    layers: list[nn.Module] = [nn.Conv2d(cin, cout, 3, padding=1, bias=False),
                               nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]
    if pool:
        layers.append(nn.MaxPool2d(2))
    return nn.Sequential(*layers)


class RecognizerNet(nn.Module):
    def __init__(self, config: NetConfig) -> None:
        super().__init__()
        self.config = config
        widths = (config.in_channels, *config.channels)
        n = len(config.channels)
        self.features = nn.Sequential(*(_block(widths[k], widths[k + 1], pool=k < n - 1)
                                        for k in range(n)))
        self.scalar_norm = nn.BatchNorm1d(config.n_scalars)
        self.hidden = nn.Sequential(
            nn.Linear(config.channels[-1] + config.n_scalars, config.hidden),
            nn.ReLU(inplace=True), nn.Dropout(config.dropout))
        self.classes = nn.Linear(config.hidden, config.n_classes)
        self.colours = nn.Linear(config.hidden, config.n_colours)

    def forward(self, images: torch.Tensor, scalars: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(class logits, colour logits, hidden features) of a batch."""
        x = self.features(images).mean(dim=(2, 3))
        h = self.hidden(torch.cat([x, self.scalar_norm(scalars)], dim=1))
        return self.classes(h), self.colours(h), h


def forward_views(net: RecognizerNet, images: torch.Tensor, scalars: torch.Tensor,
                  views: int = 1) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``net``'s (class logits, colour logits, features) of a batch, each the mean over
    ``views`` turns of every crop (:data:`VIEW_TURNS`: 1 the crop as it is, 2 it and its
    half turn, 4 its quarter turns), in one forward pass of ``views`` x N crops. Images
    (N, C, S, S) and scalars (N, n_scalars); for a net in eval mode."""
    if views not in VIEW_TURNS:
        raise ValueError(f"views must be one of {sorted(VIEW_TURNS)}, not {views}")
    n = len(images)
    if views > 1:
        images = torch.cat([torch.rot90(images, k, dims=(2, 3)) for k in VIEW_TURNS[views]])
        scalars = scalars.repeat(views, 1)
    out = net(images.contiguous(memory_format=torch.channels_last), scalars)
    if views == 1:
        return out
    lc, lk, h = (t.reshape(views, n, t.shape[1]).mean(dim=0) for t in out)
    return lc, lk, h


def fused_for_inference(net: RecognizerNet) -> RecognizerNet:
    """A copy of ``net`` in eval mode whose convolutions absorb their batch norms (the
    same function up to float rounding, about 1e-5 on the logits; 2x fewer passes over
    each feature map). Not for training or saving: the copy has no BatchNorm2d layers."""
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    out = copy.deepcopy(net).eval()
    for block in out.features:
        layers = list(block)
        if isinstance(layers[0], nn.Conv2d) and isinstance(layers[1], nn.BatchNorm2d):
            layers = [fuse_conv_bn_eval(layers[0], layers[1]), *layers[2:]]
            block._modules.clear()
            for k, layer in enumerate(layers):
                block.add_module(str(k), layer)
    return out
