"""The point-cloud operators Contact-GraspNet (cgn-pytorch) takes from torch_geometric and
torch_cluster, in plain torch, with the libraries' semantics (checked against their
sources: torch_cluster 1.6.3 ``csrc/cpu/fps_cpu.cpp``, ``csrc/cuda/radius_cuda.cu``;
torch_geometric 2.4.0 ``nn/conv/point_conv.py``, ``nn/unpool/knn_interpolate.py``,
``nn/pool/glob.py``). Single example only (the network runs one cloud at a time, so every
``batch`` vector is zeros). Positions are (N, 3) float32 tensors in metres.

* :func:`farthest_point_sample`: torch_cluster ``fps``: the start point, then repeatedly
  the point farthest (squared Euclidean, first index on ties) from those chosen; the
  count is ``ceil(N * ratio)`` evaluated in float32, as the C++ does. torch_cluster's
  ``random_start=True`` (its default, and what cgn-pytorch uses) draws the start with C
  ``rand()``, which no torch seed controls; here the start is an argument.
* :func:`radius`: torch_cluster ``radius``: for each query ``y_i`` the points ``x_j``
  with ``|x_j - y_i|^2 < r^2`` (strict), at most ``max_num_neighbors`` of them: the first
  ones in index order of ``x``, as the CUDA kernel takes them (the network was trained on
  a GPU, on clouds in random order, so these are a uniform sample of the ball). The CPU
  kernel keeps the first ones in nanoflann's tree-traversal order instead, which depends
  on its KD-tree build and is not reproduced. Returns ``(row, col)`` = (query index,
  point index), sorted by row then col.
* :func:`knn` / :func:`knn_interpolate`: the ``k`` nearest points of ``x`` for each ``y``;
  features interpolated with weights ``1 / max(d^2, 1e-16)``, normalised.
* :func:`point_conv`: ``PointNetConv(local_nn)`` with its defaults (max aggregation,
  ``add_self_loops=True``) on a bipartite graph (source points -> query points):
  edges ``j == i`` are removed and edges ``(i, i)`` added for ``i < min(N_src, N_dst)``.
  On a bipartite graph those "self loops" join source point ``i`` to query ``i``, which
  are different points (a quirk of the library that the trained weights expect). The
  message is ``local_nn([x_j, p_j - p_i])``, the output the per-query maximum (0 where a
  query has no edge).
* :func:`global_max_pool`: the maximum over all rows (one example).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

RADIUS_BLOCK = 1024
"""Points per block in :func:`radius_multi` (bounds the (M, block) distance matrix)."""


def fps_count(n_points: int, ratio: float) -> int:
    """How many points torch_cluster's ``fps`` returns: ``ceil(float32(n) * float32(ratio))``."""
    prod = torch.tensor(float(n_points), dtype=torch.float32) * torch.tensor(
        ratio, dtype=torch.float32)
    return int(torch.ceil(prod).item())


def farthest_point_sample(pos: Tensor, n_samples: int, start: int = 0) -> Tensor:
    """Indices (n_samples,) int64 into ``pos`` (N, D) by farthest point sampling from
    ``start`` (torch_cluster ``fps`` with ``random_start=False`` when ``start == 0``).

    ``n_samples`` may exceed N (torch_cluster allows it): once every point is chosen the
    distances are all zero and each further pick is index 0, as its argmax gives."""
    if pos.dim() != 2 or pos.shape[0] == 0:
        raise ValueError(f"farthest_point_sample needs a non-empty (N, D) tensor, got "
                         f"{tuple(pos.shape)}")
    n = pos.shape[0]
    if not 0 <= start < n:
        raise ValueError(f"start index {start} is outside 0..{n - 1}")
    out = torch.empty(n_samples, dtype=torch.long)
    if n_samples == 0:
        return out
    cols = pos.T.contiguous()  # per-axis rows: the same sums of squares, in place
    d = torch.empty(n, dtype=pos.dtype)
    dist = torch.empty(n, dtype=pos.dtype)

    def sq_dist_to(j: int, target: Tensor) -> Tensor:
        torch.sub(cols[0], cols[0, j], out=target).square_()
        for a in range(1, cols.shape[0]):
            target.add_(torch.sub(cols[a], cols[a, j], out=d).square_())
        return target

    j = start
    out[0] = j
    sq_dist_to(j, dist)
    tmp = torch.empty(n, dtype=pos.dtype)
    for i in range(1, n_samples):
        j = int(dist.argmax())
        out[i] = j
        torch.minimum(dist, sq_dist_to(j, tmp), out=dist)
    return out


def _sq_dist(x: Tensor, y: Tensor) -> Tensor:
    """(M, N) squared distances of ``y`` (M, 3) to ``x`` (N, 3), summed over the axes in
    order as torch_cluster's kernels do (float32, no ``a^2 + b^2 - 2ab`` shortcut)."""
    d = y[:, None, 0] - x[None, :, 0]
    acc = d * d
    for k in range(1, x.shape[1]):
        d = y[:, None, k] - x[None, :, k]
        acc += d * d
    return acc


def radius_multi(x: Tensor, y: Tensor, radii: Sequence[float], max_num_neighbors: int = 32,
                 block: int = RADIUS_BLOCK) -> list[tuple[Tensor, Tensor]]:
    """:func:`radius` for several radii around the same queries: a ``(row, col)`` pair per
    radius, each sorted by row then col.

    The points are scanned in index order, ``block`` at a time; a query stops being
    tested once it holds ``max_num_neighbors`` neighbours at every radius (on a dense
    cloud in random order that is after a few thousand points, not all N)."""
    if x.dim() != 2 or y.dim() != 2 or x.shape[1] != y.shape[1]:
        raise ValueError(f"radius needs (N, D) and (M, D) positions, got {tuple(x.shape)} "
                         f"and {tuple(y.shape)}")
    n, m, k = x.shape[0], y.shape[0], int(max_num_neighbors)
    r2 = [torch.tensor(float(r) * float(r), dtype=torch.float32) for r in radii]
    counts = torch.zeros(len(r2), m, dtype=torch.int32)
    rows: list[list[Tensor]] = [[] for _ in r2]
    cols: list[list[Tensor]] = [[] for _ in r2]
    active = torch.arange(m)
    for s in range(0, n, block):
        if active.numel() == 0 or k <= 0:
            break
        d2 = _sq_dist(x[s:s + block], y[active])
        for i, rr in enumerate(r2):
            have = counts[i, active]
            inside = (d2 < rr) & (have < k)[:, None]
            cum = inside.cumsum(1, dtype=torch.int32) + have[:, None]
            r_, c_ = (inside & (cum <= k)).nonzero(as_tuple=True)
            rows[i].append(active[r_])
            cols[i].append(c_ + s)
            counts[i, active] = have + inside.sum(1, dtype=torch.int32)
        active = active[(counts[:, active] < k).any(0)]
    out = []
    for i in range(len(r2)):
        if not rows[i]:
            e = torch.zeros(0, dtype=torch.long)
            out.append((e, e))
            continue
        row, col = torch.cat(rows[i]), torch.cat(cols[i])
        order = torch.argsort(row * n + col)
        out.append((row[order], col[order]))
    return out


def radius(x: Tensor, y: Tensor, r: float, max_num_neighbors: int = 32) -> tuple[Tensor, Tensor]:
    """``(row, col)``: for each query ``y[row]`` a point ``x[col]`` closer than ``r`` [m];
    per query at most ``max_num_neighbors``, the lowest indices of ``x`` (see the module
    docstring). Sorted by row, then col."""
    return radius_multi(x, y, (r,), max_num_neighbors)[0]


def knn(x: Tensor, y: Tensor, k: int) -> tuple[Tensor, Tensor]:
    """``(row, col)``: for each query ``y[row]`` its ``k`` nearest points ``x[col]``
    (fewer when x has fewer points), nearest first; row-major."""
    kk = min(k, x.shape[0])
    d2 = _sq_dist(x, y)
    col = d2.topk(kk, dim=1, largest=False, sorted=True).indices
    row = torch.arange(y.shape[0]).repeat_interleave(kk)
    return row, col.reshape(-1)


def knn_interpolate(x: Tensor, pos_x: Tensor, pos_y: Tensor, k: int = 3) -> Tensor:
    """Features (M, F) at ``pos_y`` (M, 3) from features ``x`` (N, F) at ``pos_x`` (N, 3):
    inverse squared distance weights over the ``k`` nearest (torch_geometric's
    ``knn_interpolate``; a coincident point gets weight 1e16, so it dominates)."""
    with torch.no_grad():
        y_idx, x_idx = knn(pos_x, pos_y, k)
        diff = pos_x[x_idx] - pos_y[y_idx]
        sq = (diff * diff).sum(dim=-1, keepdim=True)
        w = 1.0 / torch.clamp(sq, min=1e-16)
    num = x.new_zeros(pos_y.shape[0], x.shape[1]).index_add_(0, y_idx, x[x_idx] * w)
    den = w.new_zeros(pos_y.shape[0], 1).index_add_(0, y_idx, w)
    return num / den


def global_max_pool(x: Tensor) -> Tensor:
    """(1, F): the maximum of ``x`` (N, F) over its rows (one example)."""
    return x.max(dim=0, keepdim=True).values


def scatter_max(src: Tensor, index: Tensor, size: int) -> Tensor:
    """(size, F): per target row the maximum of the ``src`` (E, F) rows sent to it by
    ``index`` (E,); 0 where none (torch_geometric's ``scatter(..., reduce='max')``)."""
    out = src.new_zeros(size, src.shape[1])
    if src.shape[0] == 0:
        return out
    return out.scatter_reduce_(0, index[:, None].expand(-1, src.shape[1]), src, "amax",
                               include_self=False)


def point_conv(local_nn: torch.nn.Module, x_src: Tensor | None, pos_src: Tensor,
               pos_dst: Tensor, src: Tensor, dst: Tensor) -> Tensor:
    """``PointNetConv(local_nn)`` (max aggregation, self loops added) from source points
    ``pos_src`` (N, 3) with features ``x_src`` (N, F) or None to queries ``pos_dst`` (M, 3)
    along edges ``src -> dst`` (E,) each; returns (M, F_out). See the module docstring for
    the self-loop rule."""
    n_loops = min(pos_src.shape[0], pos_dst.shape[0])
    keep = src != dst
    loops = torch.arange(n_loops)
    src = torch.cat([src[keep], loops])
    dst = torch.cat([dst[keep], loops])
    msg = pos_src[src] - pos_dst[dst]
    if x_src is not None and x_src.shape[1] > 0:
        msg = torch.cat([x_src[src], msg], dim=1)
    return scatter_max(run_mlp(local_nn, msg), dst, pos_dst.shape[0])


def run_mlp(net: torch.nn.Module, h: Tensor) -> Tensor:
    """``net(h)``; a ``Sequential`` of ``(Linear, ReLU, BatchNorm1d)`` blocks (cgn-pytorch's
    MLP) runs with the ReLU in place, which saves a copy of every edge activation and
    gives the same numbers."""
    if not isinstance(net, torch.nn.Sequential) or not all(
            isinstance(b, torch.nn.Sequential) and len(b) == 3
            and isinstance(b[1], torch.nn.ReLU) for b in net):
        return net(h)
    for block in net:
        h = block[2](torch.relu_(block[0](h)))
    return h
