"""PointNet++ set abstraction in plain torch (Qi et al. 2017), no compiled extensions.

Farthest point sampling picks centroids, a ball query groups up to K neighbours within
a radius (the nearest K inside the ball; slots left over repeat the nearest, which is
the centroid itself), a shared MLP lifts ``[relative xyz / radius, features]`` and a
max-pool over the group gives one feature per centroid. Two levels (radius 0.04 m, then
0.08 m, as PPI) compress ~6k scene points into N_s tokens with a latent and a 3D position.

LayerNorm replaces PointNet++'s BatchNorm so that a sample's encoding never depends on the
rest of its batch (exact DDP equivalence, batch-size-independent inference).
"""

from __future__ import annotations

import itertools

import numpy as np
import torch
from torch import nn


def index_points(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """points [B, N, C], idx [B, ...] -> [B, ..., C]."""
    B = points.shape[0]
    flat = idx.reshape(B, -1)
    out = torch.gather(points, 1, flat[..., None].expand(-1, -1, points.shape[-1]))
    return out.reshape(idx.shape + (points.shape[-1],))


def _fps_loop(X, npoint, out):  # X [B, N, 3] float32, out [B, npoint] int64 (compiled by numba below)
    B, N = X.shape[0], X.shape[1]
    for b in range(B):
        dist = np.full(N, np.inf, dtype=X.dtype)
        far = 0
        for i in range(npoint):
            out[b, i] = far
            cx, cy, cz = X[b, far, 0], X[b, far, 1], X[b, far, 2]
            best, arg = -1.0, 0
            for n in range(N):
                dx, dy, dz = X[b, n, 0] - cx, X[b, n, 1] - cy, X[b, n, 2] - cz
                d = dx * dx + dy * dy + dz * dz
                dist[n] = min(dist[n], d)
                if dist[n] > best:  # the first maximum, as torch.argmax
                    best, arg = dist[n], n
            far = arg


try:
    import numba

    _fps_compiled = numba.njit(cache=True)(_fps_loop)
except ImportError:  # pragma: no cover - numba is a dependency; torch loop below otherwise
    _fps_compiled = None


@torch.no_grad()
def farthest_point_sample(xyz: torch.Tensor, npoint: int) -> torch.Tensor:
    """[B, N, 3] -> [B, npoint] indices; deterministic (starts at point 0). On the CPU the loop
    is compiled (numba; ~30x faster than the torch loop at 1024 -> 256, the same indices)."""
    if _fps_compiled is not None and xyz.device.type == "cpu" and xyz.dtype == torch.float32:
        out = np.empty((xyz.shape[0], npoint), np.int64)
        _fps_compiled(np.ascontiguousarray(xyz.numpy()), npoint, out)
        return torch.from_numpy(out)
    return farthest_point_sample_torch(xyz, npoint)


@torch.no_grad()
def farthest_point_sample_torch(xyz: torch.Tensor, npoint: int) -> torch.Tensor:
    """The same in torch (any device)."""
    B, N, _ = xyz.shape
    X = xyz.transpose(1, 2).contiguous()  # [B, 3, N]: per-coordinate rows are cheaper than a sum over 3
    idx = torch.zeros(B, npoint, dtype=torch.long, device=xyz.device)
    dist = torch.full((B, N), float("inf"), device=xyz.device, dtype=xyz.dtype)
    far = torch.zeros(B, 1, dtype=torch.long, device=xyz.device)
    for i in range(npoint):
        idx[:, i:i + 1] = far
        c = torch.gather(X, 2, far[:, None].expand(-1, 3, -1))  # [B, 3, 1]
        diff = X - c
        d = diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1] + diff[:, 2] * diff[:, 2]
        torch.minimum(dist, d, out=dist)
        far = dist.argmax(-1, keepdim=True)
    return idx


def squared_distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """a [B, S, 3], b [B, N, 3] -> [B, S, N] squared distances (exact; no matmul expansion)."""
    d = (a[:, :, None, 0] - b[:, None, :, 0]) ** 2
    d += (a[:, :, None, 1] - b[:, None, :, 1]) ** 2
    d += (a[:, :, None, 2] - b[:, None, :, 2]) ** 2
    return d


@torch.no_grad()
def ball_query(radius: float, nsample: int, xyz: torch.Tensor, centroids: torch.Tensor) -> torch.Tensor:
    """Up to ``nsample`` neighbours of each centroid within ``radius``: [B, S, nsample] indices.

    Neighbours are the nearest points inside the ball; missing slots repeat the nearest.
    """
    d2 = squared_distances(centroids, xyz)  # [B, S, N]
    k = min(nsample, xyz.shape[1])
    dk, idx = torch.topk(d2, k, dim=-1, largest=False)
    idx = torch.where(dk <= radius * radius, idx, idx[..., :1])
    if k < nsample:
        idx = torch.cat([idx, idx[..., :1].expand(-1, -1, nsample - k)], -1)
    return idx


class SharedMLP(nn.Sequential):
    def __init__(self, channels: list[int]):
        layers = []
        for a, b in itertools.pairwise(channels):
            layers += [nn.Linear(a, b), nn.LayerNorm(b), nn.ReLU()]
        super().__init__(*layers)


class SetAbstraction(nn.Module):
    """One PointNet++ level: FPS -> ball query -> shared MLP -> max-pool."""

    def __init__(self, npoint: int, radius: float, nsample: int, in_channels: int, out_channels: int):
        super().__init__()
        self.npoint, self.radius, self.nsample = npoint, radius, nsample
        self.mlp = SharedMLP([in_channels + 3, out_channels // 2, out_channels])

    def indices(self, xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(centroid indices [B, S], group indices [B, S, K]): depend on the points only."""
        c_idx = farthest_point_sample(xyz, self.npoint)
        return c_idx, ball_query(self.radius, self.nsample, xyz, index_points(xyz, c_idx))

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor,
                idx: tuple[torch.Tensor, torch.Tensor] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """xyz [B, N, 3] metres, feats [B, N, C] -> (centroids [B, S, 3], features [B, S, C']).

        ``idx``: precomputed :meth:`indices` (the dataset caches them per sample)."""
        c_idx, g_idx = idx if idx is not None else self.indices(xyz)
        centroids = index_points(xyz, c_idx)
        rel = (index_points(xyz, g_idx) - centroids[:, :, None]) / self.radius  # [B, S, K, 3]
        grouped = torch.cat([rel, index_points(feats, g_idx)], -1)
        return centroids, self.mlp(grouped).max(dim=2).values


class PointNet2Encoder(nn.Module):
    """Two set-abstraction levels to N_s scene tokens, projected to ``d_model``."""

    def __init__(self, in_features: int, d_model: int, sa1=(256, 0.04, 16), sa2=(64, 0.08, 16),
                 channels=(32, 64)):
        super().__init__()
        self.sa1 = SetAbstraction(*sa1, in_features, channels[0])
        self.sa2 = SetAbstraction(*sa2, channels[0], channels[1])
        self.out = nn.Linear(channels[1], d_model)

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor,
                idx: dict | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """xyz [B, N, 3] metres, feats [B, N, F] -> (positions [B, N_s, 3] metres, tokens [B, N_s, d]).

        ``idx``: the output of :func:`set_abstraction_indices` for these points (optional)."""
        i1 = (idx["sa1_centroids"], idx["sa1_groups"]) if idx else None
        i2 = (idx["sa2_centroids"], idx["sa2_groups"]) if idx else None
        p1, f1 = self.sa1(xyz, feats, i1)
        p2, f2 = self.sa2(p1, f1, i2)
        return p2, self.out(f2)


@torch.no_grad()
def set_abstraction_indices(xyz: torch.Tensor, sa1: tuple, sa2: tuple) -> dict[str, torch.Tensor]:
    """FPS and ball-query indices of both levels for points [B, N, 3]; sa = (npoint, radius, nsample)."""
    c1 = farthest_point_sample(xyz, sa1[0])
    p1 = index_points(xyz, c1)
    g1 = ball_query(sa1[1], sa1[2], xyz, p1)
    c2 = farthest_point_sample(p1, sa2[0])
    g2 = ball_query(sa2[1], sa2[2], p1, index_points(p1, c2))
    return {"sa1_centroids": c1, "sa1_groups": g1, "sa2_centroids": c2, "sa2_groups": g2}
