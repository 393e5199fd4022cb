"""Normalisation statistics, fitted on the training set and stored inside the checkpoint.

Like Diffusion Policy's LinearNormalizer, the statistics are buffers of a module that is
part of the network, so ``model.safetensors`` carries them and a loaded policy cannot run
with stale or missing statistics. Every buffer is checked finite on load.

- positions (TCP, scene, F0, pointflow): the workspace box ``[pos_min, pos_max]`` -> [-1, 1]
  (also the coordinates of the rotary position encoding);
- gripper openness [0, 1] -> [-1, 1]; colours [0, 1] -> [-1, 1]; 6D rotations are left as
  they are (already in [-1, 1]);
- RoTri vectors: per-dimension mean / std; RoTri deltas: per-dimension std (no shift, so
  accumulation stays linear: R_n = R_cur + sum of deltas holds in both spaces up to scale).
"""

from __future__ import annotations

import json

import numpy as np
import torch
from torch import nn

from rotri_exec.exceptions import InvalidInput

STD_FLOOR = 1e-3  # per-dimension floor of the RoTri / delta scales
WORKSPACE_MARGIN = 0.10  # [m] added around the fitted positions


class Normalizer(nn.Module):
    def __init__(self):
        super().__init__()
        self.register_buffer("pos_min", -torch.ones(3))
        self.register_buffer("pos_max", torch.ones(3))
        self.register_buffer("rotri_mean", torch.zeros(21))
        self.register_buffer("rotri_std", torch.ones(21))
        self.register_buffer("drotri_std", torch.ones(21))
        self.register_buffer("fitted", torch.zeros(()))

    # ---- fitting ---------------------------------------------------------------
    @classmethod
    def fit(cls, positions: np.ndarray, rotri: np.ndarray, drotri: np.ndarray,
            margin: float = WORKSPACE_MARGIN) -> Normalizer:
        """Fit from training data.

        Args:
            positions: [N, 3] TCP and object positions of the training episodes [m].
            rotri: [M, 21] RoTri vectors of the training episodes.
            drotri: [M', 21] RoTri deltas at the configured stride.
        """
        n = cls()
        for name, a, w in (("positions", positions, 3), ("rotri", rotri, 21), ("drotri", drotri, 21)):
            if a.ndim != 2 or a.shape[1] != w or len(a) == 0 or not np.all(np.isfinite(a)):
                raise InvalidInput(f"normalizer.{name}", f"expected finite [N>0, {w}], got {a.shape}")
        lo, hi = positions.min(0) - margin, positions.max(0) + margin
        n.pos_min.copy_(torch.as_tensor(lo, dtype=torch.float32))
        n.pos_max.copy_(torch.as_tensor(hi, dtype=torch.float32))
        n.rotri_mean.copy_(torch.as_tensor(rotri.mean(0), dtype=torch.float32))
        n.rotri_std.copy_(torch.as_tensor(np.maximum(rotri.std(0), STD_FLOOR), dtype=torch.float32))
        n.drotri_std.copy_(torch.as_tensor(np.maximum(drotri.std(0), STD_FLOOR), dtype=torch.float32))
        n.fitted.fill_(1.0)
        return n

    def check(self) -> None:
        """Raise InvalidInput if a statistic is not finite or the workspace is empty."""
        for name, b in self.named_buffers():
            if not torch.all(torch.isfinite(b)):
                raise InvalidInput(f"normalizer.{name}", "contains NaN or infinite values (corrupt checkpoint?)")
        if not torch.all(self.pos_max > self.pos_min):
            raise InvalidInput("normalizer.pos_max", "workspace box is empty (pos_max <= pos_min)")
        if not bool(self.fitted):
            raise InvalidInput("normalizer", "statistics were never fitted")

    # ---- maps ------------------------------------------------------------------
    def pos(self, x: torch.Tensor) -> torch.Tensor:
        """[..., 3] metres -> [-1, 1] in the workspace box."""
        return 2 * (x - self.pos_min) / (self.pos_max - self.pos_min) - 1

    def unpos(self, x: torch.Tensor) -> torch.Tensor:
        return (x + 1) / 2 * (self.pos_max - self.pos_min) + self.pos_min

    def pos_scale(self) -> torch.Tensor:
        """[3] metres per normalised unit."""
        return (self.pos_max - self.pos_min) / 2

    @staticmethod
    def unit(x: torch.Tensor) -> torch.Tensor:
        """[0, 1] -> [-1, 1] (gripper openness, colours)."""
        return 2 * x - 1

    @staticmethod
    def ununit(x: torch.Tensor) -> torch.Tensor:
        return (x + 1) / 2

    def rotri(self, r: torch.Tensor) -> torch.Tensor:
        return (r - self.rotri_mean) / self.rotri_std

    def unrotri(self, r: torch.Tensor) -> torch.Tensor:
        return r * self.rotri_std + self.rotri_mean

    def drotri(self, d: torch.Tensor) -> torch.Tensor:
        return d / self.drotri_std

    def undrotri(self, d: torch.Tensor) -> torch.Tensor:
        return d * self.drotri_std

    def to_json(self) -> str:
        return json.dumps({k: v.tolist() for k, v in self.state_dict().items()}, indent=1)
