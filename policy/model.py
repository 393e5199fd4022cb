"""The RoTri-Diff network: observation encoder, pointflow, autoregressive RoTri, keypose
and continuous-action denoisers (paper, Sec. "Hierarchical Diffusion Model").

Per observation (cached across denoising steps, :meth:`RoTriDiffNet.encode`):
PointNet++ scene tokens (latent + 3D position) that attend to themselves (rotary) and to
language (parallel attention); language tokens; proprioception, F0 and R0 through separate
three-layer MLPs (R0 after the multi-object aggregator); a keypose-timing head.

Guidance (:meth:`guide`, per denoising step when ``guidance_per_step``, else once):
(1) pointflow: F0 tokens attend to the scene, an MLP predicts 12-D per point (xyz at the
h_k keyposes, as an offset from F0), regressed; (2) RoTri: keypose segment by keypose
segment, the segment's per-step Delta R is predicted from the previous segment's final
RoTri (R_cur first) attending to the scene, and accumulated R_t = R_{t-1} + Delta R_t.

Denoising (:meth:`denoise`, every step): noised keypose tokens (one per arm and keypose,
positioned at their noisy xyz) attend to the scene, the pointflow, the two arms' current
state tokens (at their TCPs, as 3D Diffuser Actor's gripper-history tokens) and, per keypose, the
RoTri token at that keypose's step; noised continuous tokens attend to everything before:
scene, pointflow, the keypose tokens and the whole RoTri segment. FiLM (AdaLN) from the
diffusion timestep + proprioception conditions every block.

Our addition (documented deviation): the paper does not say how keypose *times* are known
at inference, which the segment-wise RoTri needs. A timing head regresses the step offset
of each keypose (monotone, softplus increments); training segments use the true offsets.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from policy.attention import AttentionLayer, SinusoidalEmbedding, mlp
from policy.configs import PolicyConfig
from policy.diffusion import ACTION_DIM, ActionDiffusion
from policy.encoders.dino import DinoPointFeatures
from policy.encoders.language import CLIPTextEncoder, LearnedTextEncoder
from policy.encoders.pointnet2 import PointNet2Encoder, farthest_point_sample
from policy.geometry import pose7_to_pose9
from policy.losses import compute_losses
from policy.normalizer import Normalizer
from policy.rotri_aggregator import RoTriAggregator
from rotri_exec.exceptions import InvalidInput

log = logging.getLogger(__name__)

SA_KEYS = ("sa1_centroids", "sa1_groups", "sa2_centroids", "sa2_groups")


@dataclass
class ObsCache:
    """Per-observation tokens (normalised units), reused by every denoising step."""

    scene: torch.Tensor  # [B, Ns, d]
    scene_pos: torch.Tensor  # [B, Ns, 3] in [-1, 1]
    scene_plain: torch.Tensor  # [B, Ns, d] latent + position embedding (for non-positional queries)
    lang: torch.Tensor  # [B, L, d]
    lang_mask: torch.Tensor  # [B, L] bool
    proprio: torch.Tensor  # [B, d]
    f0: torch.Tensor  # [B, Nq, d]
    f0_pos: torch.Tensor  # [B, Nq, 3]
    r0: torch.Tensor | None  # [B, 1, d]
    r_cur: torch.Tensor  # [B, 21] metric RoTri at the current step
    kp_offset_pred: torch.Tensor  # [B, h_k] predicted keypose offsets in units of h_c
    anchor: torch.Tensor  # [B, 3] origin of the positions above (normalised units), see RoTriDiffNet.anchor
    # [B, 2, 3] origin of each arm's action tokens (left first): the anchor itself for both arms,
    # or each arm's own object with ``arm_anchors``
    arm_anchor: torch.Tensor
    state: torch.Tensor  # [B, 2, d] one token per arm (its TCP pose and gripper), for the denoisers
    state_pos: torch.Tensor  # [B, 2, 3] at the current TCP positions
    pf_idx: torch.Tensor  # [B, P] F0 points whose pointflow the denoisers attend to


@dataclass
class Guidance:
    pointflow: torch.Tensor  # [B, h_k, Nq, 3] normalised
    pf_ctx: torch.Tensor  # [B, h_k * P, d]
    pf_ctx_pos: torch.Tensor  # [B, h_k * P, 3]
    drotri: torch.Tensor | None  # [B, n_r, 21] normalised deltas
    rotri: torch.Tensor | None  # [B, n_r, 21] metric RoTri timeline
    rotri_tokens: torch.Tensor | None  # [B, n_r, d]
    kp_rotri_tokens: torch.Tensor | None  # [B, h_k, d]
    kv: dict | None = None  # per-layer projected context of the denoisers (filled on first use)


def segment_ids(kp_offset: torch.Tensor, stride: int, n_r: int) -> tuple[torch.Tensor, torch.Tensor]:
    """RoTri timeline segmentation by keyposes.

    Args:
        kp_offset: [B, h_k] steps from now to each keypose (>= 1).
    Returns:
        (seg [B, n_r] segment of each timeline token, 0..h_k;
         kp_index [B, h_k] timeline index of the RoTri at each keypose, -1 = R_cur).
    """
    kp_index = torch.clamp(kp_offset // stride - 1, max=n_r - 1)
    n = torch.arange(n_r, device=kp_offset.device)
    seg = (kp_index[:, None, :] < n[None, :, None]).sum(-1)
    return seg, kp_index


def accumulate_rotri(r_cur: torch.Tensor, deltas: torch.Tensor) -> torch.Tensor:
    """R_n = R_cur + sum_{m <= n} Delta R_m: r_cur [B, 21], deltas [B, n, 21] -> [B, n, 21]."""
    return r_cur[:, None] + torch.cumsum(deltas, 1)


class RoTriDiffNet(nn.Module):
    def __init__(self, cfg: PolicyConfig):
        super().__init__()
        self.cfg = c = cfg
        d, H = c.d_model, c.n_heads
        fr, rv = c.rope_freq_range, c.rotary_values
        self.normalizer = Normalizer()
        self.diffusion = ActionDiffusion(c)
        in_feat = 3
        if c.feature == "dino":
            self.dino = DinoPointFeatures(c.dino_path)
            in_feat = self.dino.dim
        self.scene_enc = PointNet2Encoder(in_feat, d, (c.sa1_points, c.sa1_radius, c.sa1_samples),
                                          (c.sa2_points, c.sa2_radius, c.sa2_samples), c.sa_channels)
        self.lang = (CLIPTextEncoder(c.clip_path, d, c.max_tokens) if c.language == "clip"
                     else LearnedTextEncoder(d, c.vocab_size, c.max_tokens, H))
        self.obs_layers = nn.ModuleList(AttentionLayer(d, H, c.ffn_mult, context=False, freq_range=fr, rotary_values=rv) for _ in range(c.n_obs_layers))
        self.proprio_mlp = mlp(2 * ACTION_DIM, d)
        self.state_mlp = mlp(ACTION_DIM, d, layers=2)  # per-arm state tokens at the current TCPs
        self.time_emb = SinusoidalEmbedding(d)
        self.f0_mlp = mlp(3, d)
        if c.object_summary:
            self.f0_point_mlp = mlp(3, d)  # PointNet global feature of F0 (max-pooled)
            self.f0_summary = nn.Linear(d, d)
        self.pf_layers = nn.ModuleList(AttentionLayer(d, H, c.ffn_mult, freq_range=fr, rotary_values=rv) for _ in range(c.n_pf_layers))
        self.pf_head = mlp(d, d, 3 * c.h_k, layers=2)
        self.kp_emb = nn.Parameter(0.02 * torch.randn(c.h_k, d))
        self.arm_emb = nn.Parameter(0.02 * torch.randn(2, d))
        self.timing_head = mlp(3 * d, d, c.h_k, layers=2)
        self.register_buffer("pf_ctx_idx", torch.linspace(0, c.n_q - 1, c.pf_context_points).round().long(),
                             persistent=False)
        if c.rotri != "off":
            self.scene_pos_mlp = mlp(3, d, layers=2)  # absolute position for the non-positional RoTri queries
            self.aggregator = RoTriAggregator(d, H, c.n_agg_layers)
            self.r0_mlp = mlp(21, d)
            self.r_state_mlp = mlp(21, d)
            self.rotri_step_emb = nn.Parameter(0.02 * torch.randn(c.n_rotri_tokens, d))
            self.rotri_layers = nn.ModuleList(AttentionLayer(d, H, c.ffn_mult, rotary=False)
                                              for _ in range(max(c.n_rotri_layers, 1)))
            self.rotri_head = mlp(d, d, 21, layers=2)
        if c.keypose_module:
            self.kp_in = mlp(ACTION_DIM, d, layers=2)
            self.kp_layers = nn.ModuleList(AttentionLayer(d, H, c.ffn_mult, freq_range=fr, rotary_values=rv) for _ in range(c.n_kp_layers))
            self.kp_head = mlp(d, d, ACTION_DIM, layers=2)
        self.dense_in = mlp(ACTION_DIM, d, layers=2)
        self.dense_step_emb = nn.Parameter(0.02 * torch.randn(c.h_c, d))
        self.dense_layers = nn.ModuleList(AttentionLayer(d, H, c.ffn_mult, freq_range=fr, rotary_values=rv)
                                          for _ in range(c.n_dense_layers))
        self.dense_head = mlp(d, d, ACTION_DIM, layers=2)

    # ---- normalisation helpers -------------------------------------------------
    def anchor(self, f0: torch.Tensor) -> torch.Tensor:
        """[B, Nq, 3] metric F0 -> [B, 3] origin of the network's frame in normalised units: the
        centre of F0's axis-aligned bounding box with ``object_centric`` (every position the network
        sees or predicts is relative to the object as first observed), else the workspace centre
        (zeros). Not the mean: F0 comes from the observed (visible) surface, whose density is
        biased towards the cameras (2.7 cm off the tray's centre on one lift_tray seed, and ~0.6 cm
        of jitter between two draws of 200 points); the box centre is within a millimetre."""
        if self.cfg.object_centric:
            p = self.normalizer.pos(f0)
            return 0.5 * (p.amax(1) + p.amin(1))
        return f0.new_zeros(f0.shape[0], 3)

    def arm_anchors(self, obs: dict, anchor: torch.Tensor) -> torch.Tensor:
        """[B, 2, 3] normalised origin of each arm's actions: the box centre of obs['arm_f0'] [B, 2, Nq, 3]
        per arm with ``arm_anchors``, else ``anchor`` [B, 3] for both."""
        if not self.cfg.arm_anchors:
            return anchor[:, None].expand(-1, 2, -1)
        if "arm_f0" not in obs:
            raise InvalidInput("arm_f0", "the config has arm_anchors=True: the batch needs each arm's object "
                               "points [B, 2, Nq, 3] (episodes converted with --arm-objects LEFT RIGHT)")
        f = obs["arm_f0"]
        return self.anchor(f.reshape(-1, *f.shape[2:])).view(f.shape[0], 2, 3)

    def arm_shift(self, cache: ObsCache, n_tokens: int) -> torch.Tensor:
        """[B, n_tokens, 3] what turns an action token's position (relative to its arm's anchor) into
        the shared frame the scene is in (tokens step-major, left then right)."""
        d = cache.arm_anchor - cache.anchor[:, None]  # [B, 2, 3]
        return d.repeat(1, n_tokens // 2, 1)

    def actions(self, tcp: torch.Tensor, grip: torch.Tensor, anchor: torch.Tensor) -> torch.Tensor:
        """tcp [B, ..., 2, 7], grip [B, ..., 2] (metric), anchor [B, 3] (or per arm [B, 2, 3]) ->
        [B, ..., 2, 10] action tokens (normalised, positions relative to the anchor)."""
        p9 = pose7_to_pose9(tcp)
        if anchor.dim() == 3:  # per arm
            a = anchor.reshape(anchor.shape[0], *([1] * (tcp.dim() - 3)), 2, 3)
        else:
            a = anchor.reshape(anchor.shape[0], *([1] * (tcp.dim() - 2)), 3)
        return torch.cat([self.normalizer.pos(p9[..., :3]) - a, p9[..., 3:], self.normalizer.unit(grip)[..., None]],
                         -1)

    # ---- per observation ---------------------------------------------------------
    def encode(self, obs: dict) -> ObsCache:
        """obs: points [B, N, 3], colors [B, N, 3], instruction list[str], tcp [B, 2, 7], gripper [B, 2],
        f0 [B, Nq, 3], r0 [B, M, 21], r0_mask [B, M], r_cur [B, 21] (metric units)."""
        c, nz = self.cfg, self.normalizer
        B = obs["points"].shape[0]
        feats = self.dino(obs) if c.feature == "dino" else nz.unit(obs["colors"])
        idx = {k: obs[k] for k in SA_KEYS} if all(k in obs for k in SA_KEYS) else None
        spos_m, scene = self.scene_enc(obs["points"], feats, idx)
        anchor = self.anchor(obs["f0"])
        arm_anchor = self.arm_anchors(obs, anchor)
        spos = nz.pos(spos_m) - anchor[:, None]
        lang, lmask = self.lang(obs["instruction"])
        state = self.actions(obs["tcp"], obs["gripper"], anchor)  # [B, 2, 10]: its positions place the state tokens
        own = self.actions(obs["tcp"], obs["gripper"], arm_anchor) if c.arm_anchors else state  # each arm's frame
        proprio = self.proprio_mlp(own.reshape(B, -1))
        f0_pos = nz.pos(obs["f0"]) - anchor[:, None]
        if c.object_summary:
            proprio = proprio + self.f0_summary(self.f0_point_mlp(f0_pos).amax(1))
        state_tok = self.state_mlp(own) + self.arm_emb
        lplain_mask = lmask[:, None]
        for layer in self.obs_layers:
            scene = layer(scene, proprio, spos, plain=lang, plain_mask=lplain_mask)
        r0 = None
        if c.rotri != "off":
            r0 = self.r0_mlp(self.aggregator(nz.rotri(obs["r0"]), obs["r0_mask"].bool()))[:, None]
        lmean = (lang * lmask[..., None]).sum(1) / lmask.sum(1, keepdim=True).clamp(min=1)
        timing = torch.cumsum(F.softplus(self.timing_head(torch.cat([scene.mean(1), proprio, lmean], -1))), -1)
        plain = scene + self.scene_pos_mlp(spos) if c.rotri != "off" else scene
        return ObsCache(scene, spos, plain, lang, lmask, proprio, self.f0_mlp(f0_pos),
                        f0_pos, r0, obs["r_cur"], timing, anchor, arm_anchor, state_tok, state[..., :3],
                        self._pf_idx(f0_pos))

    def _pf_idx(self, f0_pos: torch.Tensor) -> torch.Tensor:
        """[B, Nq, 3] -> [B, P]: farthest point sampling of F0 (its extremes -- the edges a grasp
        needs -- come first) with ``pf_context='fps'``, else a fixed evenly spaced subset."""
        if self.cfg.pf_context == "fps":
            return farthest_point_sample(f0_pos, self.cfg.pf_context_points)
        return self.pf_ctx_idx.expand(f0_pos.shape[0], -1)

    def kp_offsets_from_timing(self, cache: ObsCache) -> torch.Tensor:
        """[B, h_k] predicted keypose offsets in steps (>= 1)."""
        return torch.clamp(torch.round(cache.kp_offset_pred * self.cfg.h_c), min=1).long()

    def _plain(self, cache: ObsCache, extra: list[torch.Tensor]) -> torch.Tensor:
        return torch.cat([cache.lang] + extra, 1)

    # ---- guidance: pointflow + autoregressive RoTri --------------------------------
    def guide(self, cache: ObsCache, cond: torch.Tensor, kp_offset: torch.Tensor,
              gt_drotri: torch.Tensor | None = None) -> Guidance:
        """Pointflow and RoTri for one denoising step (or once per observation).

        Args:
            cond: [B, d] FiLM condition.
            kp_offset: [B, h_k] keypose step offsets (ground truth in training, predicted at inference).
            gt_drotri: [B, n_r, 21] normalised true deltas: with ``rotri_teacher_forcing`` the segments
                are conditioned on true starts (one parallel pass); otherwise on their own predictions.
        """
        c, nz = self.cfg, self.normalizer
        B = cache.scene.shape[0]
        lm = cache.lang_mask[:, None]
        x = cache.f0
        for layer in self.pf_layers:
            x = layer(x, cond, cache.f0_pos, ctx=cache.scene, ctx_pos=cache.scene_pos, plain=cache.lang, plain_mask=lm,
                      self_attend=False)  # F0 tokens attend to the scene
        off = self.pf_head(x).view(B, c.n_q, c.h_k, 3).permute(0, 2, 1, 3)
        pf = cache.f0_pos[:, None] + off  # [B, h_k, Nq, 3]
        idx = cache.pf_idx  # [B, P] the context points of F0
        xs = torch.gather(x, 1, idx[..., None].expand(-1, -1, c.d_model))
        pf_ctx = (xs[:, None] + self.kp_emb[None, :, None]).reshape(B, -1, c.d_model)
        pf_ctx_pos = torch.gather(pf, 2, idx[:, None, :, None].expand(-1, c.h_k, -1, 3)).detach().reshape(B, -1, 3)
        if c.rotri == "off":
            return Guidance(pf, pf_ctx, pf_ctx_pos, None, None, None, None)
        seg, kp_index = segment_ids(kp_offset, c.rotri_stride, c.n_rotri_tokens)
        same = seg[:, :, None] == seg[:, None, :]  # [B, n_r, n_r] self-attention within a segment
        mask = torch.cat([same, torch.ones(B, c.n_rotri_tokens, cache.scene.shape[1], dtype=torch.bool,
                                           device=seg.device)], -1)
        plain = self._plain(cache, [cache.r0])
        pmask = torch.cat([cache.lang_mask, torch.ones(B, 1, dtype=torch.bool, device=seg.device)], 1)[:, None]

        statics = [layer.static(cache.scene_plain, None, plain) for layer in self.rotri_layers]  # once per chain

        def run(start_tok: torch.Tensor) -> torch.Tensor:  # start_tok [B, n_r, 21] metric
            h = self.rotri_step_emb + self.r_state_mlp(nz.rotri(start_tok))
            for layer, st in zip(self.rotri_layers, statics):
                h = layer(h, cond, None, mask=mask, plain_mask=pmask, static=st)
            return self.rotri_head(h)

        r_cur = cache.r_cur
        if self.training and c.rotri_teacher_forcing and gt_drotri is not None:
            gt = accumulate_rotri(r_cur, nz.undrotri(gt_drotri))  # [B, n_r, 21]
            # start of token n's segment: R after the last token of the previous segments
            prev = torch.cat([r_cur[:, None], gt], 1)  # prev[:, k] = R after k tokens
            n_before = (seg[:, None, :] < seg[:, :, None]).sum(-1)  # tokens in earlier segments
            start = torch.gather(prev, 1, n_before[..., None].expand(-1, -1, 21))
            drot = run(start)
        else:
            drot = torch.zeros(B, c.n_rotri_tokens, 21, device=r_cur.device)
            start = r_cur
            for j in range(c.h_k + 1):  # keypose segment by keypose segment
                in_seg = (seg == j)[..., None]
                if not bool(in_seg.any()):
                    continue
                d_j = run(start[:, None].expand(-1, c.n_rotri_tokens, -1))
                drot = torch.where(in_seg, d_j, drot)
                start = start + (nz.undrotri(d_j) * in_seg).sum(1)  # final RoTri of segment j
        rotri = accumulate_rotri(r_cur, nz.undrotri(drot))
        rtok = self.r_state_mlp(nz.rotri(rotri)) + self.rotri_step_emb
        with_cur = torch.cat([r_cur[:, None], rotri], 1)
        r_kp = torch.gather(with_cur, 1, (kp_index + 1)[..., None].expand(-1, -1, 21))
        kp_tok = self.r_state_mlp(nz.rotri(r_kp)) + self.kp_emb
        return Guidance(pf, pf_ctx, pf_ctx_pos, drot, rotri, rtok, kp_tok)

    # ---- denoising ----------------------------------------------------------------
    def _static_context(self, cache: ObsCache, g: Guidance) -> dict:
        """Keys / values of everything the denoisers attend to that is fixed for this guidance:
        scene + pointflow (rotary) and language / R0 / RoTri (plain), projected once per layer."""
        c = self.cfg
        B, dev = cache.scene.shape[0], cache.scene.device
        ctx = torch.cat([cache.scene, g.pf_ctx, cache.state], 1)
        ctx_pos = torch.cat([cache.scene_pos, g.pf_ctx_pos, cache.state_pos], 1)
        ones = lambda n, q=1: torch.ones(B, q, n, dtype=torch.bool, device=dev)
        kv = {"kp": [], "dense": []}
        if c.keypose_module:
            plain, pmask = [cache.lang], [cache.lang_mask[:, None].expand(-1, 2 * c.h_k, -1)]
            if c.rotri != "off":  # R0 and, per keypose, only the RoTri token at that keypose's step
                own = torch.eye(c.h_k, dtype=torch.bool, device=dev).repeat_interleave(2, 0)  # [2h_k, h_k]
                plain += [cache.r0, g.kp_rotri_tokens]
                pmask += [ones(1, 2 * c.h_k), own[None].expand(B, -1, -1)]
            plain = torch.cat(plain, 1)
            kv["kp_mask"] = torch.cat(pmask, -1)
            kv["kp"] = [layer.static(ctx, ctx_pos, plain) for layer in self.kp_layers]
        plain, pmask = [cache.lang], [cache.lang_mask[:, None]]
        if c.rotri == "full":
            plain += [cache.r0, g.rotri_tokens]
            pmask += [ones(1 + c.n_rotri_tokens)]
        plain = torch.cat(plain, 1)
        kv["dense_mask"] = torch.cat(pmask, -1)
        kv["dense"] = [layer.static(ctx, ctx_pos, plain) for layer in self.dense_layers]
        return kv

    def denoise(self, cache: ObsCache, g: Guidance, x_kp: torch.Tensor | None, x_dense: torch.Tensor,
                cond: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor | None, torch.Tensor]:
        """Epsilon of the noised tokens.

        Args:
            x_kp: [B, 2 * h_k, 10] noised keyposes (keypose-major, left then right), or None.
            x_dense: [B, 2 * h_c, 10] noised continuous actions.
            cond: [B, d] timestep + proprioception embedding.
            t: [B] diffusion timesteps (for the ``sample`` parameterisation's conversion).
        """
        eps_kp, eps_d = self.denoise_raw(cache, g, x_kp, x_dense, cond)
        if self.cfg.denoiser_output == "sample":  # the heads estimate x0; epsilon follows from it
            conv = self.diffusion.eps_from_sample
            eps_kp = conv(x_kp, eps_kp, t) if eps_kp is not None else None
            eps_d = conv(x_dense, eps_d, t)
        return eps_kp, eps_d

    def denoiser_layers(self) -> list:
        """The blocks that run in every denoising step (keypose, then dense)."""
        return [*(self.kp_layers if self.cfg.keypose_module else []), *self.dense_layers]

    def denoiser_modulations(self, cond: torch.Tensor) -> list[tuple[torch.Tensor, ...]]:
        """FiLM of every denoising block for ``cond`` [..., B, d] (a leading axis: several steps at
        once); index a step's slice and pass it to :meth:`denoise_raw` as ``mods``."""
        return [layer.modulations(cond) for layer in self.denoiser_layers()]

    def denoise_raw(self, cache: ObsCache, g: Guidance, x_kp: torch.Tensor | None, x_dense: torch.Tensor,
                    cond: torch.Tensor | None, mods: list[tuple[torch.Tensor, ...]] | None = None
                    ) -> tuple[torch.Tensor | None, torch.Tensor]:
        """What the keypose / dense heads output: epsilon, or x0 with ``denoiser_output='sample'``.
        ``mods``: this step's :meth:`denoiser_modulations` (then ``cond`` is not used)."""
        c = self.cfg
        if g.kv is None:
            g.kv = self._static_context(cache, g)
        kv = g.kv
        n_kp = len(self.kp_layers) if c.keypose_module else 0
        mods = mods if mods is not None else [None] * (n_kp + len(self.dense_layers))
        eps_kp, kp_ctx, kp_pos = None, None, None
        if c.keypose_module:
            h = self.kp_in(x_kp) + (self.kp_emb[:, None] + self.arm_emb[None]).reshape(1, -1, c.d_model)
            p = x_kp[..., :3] + self.arm_shift(cache, x_kp.shape[1]) if c.arm_anchors else x_kp[..., :3]
            kp_pos = self.kp_layers[0].attn.rope(p)  # (cos, sin), shared by the layers
            for layer, st, m in zip(self.kp_layers, kv["kp"], mods[:n_kp]):
                h = layer(h, cond, kp_pos, plain_mask=kv["kp_mask"], static=st, mods=m)
            eps_kp = self.kp_head(h)
            kp_ctx = h  # the new keypose tokens, at their noisy positions
        h = self.dense_in(x_dense) + (self.dense_step_emb[:, None] + self.arm_emb[None]).reshape(1, -1, c.d_model)
        p = x_dense[..., :3] + self.arm_shift(cache, x_dense.shape[1]) if c.arm_anchors else x_dense[..., :3]
        d_pos = self.dense_layers[0].attn.rope(p)
        for layer, st, m in zip(self.dense_layers, kv["dense"], mods[n_kp:]):
            h = layer(h, cond, d_pos, ctx=kp_ctx, ctx_pos=kp_pos, plain_mask=kv["dense_mask"], static=st, mods=m)
        return eps_kp, self.dense_head(h)

    def forward(self, batch: dict, noise: dict | None = None, generator: torch.Generator | None = None) -> dict:
        """The training losses (see :func:`policy.losses.compute_losses`); DDP calls this."""
        return compute_losses(self, batch, noise, generator)

    def condition(self, cache: ObsCache, t: torch.Tensor | None) -> torch.Tensor:
        return cache.proprio if t is None else cache.proprio + self.time_emb(t)
