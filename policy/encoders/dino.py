"""Per-point DINOv2 features (PPI's 3D semantic features), optional.

A frozen ``transformers.Dinov2Model`` (loaded from a local directory, or built from a
``Dinov2Config`` for tests) embeds each camera image into patch features; every scene
point is projected into every camera (pinhole intrinsics, camera-to-world extrinsics,
OpenCV convention: z forward), its patch feature is sampled bilinearly, and the views are
fused by a weighted sum whose weights fall with the distance between the point and the
surface seen at its pixel (``exp(-|z - depth| / sigma)``; 1 where no depth is given;
0 outside the image or behind the camera).

Observation keys: ``rgb`` [B, V, H, W, 3] in [0, 1], ``intrinsics`` [B, V, 3, 3],
``extrinsics`` [B, V, 4, 4], optional ``depth`` [B, V, H, W] [m].
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class DinoPointFeatures(nn.Module):
    def __init__(self, path: str | None = None, config=None, sigma: float = 0.02):
        super().__init__()
        from transformers import Dinov2Model  # optional dependency (transformers)

        if config is not None:
            self.model = Dinov2Model(config)
        else:
            self.model = Dinov2Model.from_pretrained(path, local_files_only=True)
        self.model.eval().requires_grad_(False)
        self.patch = int(self.model.config.patch_size)
        self.dim = int(self.model.config.hidden_size)
        self.sigma = sigma
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def train(self, mode: bool = True):  # the backbone stays frozen in eval mode
        super().train(mode)
        self.model.eval()
        return self

    @torch.no_grad()
    def patch_features(self, rgb: torch.Tensor) -> torch.Tensor:
        """rgb [B, V, H, W, 3] -> [B * V, D, H / p, W / p] (H, W cropped to multiples of the patch)."""
        B, V, H, W, _ = rgb.shape
        h, w = H // self.patch, W // self.patch
        x = rgb.reshape(B * V, H, W, 3).permute(0, 3, 1, 2)[:, :, :h * self.patch, :w * self.patch]
        out = self.model(pixel_values=(x - self.mean) / self.std).last_hidden_state[:, 1:]  # drop CLS
        return out.transpose(1, 2).reshape(B * V, self.dim, h, w)

    @torch.no_grad()
    def forward(self, obs: dict) -> torch.Tensor:
        """-> [B, N, D] fused per-point features for obs['points'] [B, N, 3]."""
        pts, rgb = obs["points"], obs["rgb"]
        B, V, H, W, _ = rgb.shape
        N = pts.shape[1]
        feats = self.patch_features(rgb)  # [B*V, D, h, w]
        h, w = feats.shape[-2:]
        world_to_cam = torch.linalg.inv(obs["extrinsics"])  # [B, V, 4, 4]
        p = torch.einsum("bvij,bnj->bvni", world_to_cam[..., :3, :3], pts) + world_to_cam[..., None, :3, 3]
        z = p[..., 2]
        uvw = torch.einsum("bvij,bvnj->bvni", obs["intrinsics"], p)
        u, v = uvw[..., 0] / z.clamp(min=1e-6), uvw[..., 1] / z.clamp(min=1e-6)  # pixels
        valid = (z > 1e-6) & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
        # grid_sample coordinates over the patch grid (align_corners=False: pixel centres)
        gx = 2 * (u / self.patch) / w - 1
        gy = 2 * (v / self.patch) / h - 1
        grid = torch.stack([gx, gy], -1).reshape(B * V, N, 1, 2)
        sampled = F.grid_sample(feats, grid, align_corners=False).reshape(B, V, self.dim, N)
        weight = valid.float()
        if "depth" in obs:
            dgrid = torch.stack([2 * u / (W - 1) - 1, 2 * v / (H - 1) - 1], -1).reshape(B * V, N, 1, 2)
            d = F.grid_sample(obs["depth"].reshape(B * V, 1, H, W), dgrid, mode="nearest",
                              align_corners=True).reshape(B, V, N)
            weight = weight * torch.exp(-(z - d).abs() / self.sigma)
        wsum = weight.sum(1)  # [B, N]
        fused = (sampled * weight[:, :, None]).sum(1) / wsum.clamp(min=1e-6)[:, None]
        return fused.transpose(1, 2)  # [B, N, D]; zero where no camera sees the point
