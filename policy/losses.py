"""The RoTri-Diff training objective (paper, Sec. "Implementation Details").

L = w_c L_c + w_k L_k + w_pf L_pf + w_rotri L_rotri (+ w_time L_time, our timing head),
all L1: L_c, L_k on the epsilon of the noised continuous / keypose tokens, L_pf on the
regressed pointflow, L_rotri on the per-step RoTri deltas, all in normalised units.
Noise and timesteps can be passed in (tests, DDP equivalence); otherwise they are drawn
from ``generator``.

``net`` is a :class:`policy.model.RoTriDiffNet`; the model's ``forward`` calls
:func:`compute_losses` (DDP wraps ``forward``), so this module depends on the network's
methods only, not on :mod:`policy.model`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def targets(net: nn.Module, batch: dict, anchor: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Normalised clean tokens relative to ``anchor`` [B, 3] (or per arm [B, 2, 3]): keyposes [B, 2 h_k, 10],
    dense [B, 2 h_c, 10]."""
    B = batch["dense_tcp"].shape[0]
    kp = net.actions(batch["kp_tcp"], batch["kp_gripper"], anchor).reshape(B, -1, 10)
    dense = net.actions(batch["dense_tcp"], batch["dense_gripper"], anchor).reshape(B, -1, 10)
    return kp, dense


def draw_noise(net: nn.Module, B: int, generator: torch.Generator | None = None) -> dict:
    """The random inputs of one loss evaluation: timesteps [B], noise_kp, noise_dense."""
    c = net.cfg
    dev = net.kp_emb.device
    return {"timesteps": torch.randint(0, c.num_train_timesteps, (B,), generator=generator).to(dev),
            "noise_kp": torch.randn(B, 2 * c.h_k, 10, generator=generator).to(dev),
            "noise_dense": torch.randn(B, 2 * c.h_c, 10, generator=generator).to(dev)}


def compute_losses(net: nn.Module, batch: dict, noise: dict | None = None,
                   generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
    """-> {'loss', 'L_c', 'L_k', 'L_pf', 'L_rotri', 'L_time'} (scalars; absent terms are 0)."""
    c, nz = net.cfg, net.normalizer
    B = batch["dense_tcp"].shape[0]
    noise = noise or draw_noise(net, B, generator)
    t = noise["timesteps"]
    cache = net.encode(batch)
    kp0, dense0 = targets(net, batch, cache.arm_anchor)
    cond = net.condition(cache, t)
    g = net.guide(cache, cond if c.guidance_per_step else net.condition(cache, None), batch["kp_offset"],
                  nz.drotri(batch["drotri"]))
    x_kp = net.diffusion.add_noise(kp0, noise["noise_kp"], t) if c.keypose_module else None
    x_dense = net.diffusion.add_noise(dense0, noise["noise_dense"], t)
    zero = dense0.new_zeros(())
    if c.loss_target == "sample":  # L1 on the heads' x0 estimates (denoiser_output='sample')
        x0_kp, x0_dense = net.denoise_raw(cache, g, x_kp, x_dense, cond)
        l_c = F.l1_loss(x0_dense, dense0)
        l_k = F.l1_loss(x0_kp, kp0) if x0_kp is not None else zero
    else:
        eps_kp, eps_dense = net.denoise(cache, g, x_kp, x_dense, cond, t)
        l_c = F.l1_loss(eps_dense, noise["noise_dense"])
        l_k = F.l1_loss(eps_kp, noise["noise_kp"]) if eps_kp is not None else zero
    out = {
        "L_c": l_c,
        "L_k": l_k,
        "L_pf": F.l1_loss(g.pointflow, nz.pos(batch["pointflow"]) - cache.anchor[:, None, None]),
        "L_rotri": F.l1_loss(g.drotri, nz.drotri(batch["drotri"])) if g.drotri is not None else zero,
        "L_time": F.l1_loss(cache.kp_offset_pred, batch["kp_offset"].float() / c.h_c),
    }
    out["loss"] = (c.w_c * out["L_c"] + c.w_k * out["L_k"] + c.w_pf * out["L_pf"] + c.w_rotri * out["L_rotri"]
                   + c.w_time * out["L_time"])
    return out
