"""The training dataset of RoTri-Diff over ``rotri-episode/1`` HDF5 episodes.

One sample is one step t of one episode. Inputs: the scene point cloud with per-point
colours (``obs/points`` [T, N, 3], ``obs/colors`` [T, N, 3]), the instruction, the
proprioception (TCP poses [2, 7] + gripper [2]), F0 (``obs/f0`` [n_q, 3], or points
sampled on the object's primitive at step 0 when absent), R0 (the per-object RoTri
vectors at step 0, [max_objects, 21] + mask) and R_cur (the manipulated object's RoTri
at t); with ``arm_anchors`` also each arm's object points (``obs/arm_f0`` [2, n_q, 3]). Targets: the next ``h_c`` dense TCP poses / grippers, the next ``h_k`` keyposes
and their step offsets, pointflow (F0 moved rigidly with the object to each keypose,
[h_k, n_q, 3]) and the RoTri timeline R at steps t+stride, t+2*stride, ..., t+h_c with
its deltas (the first relative to R_cur). Past the episode end everything repeats the
last step (dense_mask marks real steps).

RoTri quaternions are made sign-continuous along each episode (starting canonical,
qw >= 0, at step 0) so that the deltas are small; the wire format canonicalises again.
Episodes are read through :func:`read_episode_arrays` (rotri_exec.episodes for the
validated fields, h5py for the per-step observations, read lazily per sample).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset

from policy.configs import ARM_VIEWS, PolicyConfig
from policy.encoders.pointnet2 import set_abstraction_indices
from policy.evaluation.convert import hold_index
from rotri_exec.episodes import read_episode
from rotri_exec.exceptions import EpisodeFormatError, InvalidInput
from rotri_exec.model import DualArmModel
from rotri_exec.rotri import rotri_vector
from rotri_exec.spatial import pose_inv, pose_mul, quat_rotate

log = logging.getLogger(__name__)


def continuous_quats(r: np.ndarray) -> np.ndarray:
    """[T, 21] RoTri sequence with each quaternion's sign chosen closest to the previous step."""
    r = r.copy()
    for k in range(3):
        q = r[:, 7 * k + 3:7 * k + 7]
        for i in range(1, len(q)):
            if np.dot(q[i], q[i - 1]) < 0:
                q[i] = -q[i]
    return r


def sample_primitive_surface(shape, pose: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """[n, 3] world points on a box / cylinder / sphere surface (F0 fallback when obs/f0 is absent)."""
    if shape.type == "box":
        size = np.asarray(shape.size)
        areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]]).repeat(2)
        face = rng.choice(6, size=n, p=areas / areas.sum())
        p = (rng.random((n, 3)) - 0.5) * size
        ax = face // 2
        p[np.arange(n), ax] = np.where(face % 2 == 0, -0.5, 0.5) * size[ax]
    elif shape.type == "cylinder":
        r, length = shape.size
        th = rng.uniform(0, 2 * np.pi, n)
        p = np.column_stack([r * np.cos(th), r * np.sin(th), rng.uniform(-length / 2, length / 2, n)])
    else:
        v = rng.normal(size=(n, 3))
        p = shape.size[0] * v / np.linalg.norm(v, axis=1, keepdims=True)
    return quat_rotate(pose[3:], p) + pose[:3]


@dataclass
class EpisodeArrays:
    """The per-episode arrays a sample needs (observations stay in the file)."""

    path: Path
    instruction: str
    rate_hz: float
    tcp: np.ndarray  # [T, 2, 7]
    gripper: np.ndarray  # [T, 2]
    keyposes: np.ndarray  # [K] sorted, always ending at T-1
    obj_pose: np.ndarray  # [T, 7] manipulated object
    rotri: np.ndarray  # [T, 21] sign-continuous
    r0_all: np.ndarray  # [M, 21] per-object RoTri at step 0
    f0: np.ndarray  # [n_q, 3]
    n_obs_points: int
    # steps before this one are not trained on (``gt/imitate_from`` of a recovery demonstration:
    # its deliberate missed grasp; 0: every step)
    imitate_from: int = 0
    object: str | None = None  # the manipulated object (F0, RoTri, pointflow); None: none recorded
    arm_f0: np.ndarray | None = None  # [2, n_q, 3] each arm's object points (obs/arm_f0), left first
    arm_objects: tuple[str, str] | None = None  # their bodies (attribute arm_objects)
    # [F, 2, n_q, 3] each arm's object as seen at each rendered frame (obs/arm_pts: an arm whose view
    # is "current"), and [T] the frame each step sees (the latest <= t); None: arm_f0 at every step
    arm_pts: np.ndarray | None = None
    arm_frame: np.ndarray | None = None
    arm_views: tuple[str, str] | None = None

    @property
    def T(self) -> int:
        return len(self.tcp)


def _manipulated(ep) -> str | None:
    if ep.object is not None:
        return ep.object
    names = ep.object_names
    if not names:
        return None
    counts = np.bincount(ep.held[ep.held >= 0].ravel(), minlength=len(names)) if np.any(ep.held >= 0) else None
    return names[int(np.argmax(counts))] if counts is not None else names[0]


def read_episode_arrays(path: str | Path, n_q: int, seed: int = 0) -> EpisodeArrays:
    """Read one episode file into :class:`EpisodeArrays` (the one reader of this module)."""
    path = Path(path)
    ep = read_episode(path, obs=False)
    if ep.tcp is not None:
        tcp = ep.tcp
    else:  # only joints recorded: forward kinematics of the dual model
        model = DualArmModel.load()
        tcp = np.stack([model.tcp_poses(q) for q in ep.q])
    T = ep.T
    name = _manipulated(ep)
    obj = ep.objects[name].pose if name else np.tile([0.0, 0, 0, 0, 0, 0, 1], (T, 1))
    rot = continuous_quats(rotri_vector(tcp[:, 0], tcp[:, 1], obj))
    r0_all = np.stack([rotri_vector(tcp[0, 0], tcp[0, 1], o.pose[0]) for o in ep.objects.values()]) \
        if ep.objects else rot[:1]
    kp = np.unique(np.concatenate([np.asarray(ep.keyposes, int), [T - 1]]))
    kp = kp[kp > 0] if np.any(kp > 0) else np.array([T - 1])
    with h5py.File(path, "r") as f:
        if "obs/points" not in f:
            raise EpisodeFormatError(f"{path.name}:obs/points", "the policy needs point clouds [T, N, 3]")
        pts = f["obs/points"]
        if pts.ndim != 3 or pts.shape[0] != T or pts.shape[2] != 3:
            raise EpisodeFormatError(f"{path.name}:obs/points", f"expected [{T}, N, 3], got {pts.shape}")
        n_obs = int(pts.shape[1])
        f0 = f["obs/f0"][()] if "obs/f0" in f else None
        arm_f0 = f["obs/arm_f0"][()] if "obs/arm_f0" in f else None
        arm_objects = f.attrs.get("arm_objects")
        arm_views = f.attrs.get("arm_views")
        arm_pts = f["obs/arm_pts"][()] if "obs/arm_pts" in f else None
        frames = f["obs/frames"][()] if arm_pts is not None else None
        imitate_from = int(f["gt/imitate_from"][()]) if "gt/imitate_from" in f else 0
    rng = np.random.default_rng(seed)
    if f0 is None:
        if not name:
            raise EpisodeFormatError(f"{path.name}:obs/f0", "no obs/f0 and no object to sample F0 from")
        f0 = sample_primitive_surface(ep.objects[name].shape, obj[0], n_q, rng)
    f0 = np.asarray(f0, float)
    if f0.ndim != 2 or f0.shape[1] != 3 or len(f0) == 0:
        raise EpisodeFormatError(f"{path.name}:obs/f0", f"expected [N, 3], got {f0.shape}")
    f0 = resample_points(f0, n_q, rng)
    if arm_f0 is not None:
        arm_f0 = np.asarray(arm_f0, float)
        if arm_f0.ndim != 3 or arm_f0.shape[0] != 2 or arm_f0.shape[2] != 3 or arm_f0.shape[1] == 0:
            raise EpisodeFormatError(f"{path.name}:obs/arm_f0", f"expected [2, N, 3], got {arm_f0.shape}")
        if arm_f0.shape[1] != n_q:
            arm_f0 = np.stack([resample_points(a, n_q, rng) for a in arm_f0])
        arm_objects = tuple(json.loads(arm_objects)) if arm_objects is not None else None
        arm_views = tuple(json.loads(arm_views)) if arm_views is not None else ("first", "first")
        if len(arm_views) != 2 or any(v not in ARM_VIEWS for v in arm_views):
            raise EpisodeFormatError(f"{path.name}:/arm_views", f"two of {ARM_VIEWS}. Got {arm_views}")
    arm_frame = None
    if arm_pts is not None:
        if arm_pts.ndim != 4 or arm_pts.shape[1] != 2 or arm_pts.shape[0] != len(frames) or arm_pts.shape[3] != 3:
            raise EpisodeFormatError(f"{path.name}:obs/arm_pts",
                                     f"expected [{len(frames)}, 2, N, 3], got {arm_pts.shape}")
        if arm_pts.shape[2] != n_q:
            pick = rng.choice(arm_pts.shape[2], n_q, replace=arm_pts.shape[2] < n_q)
            arm_pts = arm_pts[:, :, pick]
        arm_pts = np.asarray(arm_pts, float)
        arm_frame = hold_index(frames, T)
    if imitate_from != 0 and not 0 < imitate_from < T - 1:
        raise EpisodeFormatError(f"{path.name}:gt/imitate_from", f"must be in [0, {T - 1}), got {imitate_from}")
    return EpisodeArrays(path, ep.instruction, ep.rate_hz, tcp, ep.gripper, kp, obj, rot, r0_all, f0, n_obs,
                         imitate_from, name, arm_f0, arm_objects if arm_f0 is not None else None, arm_pts,
                         arm_frame, arm_views if arm_f0 is not None else None)


def resample_points(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``points`` [M, 3] as n points: itself when M == n, else n drawn (with replacement when M < n)."""
    return points if len(points) == n else points[rng.choice(len(points), n, replace=len(points) < n)]


def episode_paths(data: str | Path) -> list[Path]:
    d = Path(data)
    if d.is_file():
        return [d]
    paths = sorted(p for p in d.glob("*") if p.suffix in (".h5", ".hdf5"))
    if not paths:
        raise InvalidInput("data", f"no *.h5 / *.hdf5 episodes in {d}")
    return paths


SAMPLE_STEPS = ("all", "decisions")


def sample_steps(ep: EpisodeArrays, steps: str = "all", window: int = 0) -> list[int]:
    """The training steps of one episode (see :class:`EpisodeDataset`); none before
    ``ep.imitate_from`` (a recovery demonstration's deliberate mistake), which is a decision step
    itself (the first state the recovery starts from)."""
    last, first = max(ep.T - 1, 1), ep.imitate_from
    if steps == "all":
        return list(range(first, last))
    centres = np.concatenate([[0, first], ep.keyposes[ep.keyposes < ep.T - 1]])
    near = (centres[:, None] + np.arange(-window, window + 1)[None]).ravel()
    return sorted({int(t) for t in near if first <= t < last})


class EpisodeDataset(Dataset):
    """Samples (episode, step) of a list of episodes; see the module docstring."""

    def __init__(self, episodes: list[EpisodeArrays], cfg: PolicyConfig, seed: int = 0, steps: str = "all",
                 window: int = 0):
        """``steps='all'``: every step t < T-1; ``'decisions'``: only where the closed loop decides
        (step 0 and every keypose before the last step), each widened by ``window`` steps either side."""
        if not episodes:
            raise InvalidInput("episodes", "empty list")
        if steps not in SAMPLE_STEPS:
            raise InvalidInput("steps", f"must be one of {SAMPLE_STEPS}, got {steps!r}")
        if not isinstance(window, int) or window < 0:
            raise InvalidInput("window", f"must be an integer >= 0, got {window!r}")
        self.episodes, self.cfg, self.seed = episodes, cfg, seed
        self.index = [(e, t) for e, ep in enumerate(episodes) for t in sample_steps(ep, steps, window)]
        self._files: dict[int, object] = {}
        self._sa_cache: dict[int, dict] = {}  # FPS / ball-query indices depend only on the points

    def __len__(self) -> int:
        return len(self.index)

    def _obs(self, e: int, t: int) -> tuple[np.ndarray, np.ndarray]:
        f = self._files.get(e)
        if f is None:
            f = self._files[e] = h5py.File(self.episodes[e].path, "r")
        n_obs = self.episodes[e].n_obs_points
        n = self.cfg.n_points
        rng = np.random.default_rng((self.seed, e, t))
        idx = np.sort(rng.choice(n_obs, n, replace=n_obs < n))
        pts = f["obs/points"][t][idx]
        raw = f["obs/colors"][t][idx] if "obs/colors" in f else np.full((n, 3), 0.5)
        col = np.asarray(raw, np.float32)
        if np.issubdtype(raw.dtype, np.integer):  # uint8 colours
            col = col / 255.0
        return pts.astype(np.float32), col

    def _cameras(self, e: int, t: int) -> dict:
        """DINOv2 inputs of step t: obs/rgb [T, V, H, W, 3], obs/intrinsics [V, 3, 3], obs/extrinsics
        [V, 4, 4] (camera to world), optional obs/depth [T, V, H, W] [m]."""
        f = self._files[e]
        for key in ("obs/rgb", "obs/intrinsics", "obs/extrinsics"):
            if key not in f:
                raise EpisodeFormatError(f"{self.episodes[e].path.name}:{key}", "needed for feature='dino'")
        raw = f["obs/rgb"][t]
        rgb = np.asarray(raw, np.float32)
        out = {"rgb": rgb / 255.0 if np.issubdtype(raw.dtype, np.integer) else rgb,
               "intrinsics": np.asarray(f["obs/intrinsics"][()], np.float32),
               "extrinsics": np.asarray(f["obs/extrinsics"][()], np.float32)}
        if "obs/depth" in f:
            out["depth"] = np.asarray(f["obs/depth"][t], np.float32)
        return out

    def __getitem__(self, i: int) -> dict:
        e, t = self.index[i]
        s = make_sample(self.episodes[e], t, self.cfg, *self._obs(e, t))
        if self.cfg.feature == "dino":
            s.update(self._cameras(e, t))
        sa = self._sa_cache.get(i)
        if sa is None:
            sa = self._sa_cache[i] = scene_indices(s["points"], self.cfg)
        s.update(sa)
        return s

    def __getstate__(self):  # h5py handles do not pickle (DataLoader workers)
        s = self.__dict__.copy()
        s["_files"] = {}
        return s

    def precompute(self) -> None:
        """Fill the per-sample FPS / ball-query cache (otherwise filled during the first epoch)."""
        for i in range(len(self)):
            self[i]


def scene_indices(points: np.ndarray, cfg: PolicyConfig) -> dict[str, np.ndarray]:
    """PointNet++ FPS / ball-query indices of one sample's points [N, 3] (cached per sample)."""
    idx = set_abstraction_indices(torch.as_tensor(points)[None], (cfg.sa1_points, cfg.sa1_radius, cfg.sa1_samples),
                                  (cfg.sa2_points, cfg.sa2_radius, cfg.sa2_samples))
    return {k: v[0].numpy() for k, v in idx.items()}


def make_sample(ep: EpisodeArrays, t: int, cfg: PolicyConfig, points: np.ndarray, colors: np.ndarray) -> dict:
    """The sample dict of step t (see the module docstring for the fields)."""
    last = ep.T - 1
    dense_steps = np.minimum(t + np.arange(1, cfg.h_c + 1), last)
    future = ep.keyposes[ep.keyposes > t]
    if len(future) == 0:
        future = np.array([last])
    kp = np.concatenate([future[:cfg.h_k], np.full(max(cfg.h_k - len(future), 0), future[min(len(future), cfg.h_k) - 1])])
    kp_offset = np.maximum(kp - t, 1)
    # pointflow: F0 moved by the object's motion from step 0 to each keypose
    rel = pose_mul(ep.obj_pose[kp], pose_inv(ep.obj_pose[0])[None])  # [h_k, 7]
    pf = np.stack([quat_rotate(r[3:], ep.f0) + r[:3] for r in rel])
    rsteps = np.minimum(t + cfg.rotri_stride * np.arange(1, cfg.n_rotri_tokens + 1), last)
    r_seq = ep.rotri[rsteps]
    r_cur = ep.rotri[t]
    dr = np.diff(np.concatenate([r_cur[None], r_seq]), axis=0)
    M = cfg.max_objects
    r0 = np.zeros((M, 21))
    r0[:, 6] = r0[:, 13] = r0[:, 20] = 1.0
    n_obj = min(len(ep.r0_all), M)
    r0[:n_obj] = ep.r0_all[:n_obj]
    f32 = np.float32
    s = {
        "points": points.astype(f32), "colors": colors.astype(f32), "instruction": ep.instruction,
        "tcp": ep.tcp[t].astype(f32), "gripper": ep.gripper[t].astype(f32),
        "f0": ep.f0.astype(f32), "r0": r0.astype(f32), "r0_mask": np.arange(M) < n_obj, "r_cur": r_cur.astype(f32),
        "dense_tcp": ep.tcp[dense_steps].astype(f32), "dense_gripper": ep.gripper[dense_steps].astype(f32),
        "dense_mask": (t + np.arange(1, cfg.h_c + 1)) <= last,
        "kp_tcp": ep.tcp[kp].astype(f32), "kp_gripper": ep.gripper[kp].astype(f32),
        "kp_offset": kp_offset.astype(np.int64), "pointflow": pf.astype(f32),
        "rotri": r_seq.astype(f32), "drotri": dr.astype(f32),
    }
    if cfg.arm_anchors:
        if ep.arm_f0 is None:
            raise EpisodeFormatError(f"{ep.path.name}:obs/arm_f0", "the config has arm_anchors=True: convert the "
                                     "demonstrations with --arm-objects LEFT RIGHT")
        arm = ep.arm_f0 if ep.arm_pts is None else ep.arm_pts[ep.arm_frame[t]]
        s["arm_f0"] = arm.astype(f32)
    return s


def fit_arrays(episodes: list[EpisodeArrays], cfg: PolicyConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions [N, 3], rotri [M, 21], deltas [M', 21]) of training episodes for Normalizer.fit."""
    pos, rot, drot = [], [], []
    for ep in episodes:
        pos += [ep.tcp[:, :, :3].reshape(-1, 3), ep.f0, ep.obj_pose[:, :3]]
        if cfg.arm_anchors and ep.arm_f0 is not None:  # the arms' anchors are positions the network sees
            pos.append((ep.arm_f0 if ep.arm_pts is None else ep.arm_pts).reshape(-1, 3))
        rot.append(ep.rotri)
        s = cfg.rotri_stride
        for k in range(s):  # every phase of the stride
            drot.append(np.diff(ep.rotri[k::s], axis=0))
    d = np.concatenate(drot) if sum(len(x) for x in drot) else np.zeros((1, 21))
    return np.concatenate(pos), np.concatenate(rot), d if len(d) else np.zeros((1, 21))


def split_episodes(paths: list[Path], val_fraction: float, seed: int) -> tuple[list[Path], list[Path]]:
    """Deterministic split by episode (never by step: neighbouring steps are near duplicates)."""
    order = np.random.default_rng(seed).permutation(len(paths))
    n_val = round(val_fraction * len(paths))
    if val_fraction > 0 and len(paths) >= 2:
        n_val = max(n_val, 1)
    val = sorted(paths[i] for i in order[:n_val])
    train = sorted(paths[i] for i in order[n_val:])
    return train, val


def collate(samples: list[dict]) -> dict:
    """Stack numpy fields into tensors; instructions stay a list of strings."""
    out = {}
    for k in samples[0]:
        if k == "instruction":
            out[k] = [s[k] for s in samples]
        else:
            out[k] = torch.as_tensor(np.stack([s[k] for s in samples]))
    return out
