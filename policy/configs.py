"""Configurations of RoTri-Diff: the ``paper`` and ``tiny`` sizes and the paper's ablations.

A :class:`PolicyConfig` describes the network, the data windows and the diffusion; a
:class:`TrainConfig` the optimisation. Both are validated on construction and round-trip
through JSON (they are stored beside the weights of every checkpoint).

Ablations (paper, Sec. Experiments, "Ablation Study"):

- ``full``: RoTri-Diff (RoTri guides keyposes and continuous actions, dense per step).
- ``rotri_off``: no RoTri at all (R0, RoTri process and L_rotri removed): PPI-like.
- ``rotri_keypose_only``: RoTri only at the keypose step, for keypose prediction.
- ``continuous_only``: no keypose module; the full RoTri segment conditions the
  continuous actions directly.
- ``sparse5`` / ``sparse10``: RoTri guidance every 5 / 10 steps instead of every step.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field

from rotri_exec.exceptions import ConfigError

ROTRI_MODES = ("full", "off", "keypose_only")
# an arm anchor (arm_anchors) is its object as first seen (F0) or as seen at each decision
ARM_VIEWS = ("first", "current")
FEATURES = ("rgb", "dino")
LANGUAGES = ("learned", "clip")
SCHEDULERS = ("ddim", "ddpm")
ABLATIONS = ("full", "rotri_off", "rotri_keypose_only", "continuous_only", "sparse5", "sparse10")


def _check(cond: bool, name: str, rule: str, value) -> None:
    if not cond:
        raise ConfigError(f"`{name}` must be {rule}. Got {value!r}")


@dataclass(frozen=True)
class PolicyConfig:
    """Network, data windows and diffusion of RoTri-Diff.

    Rotations of actions use the continuous 6D representation (first two columns of the
    rotation matrix, Gram-Schmidt on the way back; Zhou et al. 2019, 3D Diffuser Actor's
    default): unlike quaternions it has no double cover (q and -q are one rotation, which a
    regression or a denoiser cannot tell apart) and no discontinuity in R^6.
    """

    name: str = "tiny"
    # data windows
    n_points: int = 1024  # scene points per observation (subsampled / repeated to this)
    h_c: int = 50  # dense (continuous) actions per proposal
    h_k: int = 4  # keyposes per proposal
    n_q: int = 200  # object points of F0 / pointflow
    max_objects: int = 4  # per-object RoTri vectors fed to the aggregator
    rate_hz: float = 20.0  # rate of the dense steps (set from the data when training)
    # encoders
    feature: str = "rgb"  # per-point features: RGB, or DINOv2 from a local path
    dino_path: str | None = None
    language: str = "learned"  # built-in token embedding, or CLIP text from a local path
    clip_path: str | None = None
    vocab_size: int = 4096
    max_tokens: int = 32
    sa1_points: int = 256  # PointNet++ set abstraction 1: centroids, radius [m], neighbours
    sa1_radius: float = 0.04
    sa1_samples: int = 16
    sa2_points: int = 64  # set abstraction 2 -> N_s scene tokens
    sa2_radius: float = 0.08
    sa2_samples: int = 16
    sa_channels: tuple[int, int] = (32, 64)
    # transformer
    d_model: int = 72
    n_heads: int = 3  # head dim must be divisible by 6 (rotary: x, y, z pairs)
    ffn_mult: int = 2
    n_obs_layers: int = 1  # scene / F0 tokens attending to language (once per observation)
    n_pf_layers: int = 1
    n_rotri_layers: int = 1
    n_kp_layers: int = 2
    n_dense_layers: int = 2
    n_agg_layers: int = 1  # multi-object RoTri aggregator
    pf_context_points: int = 32  # pointflow points per keypose used as context tokens
    pf_context: str = "fps"  # which F0 points: farthest point sampling (extremes first) or "fixed" (evenly spaced)
    # rotary 3D frequencies [rad per normalised unit], geometric in (lo, hi); None: 3D Diffuser
    # Actor's 10000^(-2i/d) (too coarse for centimetre offsets with small heads: see attention.py)
    rope_freq_range: tuple[float, float] | None = (1.0, 100.0)
    # values rotated by their keys' positions and outputs back by the query's (relative offsets
    # reach the output features; still translation invariant); False: 3DDA (rotary logits only)
    rotary_values: bool = True
    # object-centric frame: every position the network sees or predicts (scene, F0, proprioception,
    # pointflow, actions) is taken relative to the centre of F0's bounding box (rotary attention is translation
    # invariant already; this makes the absolute-coordinate inputs and the diffused targets so
    # too). False: the workspace frame.
    object_centric: bool = True
    # per-arm anchors (with object_centric): each arm's diffused actions and proprioception are taken
    # relative to the centre of its own object's F0 box (the sample's ``arm_f0`` [2, n_q, 3], left
    # first: e.g. the item for the left arm, the drawer for the right) while the scene, F0 and
    # pointflow stay in the shared frame; attention sees every action token at its shared-frame
    # position. For asynchronous tasks whose arms work on different objects: with one anchor the
    # other arm's target must be found in the scene relative to the first object (on put_item_in_drawer
    # the right's handle keypose then sits at its dataset mean, 16 mm rms off; docs/results.md).
    arm_anchors: bool = False
    # object summary: a PointNet global feature of F0 (shared MLP on each point's position in the
    # network's frame, max-pooled over the points) added to the proprioception that conditions
    # every FiLM layer and the timing head. Without it the keypose heads must find the object's
    # extent through attention alone; on lift_tray a tiny model then predicts the same grasp
    # separation for every tray length (slope 0.14; docs/results.md).
    object_summary: bool = False
    # RoTri and ablations
    rotri: str = "full"  # full | off | keypose_only
    keypose_module: bool = True  # False: continuous-only ablation
    rotri_stride: int = 1  # 1: dense guidance; 5 / 10: sparse ablations
    guidance_per_step: bool = False  # recompute pointflow + RoTri in every denoising step
    rotri_teacher_forcing: bool = True  # training: segments start from true RoTri (one parallel pass);
    #                                     False: from the model's own chain (h_k + 1 sequential passes)
    # diffusion
    num_train_timesteps: int = 1000
    pos_beta_schedule: str = "scaled_linear"  # xyz + gripper
    rot_beta_schedule: str = "squaredcos_cap_v2"  # 6D rotation
    scheduler: str = "ddim"
    num_inference_steps: int = 20
    # what the denoiser heads output: "epsilon" directly, or "sample" (an x0 estimate converted to
    # epsilon, eps = (x_t - sqrt(abar) x0_hat) / sqrt(1 - abar), before the loss and the scheduler:
    # both still see epsilon; a preconditioning, see diffusion.py)
    denoiser_output: str = "sample"
    # L_c / L_k on epsilon (the paper) or on the x0 estimate ("sample", our default for tiny: the
    # epsilon loss weights an x0 error by sqrt(SNR_t), ~0.07 at t = T, so on a CPU budget the
    # network never learns the keyposes' conditional mean; see docs/results.md for the measurements)
    loss_target: str = "sample"
    # loss weights (paper: w_c = w_k = 0.05, w_pf = w_rotri = 1.0)
    w_c: float = 0.05
    w_k: float = 0.05
    w_pf: float = 1.0
    w_rotri: float = 1.0
    w_time: float = 0.05  # keypose timing head (our addition, see model.py)

    def __post_init__(self):
        for k in ("n_points", "h_c", "h_k", "n_q", "max_objects", "vocab_size", "max_tokens", "sa1_points",
                  "sa1_samples", "sa2_points", "sa2_samples", "d_model", "n_heads", "ffn_mult", "n_pf_layers",
                  "n_kp_layers", "n_dense_layers", "n_agg_layers", "pf_context_points", "rotri_stride",
                  "num_train_timesteps", "num_inference_steps"):
            _check(isinstance(getattr(self, k), int) and getattr(self, k) > 0, k, "an integer > 0", getattr(self, k))
        for k in ("n_obs_layers", "n_rotri_layers"):
            _check(isinstance(getattr(self, k), int) and getattr(self, k) >= 0, k, "an integer >= 0", getattr(self, k))
        for k in ("sa1_radius", "sa2_radius", "rate_hz"):
            _check(getattr(self, k) > 0, k, "> 0", getattr(self, k))
        for k in ("w_c", "w_k", "w_pf", "w_rotri", "w_time"):
            _check(getattr(self, k) >= 0, k, ">= 0", getattr(self, k))
        _check(self.rope_freq_range is None or (len(self.rope_freq_range) == 2 and
                                                0 < self.rope_freq_range[0] <= self.rope_freq_range[1]),
               "rope_freq_range", "None or (lo, hi) with 0 < lo <= hi", self.rope_freq_range)
        _check(self.d_model % self.n_heads == 0, "d_model", f"divisible by n_heads={self.n_heads}", self.d_model)
        _check((self.d_model // self.n_heads) % 6 == 0, "n_heads",
               "such that d_model / n_heads is divisible by 6 (rotary 3D)", self.n_heads)
        _check(self.rotri in ROTRI_MODES, "rotri", f"one of {ROTRI_MODES}", self.rotri)
        _check(self.feature in FEATURES, "feature", f"one of {FEATURES}", self.feature)
        _check(self.language in LANGUAGES, "language", f"one of {LANGUAGES}", self.language)
        _check(self.denoiser_output in ("epsilon", "sample"), "denoiser_output", "'epsilon' or 'sample'",
               self.denoiser_output)
        _check(self.pf_context in ("fps", "fixed"), "pf_context", "'fps' or 'fixed'", self.pf_context)
        _check(self.loss_target in ("epsilon", "sample"), "loss_target", "'epsilon' or 'sample'", self.loss_target)
        _check(self.loss_target == "epsilon" or self.denoiser_output == "sample", "loss_target",
               "'epsilon' unless denoiser_output='sample'", self.loss_target)
        _check(self.scheduler in SCHEDULERS, "scheduler", f"one of {SCHEDULERS}", self.scheduler)
        _check(self.feature != "dino" or bool(self.dino_path), "dino_path", "set when feature='dino'", self.dino_path)
        _check(self.language != "clip" or bool(self.clip_path), "clip_path", "set when language='clip'",
               self.clip_path)
        _check(self.h_c % self.rotri_stride == 0, "rotri_stride", f"a divisor of h_c={self.h_c}", self.rotri_stride)
        _check(self.sa2_points <= self.sa1_points <= self.n_points, "sa1_points",
               f"between sa2_points={self.sa2_points} and n_points={self.n_points}", self.sa1_points)
        _check(self.pf_context_points <= self.n_q, "pf_context_points", f"<= n_q={self.n_q}", self.pf_context_points)
        _check(self.num_inference_steps <= self.num_train_timesteps, "num_inference_steps",
               f"<= num_train_timesteps={self.num_train_timesteps}", self.num_inference_steps)
        _check(self.keypose_module or self.rotri != "keypose_only", "rotri",
               "not 'keypose_only' without the keypose module", self.rotri)
        _check(not self.arm_anchors or self.object_centric, "arm_anchors", "False unless object_centric",
               self.arm_anchors)

    @property
    def n_rotri_tokens(self) -> int:
        """RoTri timeline length: steps stride, 2*stride, ..., h_c after the current step."""
        return self.h_c // self.rotri_stride

    def replace(self, **kw) -> PolicyConfig:
        return dataclasses.replace(self, **kw)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> PolicyConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ConfigError(f"unknown PolicyConfig fields {sorted(unknown)}; valid: {sorted(names)}")
        d = dict(d)
        if "sa_channels" in d:
            d["sa_channels"] = tuple(d["sa_channels"])
        if d.get("rope_freq_range") is not None:
            d["rope_freq_range"] = tuple(float(v) for v in d["rope_freq_range"])
        return cls(**d)


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation (PPI / RoTri-Diff): AdamW 1e-4, cosine with warm-up, EMA, best-val checkpoint."""

    batch_size: int = 16  # global batch (split over DDP ranks)
    max_steps: int = 2000
    lr: float = 1e-4
    betas: tuple[float, float] = (0.95, 0.999)
    weight_decay: float = 1e-6
    warmup_steps: int = 50
    ema_power: float = 0.75
    ema_max_decay: float = 0.9999
    grad_clip: float = 1.0
    val_fraction: float = 0.1
    val_every: int = 200  # steps between validations (and best / last checkpoints)
    val_batches: int = 8
    seed: int = 0
    num_workers: int = 0
    log_every: int = 10
    sample_steps: str = "all"  # all: every step; decisions: step 0 and the keyposes (where the closed loop decides)
    decision_window: int = 0  # with sample_steps='decisions': also the steps this close to a decision
    init_from: str | None = None  # a new run starts from this checkpoint's weights (see policy.train.init_weights)

    def __post_init__(self):
        for k in ("batch_size", "max_steps", "val_every", "val_batches", "log_every"):
            _check(isinstance(getattr(self, k), int) and getattr(self, k) > 0, k, "an integer > 0", getattr(self, k))
        _check(self.lr > 0, "lr", "> 0", self.lr)
        _check(all(0 <= b < 1 for b in self.betas) and len(self.betas) == 2, "betas", "two numbers in [0, 1)",
               self.betas)
        _check(self.weight_decay >= 0, "weight_decay", ">= 0", self.weight_decay)
        _check(self.warmup_steps >= 0, "warmup_steps", ">= 0", self.warmup_steps)
        _check(0 < self.ema_power <= 1, "ema_power", "in (0, 1]", self.ema_power)
        _check(0 <= self.val_fraction < 1, "val_fraction", "in [0, 1)", self.val_fraction)
        _check(self.grad_clip > 0, "grad_clip", "> 0", self.grad_clip)
        _check(self.num_workers >= 0, "num_workers", ">= 0", self.num_workers)
        _check(self.sample_steps in ("all", "decisions"), "sample_steps", "'all' or 'decisions'", self.sample_steps)
        _check(isinstance(self.decision_window, int) and self.decision_window >= 0, "decision_window",
               "an integer >= 0", self.decision_window)

    def replace(self, **kw) -> TrainConfig:
        return dataclasses.replace(self, **kw)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        d = dict(d)
        if "betas" in d:
            d["betas"] = tuple(d["betas"])
        return cls(**d)


def tiny() -> PolicyConfig:
    """Small enough to train and run on 2 CPU cores (the goals: <= 150 ms DDIM-20, >= 50 samples/s)."""
    return PolicyConfig(name="tiny", object_summary=True)  # d_model 72, 3 heads, teacher-forced RoTri chain


def paper() -> PolicyConfig:
    """The paper's / PPI's sizes: ~6k scene points, ~1k scene tokens, 200 object points, DDPM 1000,
    and the paper's plain epsilon head and epsilon loss.

    d_model 192 with 8 heads (head dim 24, divisible by 6 for rotary 3D); PointNet++ radii
    0.04 then 0.08 m; guidance (pointflow, RoTri) recomputed in every denoising step as
    in the paper.
    """
    return PolicyConfig(
        name="paper", object_summary=True, n_points=6000, sa1_points=2048, sa1_samples=32, sa2_points=1024, sa2_samples=32,
        sa_channels=(64, 128), d_model=192, n_heads=8, ffn_mult=4, n_obs_layers=2, n_pf_layers=2,
        n_rotri_layers=2, n_kp_layers=4, n_dense_layers=4, n_agg_layers=2, pf_context_points=200,
        max_tokens=77, guidance_per_step=True, rotri_teacher_forcing=False, scheduler="ddpm", num_inference_steps=1000,
        denoiser_output="epsilon", loss_target="epsilon")


BASES = {"tiny": tiny, "paper": paper}
TRAIN_BASES = {"tiny": TrainConfig(), "paper": TrainConfig(batch_size=64, max_steps=100_000, warmup_steps=500,
                                                            val_every=1000)}


def ablation(cfg: PolicyConfig, name: str) -> PolicyConfig:
    """Apply one of :data:`ABLATIONS` to a config."""
    if name == "full":
        return cfg
    if name == "rotri_off":
        return cfg.replace(rotri="off", name=f"{cfg.name}-{name}")
    if name == "rotri_keypose_only":
        return cfg.replace(rotri="keypose_only", name=f"{cfg.name}-{name}")
    if name == "continuous_only":
        return cfg.replace(keypose_module=False, name=f"{cfg.name}-{name}")
    if name in ("sparse5", "sparse10"):
        return cfg.replace(rotri_stride=int(name[6:]), name=f"{cfg.name}-{name}")
    raise ConfigError(f"unknown ablation {name!r}; valid: {', '.join(ABLATIONS)}")


def get_config(base: str, ablation_name: str = "full", **overrides) -> PolicyConfig:
    """``get_config('tiny', 'sparse5', d_model=48)``."""
    if base not in BASES:
        raise ConfigError(f"unknown config {base!r}; valid: {', '.join(BASES)}")
    return ablation(BASES[base](), ablation_name).replace(**overrides) if overrides else \
        ablation(BASES[base](), ablation_name)


def to_json(cfg) -> str:
    return json.dumps(cfg.to_dict(), indent=2, sort_keys=True)


__all__ = ["ABLATIONS", "PolicyConfig", "TrainConfig", "ablation", "field", "get_config", "paper", "tiny"]
