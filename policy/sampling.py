"""The reverse diffusion of RoTri-Diff: encode once, denoise only the action tokens.

Scene, language, F0 and R0 are encoded once per observation; with
``guidance_per_step=False`` the pointflow and RoTri segment are computed once too (the
fast mode; the paper recomputes them in every denoising step, ``guidance_per_step=True``).
"""

from __future__ import annotations

import torch

from policy.geometry import matrix_to_quat, sixd_to_matrix
from policy.model import RoTriDiffNet


def noise_shape(net: RoTriDiffNet, batch: int = 1) -> tuple[int, int, int]:
    """[B, 2 h_k + 2 h_c, 10] (keyposes first; no keypose part without the keypose module)."""
    c = net.cfg
    return batch, 2 * c.h_k * int(c.keypose_module) + 2 * c.h_c, 10


def decode_tokens(net: RoTriDiffNet, x: torch.Tensor, anchor: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """[B, N, 10] normalised tokens relative to ``anchor`` [B, 3] (or per arm [B, 2, 3]) -> (poses
    [B, N/2, 2, 7] metric, gripper [B, N/2, 2] in [0, 1])."""
    nz = net.normalizer
    B = x.shape[0]
    x = x.reshape(B, -1, 2, 10)
    anchor = anchor[:, None] if anchor.dim() == 3 else anchor[:, None, None]
    quat = matrix_to_quat(sixd_to_matrix(x[..., 3:9]))
    # the absolute position is kept inside the fitted workspace box (the x0 clip bounds the relative one)
    pose = torch.cat([nz.unpos((x[..., :3] + anchor).clamp(-1.0, 1.0)), quat], -1)
    return pose, nz.ununit(x[..., 9]).clamp(0.0, 1.0)


@torch.no_grad()
def sample(net: RoTriDiffNet, obs: dict, noise: torch.Tensor | None = None,
           generator: torch.Generator | None = None, scheduler: str | None = None,
           steps: int | None = None) -> dict[str, torch.Tensor]:
    """Run the hierarchical reverse process.

    Returns metric tensors: ``kp_pose`` [B, h_k, 2, 7], ``kp_gripper`` [B, h_k, 2], ``kp_offset``
    [B, h_k] (steps), ``dense_pose`` [B, h_c, 2, 7], ``dense_gripper`` [B, h_c, 2], ``pointflow``
    [B, h_k, Nq, 3], ``rotri`` [B, n_r, 21] (sign-continuous, not canonicalised) or absent.
    """
    c, nz = net.cfg, net.normalizer
    cache = net.encode(obs)
    B = cache.scene.shape[0]
    kp_offset = net.kp_offsets_from_timing(cache)
    sampler = net.diffusion.sampler(scheduler, steps)
    shape = noise_shape(net, B)
    if noise is None:
        noise = torch.randn(shape, generator=generator)
    if tuple(noise.shape) != shape:
        raise ValueError(f"noise must have shape {shape}. Got {tuple(noise.shape)}")
    x = noise.to(cache.scene.device, cache.scene.dtype)  # keyposes and dense actions, one tensor
    n_kp = 2 * c.h_k if c.keypose_module else 0
    g = None if c.guidance_per_step else net.guide(cache, net.condition(cache, None), kp_offset)
    # every step's FiLM condition and block modulations at once (they depend only on t)
    ts = [int(t) for t in sampler.timesteps]
    tb_all = torch.tensor(ts, dtype=torch.long, device=x.device)[:, None].expand(-1, B)  # [S, B]
    conds = cache.proprio + net.time_emb(tb_all.reshape(-1)).view(len(ts), B, -1)  # [S, B, d]
    mods = net.denoiser_modulations(conds)
    for i, t in enumerate(ts):
        tb = tb_all[i]
        if c.guidance_per_step:
            g = net.guide(cache, conds[i], kp_offset)
        out_kp, out_d = net.denoise_raw(cache, g, x[:, :n_kp] if n_kp else None, x[:, n_kp:], conds[i],
                                        [tuple(m[i] for m in layer) for layer in mods])
        out = torch.cat([out_kp, out_d], 1) if n_kp else out_d
        eps = net.diffusion.eps_from_sample(x, out, tb) if c.denoiser_output == "sample" else out
        x = sampler.step(eps, t, x, generator)  # both token kinds in one scheduler call per group
    x_kp, x_d = (x[:, :n_kp], x[:, n_kp:]) if n_kp else (None, x)
    out = {"kp_offset": kp_offset, "pointflow": nz.unpos(g.pointflow + cache.anchor[:, None, None])}
    out["dense_pose"], out["dense_gripper"] = decode_tokens(net, x_d, cache.arm_anchor)
    if x_kp is not None:
        out["kp_pose"], out["kp_gripper"] = decode_tokens(net, x_kp, cache.arm_anchor)
    if g.rotri is not None:
        out["rotri"] = g.rotri
    return out
