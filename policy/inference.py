"""RoTriDiffPolicy: from a checkpoint to ``rotri_exec.types.Proposal``.

``RoTriDiffPolicy.from_checkpoint(path).propose(observation, noise=None)`` encodes the
observation once, runs the hierarchical reverse diffusion (DDIM 20 by default) and returns
the dense TCP chunk, the keyposes inside that chunk (with their dense index), the
predicted RoTri segment [h_c, 21] (quaternions canonicalised) and the pointflow of those
keyposes. :meth:`RoTriDiffPolicy.predict` returns everything (all h_k keyposes, their
predicted offsets, the raw sign-continuous RoTri timeline) as numpy arrays.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from policy.checkpoint import load_checkpoint
from policy.data import resample_points
from policy.model import RoTriDiffNet
from policy.sampling import noise_shape, sample
from rotri_exec.exceptions import InvalidInput, ShapeError
from rotri_exec.rotri import normalize_rotri
from rotri_exec.types import (
    ArmTrajectory,
    Keyposes,
    Proposal,
    RobotStateIn,
    Scene,
    as_array,
    as_poses,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Observation:
    """What the policy sees at one decision point (world frame, metres).

    Attributes:
        points: [N, 3] scene point cloud (cropped to the workspace).
        colors: [N, 3] RGB in [0, 1] (or None: grey).
        instruction: the language instruction.
        state: measured joints and grippers (copied into the Proposal).
        tcp: [2, 7] left and right TCP poses.
        f0: [n_q, 3] object points sampled once at the episode start.
        r0: [M, 21] per-object RoTri vectors at the episode start ([21] for one object).
        rotri: [21] RoTri now (the previous chunk's last prediction); None: r0 of the first object.
        extra: camera inputs for ``feature='dino'``: rgb [V, H, W, 3], intrinsics [V, 3, 3],
            extrinsics [V, 4, 4] (camera to world), optional depth [V, H, W].
        arm_f0: [2, n, 3] each arm's object points at the episode start (left first), for a
            checkpoint with ``arm_anchors``; None otherwise.
    """

    points: np.ndarray
    instruction: str
    state: RobotStateIn
    tcp: np.ndarray
    f0: np.ndarray
    r0: np.ndarray
    colors: np.ndarray | None = None
    rotri: np.ndarray | None = None
    object: str | None = None
    scene: Scene | None = None
    extra: dict = field(default_factory=dict)
    arm_f0: np.ndarray | None = None

    @classmethod
    def create(cls, points, instruction: str, state: RobotStateIn, tcp, f0, r0, colors=None, rotri=None,
               object=None, scene=None, extra=None, arm_f0=None) -> Observation:
        pts = as_array(points, "observation.points", (None, 3))
        if len(pts) == 0:
            raise InvalidInput("observation.points", "empty point cloud")
        col = None if colors is None else as_array(colors, "observation.colors", (len(pts), 3))
        r0a = np.asarray(r0, float)
        r0a = as_array(r0a[None] if r0a.ndim == 1 else r0a, "observation.r0", (None, 21))
        cur = None if rotri is None else as_array(rotri, "observation.rotri", (21,))
        arms = None if arm_f0 is None else as_array(arm_f0, "observation.arm_f0", (2, None, 3))
        return cls(pts, str(instruction), state, as_poses(tcp, "observation.tcp", 2),
                   as_array(f0, "observation.f0", (None, 3)), r0a, col, cur, object, scene, dict(extra or {}), arms)


@dataclass(frozen=True)
class PolicyOutput:
    """Raw predictions (metric, numpy) of one proposal."""

    dense_pose: np.ndarray  # [h_c, 2, 7]
    dense_gripper: np.ndarray  # [h_c, 2]
    kp_pose: np.ndarray | None  # [h_k, 2, 7]
    kp_gripper: np.ndarray | None  # [h_k, 2]
    kp_offset: np.ndarray  # [h_k] predicted steps from now
    pointflow: np.ndarray  # [h_k, n_q, 3]
    rotri: np.ndarray | None  # [h_c, 21] interpolated to every dense step, sign-continuous
    time_ms: float


class RoTriDiffPolicy:
    def __init__(self, net: RoTriDiffNet):
        self.net = net.eval()
        self.cfg = net.cfg

    @classmethod
    def from_checkpoint(cls, path, device: str = "cpu") -> RoTriDiffPolicy:
        return cls(load_checkpoint(path, device))

    @property
    def noise_shape(self) -> tuple[int, int]:
        """Shape of the ``noise`` argument: [2 h_k + 2 h_c, 10] (keyposes first)."""
        return noise_shape(self.net, 1)[1:]

    def batch(self, obs: Observation) -> dict:
        """The model input dict of one observation (points resampled to n_points, seeded)."""
        c = self.cfg
        rng = np.random.default_rng(0)
        n = len(obs.points)
        idx = np.sort(rng.choice(n, c.n_points, replace=n < c.n_points))
        cols = obs.colors[idx] if obs.colors is not None else np.full((c.n_points, 3), 0.5)
        f0 = resample_points(obs.f0, c.n_q, rng)
        M = c.max_objects
        r0 = np.zeros((M, 21))
        r0[:, 6] = r0[:, 13] = r0[:, 20] = 1.0
        m = min(M, len(obs.r0))
        r0[:m] = obs.r0[:m]
        cur = obs.rotri if obs.rotri is not None else obs.r0[0]
        dev = self.net.kp_emb.device
        t = lambda a, dt=torch.float32: torch.as_tensor(np.asarray(a), dtype=dt, device=dev)[None]
        b = {"points": t(obs.points[idx]), "colors": t(cols), "instruction": [obs.instruction],
             "tcp": t(obs.tcp), "gripper": t(obs.state.gripper), "f0": t(f0), "r0": t(r0),
             "r0_mask": t(np.arange(M) < m, torch.bool), "r_cur": t(cur)}
        b.update({k: t(v) for k, v in obs.extra.items()})
        if c.arm_anchors:
            if obs.arm_f0 is None:
                raise InvalidInput("observation.arm_f0", "this checkpoint anchors each arm on its own object "
                                   "(arm_anchors): give each arm's object points [2, n, 3]")
            b["arm_f0"] = t(np.stack([resample_points(a, c.n_q, rng) for a in obs.arm_f0]))
        return b

    def predict(self, obs: Observation, noise: torch.Tensor | np.ndarray | None = None,
                scheduler: str | None = None, steps: int | None = None, seed: int = 0) -> PolicyOutput:
        """All raw predictions. With ``noise`` [2 h_k + 2 h_c, 10] the result is deterministic
        (DDPM's per-step noise then comes from a generator seeded with ``seed``)."""
        gen = None
        if noise is not None:
            noise = torch.as_tensor(np.asarray(noise), dtype=torch.float32)
            if tuple(noise.shape) != self.noise_shape:
                raise ShapeError("noise", str(list(self.noise_shape)), tuple(noise.shape))
            noise = noise[None]
            gen = torch.Generator().manual_seed(seed)
        t0 = time.perf_counter()
        with torch.no_grad():
            out = sample(self.net, self.batch(obs), noise=noise, generator=gen, scheduler=scheduler, steps=steps)
        ms = 1e3 * (time.perf_counter() - t0)
        o = {k: v[0].cpu().double().numpy() for k, v in out.items()}
        rotri = None
        if "rotri" in o:
            s = self.cfg.rotri_stride
            cur = obs.rotri if obs.rotri is not None else obs.r0[0]
            knots = np.concatenate([np.asarray(cur)[None], o["rotri"]])  # at steps 0, s, 2s, ...
            steps_ = np.arange(1, self.cfg.h_c + 1)
            rotri = np.stack([np.interp(steps_, s * np.arange(len(knots)), knots[:, j]) for j in range(21)], -1)
        log.debug("proposal in %.1f ms", ms)
        return PolicyOutput(o["dense_pose"], o["dense_gripper"], o.get("kp_pose"), o.get("kp_gripper"),
                            o["kp_offset"].astype(int), o["pointflow"], rotri, ms)

    def propose(self, obs: Observation, noise=None, scheduler: str | None = None, steps: int | None = None,
                seed: int = 0) -> Proposal:
        """A ``rotri_exec.types.Proposal``: the dense chunk, its keyposes, RoTri segment, pointflow."""
        p = self.predict(obs, noise, scheduler, steps, seed)
        left = ArmTrajectory.create(p.dense_pose[:, 0], p.dense_gripper[:, 0], "dense.left")
        right = ArmTrajectory.create(p.dense_pose[:, 1], p.dense_gripper[:, 1], "dense.right")
        keyposes, pointflow = None, None
        if p.kp_pose is not None:
            inside = np.flatnonzero(p.kp_offset <= self.cfg.h_c)
            if len(inside):
                keyposes = Keyposes(
                    ArmTrajectory.create(p.kp_pose[inside, 0], p.kp_gripper[inside, 0], "keyposes.left"),
                    ArmTrajectory.create(p.kp_pose[inside, 1], p.kp_gripper[inside, 1], "keyposes.right"),
                    (p.kp_offset[inside] - 1).astype(int))
                pointflow = p.pointflow[inside]
        rotri = None if p.rotri is None else normalize_rotri(p.rotri)
        return Proposal(state=obs.state, left=left, right=right, dt=1.0 / self.cfg.rate_hz, keyposes=keyposes,
                        scene=obs.scene, object=obs.object, rotri=rotri, pointflow=pointflow)
