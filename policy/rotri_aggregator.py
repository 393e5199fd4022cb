"""The multi-object RoTri aggregator (paper, Sec. "RoTri Modeling").

A set of per-object RoTri vectors [M, 21] (with a mask for missing objects) goes through
a transformer encoder without positional encoding (permutation-equivariant), is pooled by
a learned query with attention (permutation-invariant) and projected back to one 21-D
vector. With a single object, a zero-initialised residual makes the aggregator start as
the identity on that object's RoTri.
"""

from __future__ import annotations

import torch
from torch import nn


class RoTriAggregator(nn.Module):
    def __init__(self, d_model: int, n_heads: int, n_layers: int):
        super().__init__()
        self.inp = nn.Linear(21, d_model)
        layer = nn.TransformerEncoderLayer(d_model, n_heads, 2 * d_model, dropout=0.0, batch_first=True, norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, n_layers, enable_nested_tensor=False)
        self.query = nn.Parameter(torch.zeros(1, 1, d_model))
        self.pool = nn.MultiheadAttention(d_model, n_heads, batch_first=True)
        self.out = nn.Linear(d_model, 21)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, r: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """r [B, M, 21] (normalised), mask [B, M] bool (True = object present) -> [B, 21].

        The output is the first present object's RoTri plus a learned, permutation-
        invariant correction when several objects are present (zero at initialisation).
        """
        h = self.encoder(self.inp(r), src_key_padding_mask=~mask)
        pooled, _ = self.pool(self.query.expand(len(r), -1, -1), h, h, key_padding_mask=~mask)
        first = torch.gather(r, 1, mask.float().argmax(1)[:, None, None].expand(-1, 1, 21))[:, 0]
        mean = (r * mask[..., None]).sum(1) / mask.sum(1, keepdim=True).clamp(min=1)
        multi = (mask.sum(1, keepdim=True) > 1).float()
        return torch.where(multi > 0, mean, first) + multi * self.out(pooled[:, 0])
