"""Attention blocks of RoTri-Diff (the 3D Diffuser Actor / PPI forms).

- :class:`RotaryPositionEncoding3D`: the head dimension is split in thirds for x, y, z;
  each duplicated pairwise; applied to queries and keys only, so every logit depends on
  the relative 3D offset of its two tokens (translating all positions by one vector leaves
  the output unchanged). Positions are the workspace-normalised coordinates in [-1, 1].
  Frequencies: 3D Diffuser Actor's ``exp(-ln(10000) * 2i / (d/3))`` (``freq_range=None``),
  or geometrically spaced in ``freq_range = (lo, hi)`` [rad per normalised unit]. With a
  small head (d/3 = 8: four frequencies) the 3DDA form spans 1 ... 1e-3 rad/unit, so two
  tokens 1 cm apart differ by ~0.03 rad at most: attention cannot resolve the centimetre
  offsets a grasp needs. The configs use (1, 100): the finest wavelength ~2 cm.
- :class:`AdaLN`: FiLM as adaptive LayerNorm, SiLU -> Linear(d, 2d) zero-initialised, so
  a new block starts as plain LayerNorm; conditioned on diffusion timestep + proprioception.
- :class:`AttentionLayer`: pre-norm block whose queries attend to positional tokens
  (themselves and a context) with rotary relative attention, *in parallel* with a plain
  attention to non-positional tokens (language, RoTri); then a FiLM-ed feed-forward.
"""

from __future__ import annotations

import itertools
import math

import torch
import torch.nn.functional as F
from torch import nn


class RotaryPositionEncoding3D(nn.Module):
    def __init__(self, head_dim: int, freq_range: tuple[float, float] | None = None):
        super().__init__()
        if head_dim % 6:
            raise ValueError(f"rotary 3D needs a head dim divisible by 6. Got {head_dim}")
        d_axis = head_dim // 3
        if freq_range is None:
            inv = torch.exp(-math.log(10000.0) * torch.arange(0, d_axis, 2, dtype=torch.float32) / d_axis)
        else:
            lo, hi = float(freq_range[0]), float(freq_range[1])
            if not 0 < lo <= hi:
                raise ValueError(f"rotary freq_range must be 0 < lo <= hi. Got {freq_range!r}")
            inv = torch.logspace(math.log10(hi), math.log10(lo), d_axis // 2, dtype=torch.float32)
        self.register_buffer("inv_freq", inv, persistent=False)  # [d_axis / 2]

        self.register_buffer("pair_sign", torch.tensor([-1.0, 1.0]).repeat(head_dim // 2), persistent=False)

    def forward(self, pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """pos [B, N, 3] -> (cos, signed sin) [B, 1, N, head_dim], the form :func:`apply_rotary`
        takes: the sine carries the pair sign (-sin, +sin, ...) so that the rotation needs one
        swap of each pair instead of :func:`rotate_pairs`' negate-and-stack."""
        ang = pos[..., :, None] * self.inv_freq  # [B, N, 3, d_axis/2]
        ang = ang.repeat_interleave(2, dim=-1).flatten(-2)  # pairwise duplicated, x | y | z
        return ang.cos()[:, None], (ang.sin() * self.pair_sign)[:, None]


def rotate_pairs(x: torch.Tensor) -> torch.Tensor:
    """(x0, x1, x2, x3, ...) -> (-x1, x0, -x3, x2, ...): the 90-degree rotation of each pair
    (the reference form; :func:`apply_rotary` computes the same with a swap and a signed sine)."""
    x2 = x.unflatten(-1, (-1, 2))
    return torch.stack([-x2[..., 1], x2[..., 0]], -1).flatten(-2)


def swap_pairs(x: torch.Tensor) -> torch.Tensor:
    """(x0, x1, x2, x3, ...) -> (x1, x0, x3, x2, ...)."""
    return x.unflatten(-1, (-1, 2)).flip(-1).flatten(-2)


def apply_rotary(x: torch.Tensor, cos: torch.Tensor, ssin: torch.Tensor) -> torch.Tensor:
    """Rotate every pair of ``x`` by its angle: ``x cos + rotate_pairs(x) sin``, with the
    (cos, signed sin) of :class:`RotaryPositionEncoding3D` (bit for bit the same: the sign moves
    from the swapped entry to the sine). ``(cos, -ssin)`` rotates back."""
    return torch.addcmul(x * cos, swap_pairs(x), ssin)


class MultiHeadAttention(nn.Module):
    """Multi-head attention; with ``rotary`` the 3D positions rotate queries and keys.

    Keys / values can be projected once (:meth:`project_kv`) and reused: the context of the
    denoisers (scene, pointflow, language, RoTri) is fixed across the denoising steps.
    """

    def __init__(self, d_model: int, n_heads: int, rotary: bool, freq_range: tuple[float, float] | None = None,
                 rotary_values: bool = False):
        super().__init__()
        self.h, self.dh = n_heads, d_model // n_heads
        self.rotary_values = bool(rotary and rotary_values)
        self.q = nn.Linear(d_model, d_model)
        self.kv = nn.Linear(d_model, 2 * d_model)
        self.o = nn.Linear(d_model, d_model)
        self.rope = RotaryPositionEncoding3D(self.dh, freq_range) if rotary else None

    def project_q(self, x: torch.Tensor, pos: torch.Tensor | None) -> torch.Tensor:
        """[B, N, d] -> [B, H, N, dh] (rotated by pos when rotary)."""
        q = self.q(x).unflatten(-1, (self.h, self.dh)).transpose(1, 2)
        return apply_rotary(q, *self._cos_sin(pos)) if self.rope is not None else q

    def project_kv(self, ctx: torch.Tensor, pos: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """[B, N, d] -> keys, values [B, H, N, dh] (keys rotated when rotary; values too with ``rotary_values``)."""
        k, v = self.kv(ctx).unflatten(-1, (2, self.h, self.dh)).permute(2, 0, 3, 1, 4)
        if self.rope is None:
            return k, v
        cos, sin = self._cos_sin(pos)
        return apply_rotary(k, cos, sin), (apply_rotary(v, cos, sin) if self.rotary_values else v)

    def _cos_sin(self, pos):
        """pos [B, N, 3], or its precomputed (cos, sin) (shared by layers of one head size)."""
        return pos if isinstance(pos, tuple) else self.rope(pos)

    def attend(self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor | None,
               q_pos=None) -> torch.Tensor:
        """With ``rotary_values`` the values were rotated by their keys' positions; the output is
        rotated back by the query's (``q_pos``), so each value enters as R(p_key - p_query) v:
        the output sees the relative offsets of what it attended to, not only the weights."""
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=None if mask is None else mask[:, None])
        if self.rotary_values:
            cos, sin = self._cos_sin(q_pos)
            out = apply_rotary(out, cos, -sin)
        return self.o(out.transpose(1, 2).flatten(2))

    def forward(self, x: torch.Tensor, ctx: torch.Tensor, x_pos: torch.Tensor | None = None,
                ctx_pos: torch.Tensor | None = None, mask: torch.Tensor | None = None) -> torch.Tensor:
        """x [B, Nq, d] attends to ctx [B, Nk, d]; mask [B, Nq, Nk] or [B, 1, Nk] bool (True = attend)."""
        return self.attend(self.project_q(x, x_pos), *self.project_kv(ctx, ctx_pos), mask, x_pos)


class AdaLN(nn.Module):
    """LayerNorm modulated by a condition: LN(x) * (1 + scale) + shift; zero-initialised."""

    def __init__(self, d_model: int):
        super().__init__()
        self.norm = nn.LayerNorm(d_model, elementwise_affine=False)
        self.mod = nn.Sequential(nn.SiLU(), nn.Linear(d_model, 2 * d_model))
        nn.init.zeros_(self.mod[1].weight)
        nn.init.zeros_(self.mod[1].bias)

    def modulation(self, cond: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """cond [..., B, d] -> (1 + scale, shift), each [..., B, 1, d]. A leading axis batches
        several conditions (the sampler computes every denoising step's at once)."""
        scale, shift = self.mod(cond).unsqueeze(-2).chunk(2, dim=-1)
        return 1 + scale, shift

    def forward(self, x: torch.Tensor, cond: torch.Tensor | None = None,
                mod: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        """x [B, N, d]; cond [B, d], or its precomputed :meth:`modulation` ``mod``."""
        scale1, shift = mod if mod is not None else self.modulation(cond)
        return torch.addcmul(shift, self.norm(x), scale1)


class AttentionLayer(nn.Module):
    """Queries attend to positional tokens (rotary, or plain when ``rotary=False``) and, in
    parallel, to non-positional tokens; FiLM (AdaLN) on the query side; feed-forward."""

    def __init__(self, d_model: int, n_heads: int, ffn_mult: int = 2, rotary: bool = True, parallel: bool = True,
                 context: bool = True, freq_range: tuple[float, float] | None = None, rotary_values: bool = False):
        super().__init__()
        self.norm_q = AdaLN(d_model)
        self.norm_ctx = nn.LayerNorm(d_model) if context else None
        self.attn = MultiHeadAttention(d_model, n_heads, rotary, freq_range, rotary_values)
        self.par = MultiHeadAttention(d_model, n_heads, rotary=False) if parallel else None
        self.norm_par = nn.LayerNorm(d_model) if parallel else None
        self.norm_ff = AdaLN(d_model)
        self.ff = nn.Sequential(nn.Linear(d_model, ffn_mult * d_model), nn.GELU(), nn.Linear(ffn_mult * d_model, d_model))

    def modulations(self, cond: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """The FiLM of both norms for ``cond`` [..., B, d] (see :meth:`AdaLN.modulation`): pass one
        step's slice as ``forward(mods=...)`` to skip recomputing it."""
        return (*self.norm_q.modulation(cond), *self.norm_ff.modulation(cond))

    def _fused_projection(self, linears: tuple[nn.Linear, ...]) -> tuple[torch.Tensor, torch.Tensor]:
        """One weight / bias for several projections of the same input (one matmul instead of
        several). Without autograd the concatenation is cached until a weight changes (in-place
        updates bump ``_version``; replaced tensors change ``data_ptr``)."""
        if torch.is_grad_enabled():
            return torch.cat([m.weight for m in linears]), torch.cat([m.bias for m in linears])
        key = tuple((m.weight._version, m.bias._version, m.weight.data_ptr(), m.bias.data_ptr(),
                     m.weight.device) for m in linears)
        cached = self.__dict__.get("_fused")
        if cached is None or cached[0] != key:
            cached = (key, torch.cat([m.weight for m in linears]), torch.cat([m.bias for m in linears]))
            self.__dict__["_fused"] = cached
        return cached[1], cached[2]

    def _self_projections(self, h: torch.Tensor, x_pos, with_par: bool):
        """Queries, keys and values of the queries themselves (plus the parallel branch's queries
        when ``with_par``) in one matmul; rotary applied to the stacked q / k (/ v) at once."""
        attn = self.attn
        linears = (attn.q, attn.kv, self.par.q) if with_par else (attn.q, attn.kv)
        w, b = self._fused_projection(linears)
        y = F.linear(h, w, b)
        d = attn.h * attn.dh
        qkv = y[..., :3 * d].unflatten(-1, (3, attn.h, attn.dh)).permute(2, 0, 3, 1, 4)  # [3, B, H, N, dh]
        if attn.rope is not None:
            cos, ssin = attn._cos_sin(x_pos)
            n_rot = 3 if attn.rotary_values else 2
            rot = apply_rotary(qkv[:n_rot], cos, ssin)
            q, k = rot[0], rot[1]
            v = rot[2] if attn.rotary_values else qkv[2]
        else:
            q, k, v = qkv.unbind(0)
        pq = y[..., 3 * d:].unflatten(-1, (self.par.h, self.par.dh)).transpose(1, 2) if with_par else None
        return q, k, v, pq

    def static(self, ctx: torch.Tensor | None = None, ctx_pos: torch.Tensor | None = None,
               plain: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Project a fixed context once: keys / values of the positional and the plain tokens."""
        s = {}
        if ctx is not None:
            s["k"], s["v"] = self.attn.project_kv(self.norm_ctx(ctx), ctx_pos)
        if plain is not None and self.par is not None:
            s["pk"], s["pv"] = self.par.project_kv(self.norm_par(plain), None)
        return s

    def forward(self, x: torch.Tensor, cond: torch.Tensor, x_pos: torch.Tensor | None = None,
                ctx: torch.Tensor | None = None, ctx_pos: torch.Tensor | None = None,
                mask: torch.Tensor | None = None, plain: torch.Tensor | None = None,
                plain_mask: torch.Tensor | None = None, self_attend: bool = True,
                static: dict[str, torch.Tensor] | None = None,
                mods: tuple[torch.Tensor, ...] | None = None) -> torch.Tensor:
        """One block.

        Args:
            x: [B, Nq, d] queries; x_pos [B, Nq, 3] their normalised positions (rotary), or the
                (cos, sin) of :class:`RotaryPositionEncoding3D` for them.
            cond: [B, d] FiLM condition (timestep + proprioception embedding).
            ctx / ctx_pos: [B, Nc, d] / [B, Nc, 3] positional context that changes per call.
            mask: [B, Nq|1, keys] over the keys in the order [queries, ctx, static context].
            plain / plain_mask: [B, Np, d] non-positional tokens and their mask [B, Nq|1, Np].
            self_attend: include the queries themselves among the keys.
            static: :meth:`static` of a fixed context (appended after ``ctx``; its plain part
                replaces ``plain``).
            mods: this block's precomputed :meth:`modulations` (then ``cond`` is not used).
        """
        static = static or {}
        if self.attn.rope is not None and torch.is_tensor(x_pos):
            x_pos = self.attn.rope(x_pos)  # (cos, sin) once for the queries' projections
        mq, mff = (mods[:2], mods[2:]) if mods is not None else (None, None)
        h = self.norm_q(x, cond, mq)
        with_par = self.par is not None and ("pk" in static or plain is not None)
        ks, vs = [], []
        q = pq = None
        if self_attend:
            q, k, v, pq = self._self_projections(h, x_pos, with_par)
            ks.append(k)
            vs.append(v)
        if ctx is not None:
            k, v = self.attn.project_kv(self.norm_ctx(ctx) if self.norm_ctx is not None else ctx, ctx_pos)
            ks.append(k)
            vs.append(v)
        if "k" in static:
            ks.append(static["k"])
            vs.append(static["v"])
        if q is None:
            q = self.attn.project_q(h, x_pos)
        a = self.attn.attend(q, torch.cat(ks, 2) if len(ks) > 1 else ks[0],
                             torch.cat(vs, 2) if len(vs) > 1 else vs[0], mask, x_pos)
        if with_par:
            pk, pv = (static["pk"], static["pv"]) if "pk" in static else self.par.project_kv(self.norm_par(plain), None)
            if pq is None:
                pq = self.par.project_q(h, None)
            a = a + self.par.attend(pq, pk, pv, plain_mask)
        x = x + a
        return x + self.ff(self.norm_ff(x, cond, mff))


def mlp(d_in: int, d: int, d_out: int | None = None, layers: int = 3) -> nn.Sequential:
    """The three-layer MLPs of the observation encoder (proprioception, F0, R0)."""
    dims = [d_in] + [d] * (layers - 1) + [d_out or d]
    mods = []
    for i, (a, b) in enumerate(itertools.pairwise(dims)):
        mods.append(nn.Linear(a, b))
        if i < layers - 1:
            mods.append(nn.GELU())
    return nn.Sequential(*mods)


class SinusoidalEmbedding(nn.Module):
    """Diffusion timestep -> [B, d] (sinusoid, then a two-layer MLP)."""

    def __init__(self, d_model: int):
        super().__init__()
        self.d = d_model
        self.mlp = nn.Sequential(nn.Linear(d_model, d_model), nn.SiLU(), nn.Linear(d_model, d_model))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.d // 2
        f = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device, dtype=torch.float32) / half)
        a = t.float()[:, None] * f
        return self.mlp(torch.cat([a.sin(), a.cos()], -1))
