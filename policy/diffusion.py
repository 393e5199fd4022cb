"""Diffusion of keypose and dense action tokens with diffusers' schedulers.

DDPM with 1000 training steps and epsilon prediction. Each action token is 10-D:
``[xyz (3), 6D rotation (6), gripper (1)]`` in normalised units; xyz and gripper follow
the ``scaled_linear`` beta schedule, the 6D rotation ``squaredcos_cap_v2`` (3D Diffuser
Actor's split). Inference uses DDIM (default 20 steps, eta = 0: deterministic) or DDPM
(stochastic: its per-step noise comes from a seeded generator).
"""

from __future__ import annotations

import torch
from diffusers import DDIMScheduler, DDPMScheduler

from policy.configs import PolicyConfig
from rotri_exec.exceptions import ConfigError

ACTION_DIM = 10
POS_DIMS = [0, 1, 2, 9]  # xyz + gripper
ROT_DIMS = [3, 4, 5, 6, 7, 8]  # 6D rotation


class ActionDiffusion:
    """Noise for training and the reverse process for sampling, per dimension group."""

    def __init__(self, cfg: PolicyConfig):
        # clip_sample: the x0 estimate is clipped to [-1, 1] (every token dimension is normalised
        # into it); without it the first steps divide by sqrt(alpha_bar_T) ~ 0 (squaredcos_cap_v2)
        # and the error of epsilon blows up into metres.
        # Object-centric positions span up to twice the workspace box: clipped to [-2, 2] there.
        kw = {"num_train_timesteps": cfg.num_train_timesteps, "prediction_type": "epsilon", "clip_sample": True,
              "clip_sample_range": 2.0 if cfg.object_centric else 1.0}
        self.cfg = cfg
        self.train_pos = DDPMScheduler(beta_schedule=cfg.pos_beta_schedule, **kw)
        self.train_rot = DDPMScheduler(beta_schedule=cfg.rot_beta_schedule, **kw)
        # per-dimension sqrt(abar_t) and sqrt(1 - abar_t) [T, 10] of the two groups (eps <-> x0)
        ab = torch.empty(cfg.num_train_timesteps, ACTION_DIM)
        ab[:, POS_DIMS] = self.train_pos.alphas_cumprod[:, None]
        ab[:, ROT_DIMS] = self.train_rot.alphas_cumprod[:, None]
        self._sqrt_ab, self._sqrt_1m_ab = ab.sqrt(), (1 - ab).sqrt()
        self._samplers: dict[tuple[str, int], Sampler] = {}

    @property
    def num_train_timesteps(self) -> int:
        return self.cfg.num_train_timesteps

    def add_noise(self, x: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """x, noise [B, N, 10]; t [B] int -> noisy x."""
        out = torch.empty_like(x)
        out[..., POS_DIMS] = self.train_pos.add_noise(x[..., POS_DIMS], noise[..., POS_DIMS], t)
        out[..., ROT_DIMS] = self.train_rot.add_noise(x[..., ROT_DIMS], noise[..., ROT_DIMS], t)
        return out

    def eps_from_sample(self, x: torch.Tensor, x0: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """The epsilon that takes clean ``x0`` to noisy ``x`` at timesteps ``t`` [B] (per dimension
        group): eps = (x - sqrt(abar_t) x0) / sqrt(1 - abar_t)."""
        shape = (-1, *([1] * (x.dim() - 2)), ACTION_DIM)
        a = self._sqrt_ab.to(x.device, x.dtype)[t].reshape(shape)
        b = self._sqrt_1m_ab.to(x.device, x.dtype)[t].reshape(shape)
        return (x - a * x0) / b

    def sampler(self, kind: str | None = None, steps: int | None = None) -> Sampler:
        """The inference schedulers for ``kind`` / ``steps`` (built once, then reused: building a
        diffusers scheduler from its config costs milliseconds, and the steps keep no state)."""
        key = (kind or self.cfg.scheduler, steps or self.cfg.num_inference_steps)
        if key not in self._samplers:
            self._samplers[key] = Sampler(self, *key)
        return self._samplers[key]


class Sampler:
    """A pair of inference schedulers (pos, rot) with their timesteps set."""

    def __init__(self, diff: ActionDiffusion, kind: str, steps: int):
        if kind not in ("ddim", "ddpm"):
            raise ConfigError(f"`scheduler` must be 'ddim' or 'ddpm'. Got {kind!r}")
        if not 0 < steps <= diff.num_train_timesteps:
            raise ConfigError(f"`num_inference_steps` must be in [1, {diff.num_train_timesteps}]. Got {steps}")
        cls = DDIMScheduler if kind == "ddim" else DDPMScheduler
        self.kind = kind
        # DDIM: "trailing" spacing so that the first step starts from t = T-1 (pure noise)
        extra = {"timestep_spacing": "trailing"} if kind == "ddim" else {}
        self.pos = cls.from_config(diff.train_pos.config, **extra)
        self.rot = cls.from_config(diff.train_rot.config, **extra)
        self.pos.set_timesteps(steps)
        self.rot.set_timesteps(steps)

    @property
    def timesteps(self) -> torch.Tensor:
        return self.pos.timesteps

    def step(self, eps: torch.Tensor, t: int, x: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        out = torch.empty_like(x)
        out[..., POS_DIMS] = self.pos.step(eps[..., POS_DIMS], t, x[..., POS_DIMS], generator=generator).prev_sample
        out[..., ROT_DIMS] = self.rot.step(eps[..., ROT_DIMS], t, x[..., ROT_DIMS], generator=generator).prev_sample
        return out
