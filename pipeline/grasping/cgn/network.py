"""Contact-GraspNet as cgn-pytorch 0.4.3 builds it (``cgn_pytorch/contact_graspnet.py``,
``pointnet2.py``), on the plain-torch point ops of :mod:`.point_ops`. Module and
parameter names match the shipped checkpoint, so ``load_state_dict(strict=True)`` takes
its ``state_dict`` as is.

Network (one cloud, N points, positions only; frames: whatever frame the cloud is in,
metres; cgn-pytorch was trained on world-frame clouds, z up, minus their mean):

1. Three set-abstraction levels with multi-scale grouping. Level 0 groups the N points
   around the given 2048 farthest-point samples at radii 0.02 / 0.04 / 0.08 m; level 1
   samples 512 of those 2048 (FPS) and groups at 0.04 / 0.08 / 0.16 m; level 2 samples
   128 of the 512 and groups at 0.08 / 0.16 / 0.32 m; each radius is one ``PointNetConv``
   (MLP of ``[feature, p_j - p_i]``, max over at most 64 neighbours plus the library's
   bipartite "self loop"); the scales' features are concatenated (320, 640, 640).
2. ``set_abstract_final`` (640 -> 1024) exists in the checkpoint, but cgn-pytorch's forward
   never uses its output (the feature-propagation loop skips it); it is built, not run.
3. Three feature-propagation steps (3-NN inverse-distance interpolation + skip features +
   MLP) bring the features back to the 2048 sampled points (128 each).
4. Four 1x1-conv heads on ``[xyz, feature]`` (131): grasp logit, ``z1`` (closing
   direction), ``z2`` (approach, made orthogonal to z1), width.

Grasps (:func:`build_grasps`, cgn-pytorch's ``build_6d_grasps``): for contact point c,
closing unit x, approach unit z, width w clamped to [-gripper_width, gripper_width / 2]:
the gripper frame is ``R = [x, z × x, z]`` with origin ``c + (w/2) x - gripper_depth z``
(the Panda hand's base; its pad centres lie ``gripper_depth`` = 0.1034 m along z, the
contact on one pad and the other ``w`` away along x). The widths reported are
``relu(w)``. All float32, as published.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import torch
from torch import Tensor, nn

from pipeline.grasping.cgn.point_ops import (
    farthest_point_sample,
    fps_count,
    knn_interpolate,
    point_conv,
    radius_multi,
)

PANDA_GRIPPER_DEPTH = 0.1034
"""Panda hand base -> pad centres along the approach [m]: cgn-pytorch's ``gripper_depth``
(its control points ``gripper_*_center_*`` sit at z = 0.1034, the fingertips at 0.1122)."""
TRAIN_GRIPPER_WIDTH = 0.16
"""``gripper_width`` of the forward pass in training (width clamp to [-0.16, 0.08] m);
cgn-pytorch's ``inference()`` passes 0.08 instead (clamp to [-0.08, 0.04] m)."""


@dataclass(frozen=True)
class CgnArchitecture:
    """The shipped ``checkpoints/config.yaml`` (``model`` section): radii [m], sampled
    centres and MLP widths per set-abstraction level, the final SA MLP, the feature
    propagation MLPs, the heads' output sizes and dropout rates, the neighbour cap."""

    radii: tuple[tuple[float, ...], ...] = ((0.02, 0.04, 0.08), (0.04, 0.08, 0.16),
                                            (0.08, 0.16, 0.32))
    centers: tuple[int, ...] = (2048, 512, 128)
    mlps: tuple[tuple[tuple[int, ...], ...], ...] = (
        ((32, 32, 64), (64, 64, 128), (64, 96, 128)),
        ((64, 64, 128), (128, 128, 256), (128, 128, 256)),
        ((64, 64, 128), (128, 128, 256), (128, 128, 256)))
    sa_final: tuple[int, ...] = (640, 256, 512, 1024)
    fp: tuple[tuple[int, ...], ...] = ((256, 256), (256, 128), (128, 128, 128))
    fp_k: int = 3
    head_dims: tuple[int, ...] = (1, 3, 3, 1)
    head_dropout: tuple[float, ...] = (0.5, 0.7, 0.7, 0.0)
    head_hidden: int = 128
    max_num_neighbors: int = 64

    @classmethod
    def from_config(cls, config: dict) -> CgnArchitecture:
        """From cgn-pytorch's parsed ``config.yaml`` (the whole file or its ``model`` part)."""
        m = config.get("model", config)
        return cls(
            radii=tuple(tuple(float(r) for r in level) for level in m["sa"]["radii"]),
            centers=tuple(int(c) for c in m["sa"]["centers"]),
            mlps=tuple(tuple(tuple(int(w) for w in mlp) for mlp in level)
                       for level in m["sa"]["mlps"]),
            sa_final=tuple(int(w) for w in m["sa_final"]["mlp"]),
            fp=tuple(tuple(int(w) for w in layer) for layer in m["fp"]["nnlist"]),
            fp_k=int(m["fp"]["klist"][0]),
            head_dims=tuple(int(d) for d in m["multi"]["out_dims"]),
            head_dropout=tuple(float(p) for p in m["multi"]["ps"]))


def mlp(channels: Sequence[int]) -> nn.Sequential:
    """torch_geometric-example MLP as cgn-pytorch writes it: per layer
    ``Sequential(Linear, ReLU, BatchNorm1d)`` (names ``{i}.0`` and ``{i}.2``)."""
    return nn.Sequential(*[nn.Sequential(nn.Linear(channels[i - 1], channels[i]), nn.ReLU(),
                                         nn.BatchNorm1d(channels[i]))
                           for i in range(1, len(channels))])


class PointConv(nn.Module):
    """Holds ``local_nn`` under the name torch_geometric's ``PointNetConv`` gives it (the
    operation is :func:`.point_ops.point_conv`)."""

    local_nn: nn.Module

    def __init__(self, local_nn: nn.Module) -> None:
        super().__init__()
        self.local_nn = local_nn


class SetAbstraction(nn.Module):
    """One radius of one level: ``ratio`` of points sampled, ball radius ``r`` [m]."""

    conv: PointConv

    def __init__(self, ratio: float, r: float, local_nn: nn.Module) -> None:
        super().__init__()
        self.ratio = float(ratio)
        self.r = float(r)
        self.conv = PointConv(local_nn)


class FeaturePropagation(nn.Module):
    """k-NN interpolation to the skip level's points, concatenated with its features, MLP."""

    def __init__(self, k: int, net: nn.Module) -> None:
        super().__init__()
        self.k = k
        self.nn = net

    def forward(self, x: Tensor, pos: Tensor, x_skip: Tensor, pos_skip: Tensor) -> Tensor:
        up = knn_interpolate(x, pos, pos_skip, k=self.k)
        return self.nn(torch.cat([up, x_skip], dim=1))


@dataclass(frozen=True)
class CgnOutput:
    """Per sampled point (M of them): ``contact_points`` (M, 3) in the input frame [m];
    ``poses`` (M, 4, 4) the Panda gripper frames (x closing, z approach, origin at the
    hand base, see the module docstring); ``logits`` (M,) and ``confidence`` (M,) =
    sigmoid(logits); ``widths`` (M,) relu of the clamped width [m]; ``offsets`` (M,) the
    clamped width that placed the origin [m]; ``features`` (M, 131) the heads' input."""

    contact_points: Tensor
    poses: Tensor
    logits: Tensor
    confidence: Tensor
    widths: Tensor
    offsets: Tensor
    features: Tensor = field(repr=False)


def build_grasps(contacts: Tensor, z1: Tensor, z2: Tensor, w: Tensor,
                 gripper_depth: float = PANDA_GRIPPER_DEPTH) -> Tensor:
    """(M, 4, 4) gripper frames from contacts (M, 3), raw closing ``z1`` and approach
    ``z2`` vectors (M, 3) and clamped widths ``w`` (M,): cgn-pytorch's normalisation,
    Gram-Schmidt and origin, vectorised (same float32 operations)."""
    z1 = z1 / torch.linalg.norm(z1, dim=1, keepdim=True)
    z2 = z2 - torch.sum(z1 * z2, dim=-1, keepdim=True) * z1
    z2 = z2 / torch.linalg.norm(z2, dim=1, keepdim=True)
    base = z1 / torch.linalg.norm(z1, dim=1)[:, None]
    inner = torch.sum(base * z2, dim=1)
    approach = (z2 - inner[:, None] * base) / torch.linalg.norm(z2, dim=1)[:, None]
    x = base / torch.linalg.norm(base, dim=1, keepdim=True)
    z = approach / torch.linalg.norm(approach, dim=1, keepdim=True)
    y = torch.linalg.cross(z, x, dim=1)
    y = y / torch.linalg.norm(y, dim=1, keepdim=True)
    T = torch.zeros(contacts.shape[0], 4, 4, dtype=contacts.dtype)
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = x, y, z
    T[:, :3, 3] = contacts - gripper_depth * z + (w / 2)[:, None] * x
    T[:, 3, 3] = 1.0
    return T


class ContactGraspNet(nn.Module):
    """cgn-pytorch's ``CGN`` network (see the module docstring), for inference."""

    def __init__(self, arch: CgnArchitecture | None = None) -> None:
        super().__init__()
        self.arch = arch = arch or CgnArchitecture()
        self.set_abstract_msg = nn.ModuleList()
        in_size, n_prev = 0, 20000
        level_sizes = []
        for radii, center, mlps in zip(arch.radii, arch.centers, arch.mlps, strict=True):
            level = nn.ModuleList()
            for r, widths in zip(radii, mlps, strict=True):
                level.append(SetAbstraction(center / n_prev, r, mlp((in_size + 3, *widths))))
            n_prev = center
            in_size = sum(w[-1] for w in mlps)
            level_sizes.append(in_size)
            self.set_abstract_msg.append(level)
        self.set_abstract_final = mlp(arch.sa_final)
        self.feat_prop = nn.ModuleList()
        skips = level_sizes[::-1]  # features of the levels we propagate onto
        size = skips[0]
        for widths, skip in zip(arch.fp, skips, strict=True):
            self.feat_prop.append(FeaturePropagation(arch.fp_k, mlp((size + skip, *widths))))
            size = widths[-1]
        head_in = size + 3
        self.multihead = nn.ModuleList(
            nn.Sequential(nn.Conv1d(head_in, arch.head_hidden, 1), nn.BatchNorm1d(arch.head_hidden),
                          nn.Dropout(p), nn.Conv1d(arch.head_hidden, d, 1))
            for d, p in zip(arch.head_dims, arch.head_dropout, strict=True))

    def forward(self, pos: Tensor, sample_idx: Tensor, gripper_depth: float = PANDA_GRIPPER_DEPTH,
                gripper_width: float = TRAIN_GRIPPER_WIDTH,
                generator: torch.Generator | None = None) -> CgnOutput:
        """Grasps at the points ``pos[sample_idx]``: ``pos`` (N, 3) float32 [m], ``sample_idx``
        (M,) int64 (cgn-pytorch: 2048 farthest points of the cloud). The inner levels'
        farthest-point sampling starts at their first point, or at a point drawn from
        ``generator`` (torch_cluster's ``random_start``)."""
        if pos.dim() != 2 or pos.shape[1] != 3:
            raise ValueError(f"pos must be (N, 3), got {tuple(pos.shape)}")
        pos = pos.float()
        x: Tensor | None = None
        level_pos = pos
        centres_idx = sample_idx
        skips: list[tuple[Tensor, Tensor]] = []
        for li, level in enumerate(self.set_abstract_msg):
            modules = [cast(SetAbstraction, m) for m in cast(nn.ModuleList, level)]
            if li > 0:
                n = fps_count(level_pos.shape[0], modules[0].ratio)
                start = 0 if generator is None else int(
                    torch.randint(level_pos.shape[0], (1,), generator=generator))
                centres_idx = farthest_point_sample(level_pos, n, start)
            centres = level_pos[centres_idx]
            groups = radius_multi(level_pos, centres, [m.r for m in modules],
                                  self.arch.max_num_neighbors)
            feats = [point_conv(m.conv.local_nn, x, level_pos, centres, col, row)
                     for m, (row, col) in zip(modules, groups, strict=True)]
            x, level_pos = torch.cat(feats, dim=1), centres
            skips.insert(0, (x, level_pos))
        # set_abstract_final's output is never used by cgn-pytorch: not computed
        assert x is not None
        feat, fpos = x, level_pos
        for module, (x_skip, pos_skip) in zip(self.feat_prop, skips, strict=True):
            feat = cast(FeaturePropagation, module)(feat, fpos, x_skip, pos_skip)
            fpos = pos_skip
        features = torch.cat([fpos, feat], dim=1)
        h = features.T.unsqueeze(0)  # (1, 131, M)
        logits, z1, z2, w = (head(h)[0].T for head in self.multihead)
        w = torch.clamp(w[:, 0], min=-gripper_width, max=gripper_width / 2)
        poses = build_grasps(fpos, z1, z2, w, gripper_depth)
        logits = logits[:, 0]
        return CgnOutput(fpos, poses, logits, torch.sigmoid(logits), torch.relu(w), w, features)
