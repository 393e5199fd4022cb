"""Observations and ground truth of a rollout: camera frames, fused point clouds, F0, pointflow, RoTri.

* Point cloud: the depth pixels of all cameras back-projected to the world, cropped to
  the workspace box, then ``n_points`` drawn (without replacement where there are enough;
  otherwise with replacement) with per-point RGB and segmentation id.
* F0 (the paper's initial object points): ``n_f0`` points drawn from the first frame's
  mask of a body (the simulation's segmentation stands in for GroundingDINO + SAM), in
  the world frame, from all cameras.
* Pointflow ground truth: F0 moved rigidly by the body's pose at each keypose:
  ``p_k = T_k T_0^-1 p_0``.
* RoTri ground truth: ``rotri_vector(left TCP, right TCP, body pose)`` at every step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotri_exec.exceptions import ConfigError, InvalidInput
from rotri_exec.rotri import rotri_vector
from rotri_exec.spatial import pose_inv, quat_rotate
from rotri_exec.tasks.camera import Camera
from rotri_exec.tasks.render import Frame, depth_to_points


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned crop box in the world frame [m]."""

    lower: tuple[float, float, float] = (0.0, -0.6, -0.005)
    upper: tuple[float, float, float] = (0.9, 0.6, 0.7)

    def __post_init__(self):
        if any(lo >= up for lo, up in zip(self.lower, self.upper)):
            raise ConfigError(f"workspace `lower` must be below `upper`. Got {self.lower}, {self.upper}")

    def contains(self, p: np.ndarray) -> np.ndarray:
        return np.all((p >= np.asarray(self.lower)) & (p <= np.asarray(self.upper)), axis=-1)


def fuse(cameras: tuple[Camera, ...], frames: dict[str, Frame], workspace: Workspace = Workspace()):
    """All cameras' valid pixels as world points: (xyz [M, 3], rgb [M, 3] uint8, seg [M] uint8)."""
    xyz, rgb, seg = [], [], []
    for c in cameras:
        f = frames[c.name]
        p, idx = depth_to_points(c, f.depth, f.cam_to_world)
        keep = workspace.contains(p)
        xyz.append(p[keep])
        rgb.append(f.rgb.reshape(-1, 3)[idx[keep]])
        seg.append(f.seg.reshape(-1)[idx[keep]])
    return np.concatenate(xyz), np.concatenate(rgb), np.concatenate(seg)


def sample_indices(n_avail: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """n indices into n_avail items: without replacement where possible, sorted for locality."""
    if n_avail == 0:
        raise InvalidInput("points", "no points to sample from")
    idx = rng.choice(n_avail, n, replace=n_avail < n)
    return np.sort(idx)


def point_cloud(cameras, frames, n_points: int, rng, workspace: Workspace = Workspace()):
    """Fixed-size fused cloud: xyz [n, 3] float32, rgb [n, 3] uint8, seg [n] uint8, n_valid (before sampling)."""
    xyz, rgb, seg = fuse(cameras, frames, workspace)
    idx = sample_indices(len(xyz), n_points, rng)
    return xyz[idx].astype(np.float32), rgb[idx], seg[idx], len(xyz)


def initial_object_points(cameras, frames, seg_ids: list[int], n: int, rng,
                          workspace: Workspace = Workspace()) -> tuple[np.ndarray, int]:
    """F0: n world points [n, 3] from the mask of the given segmentation ids (and the mask size)."""
    xyz, _, seg = fuse(cameras, frames, workspace)
    mask = np.isin(seg, seg_ids)
    pts = xyz[mask]
    if len(pts) == 0:
        raise InvalidInput("f0", f"no pixel of segmentation ids {seg_ids} is visible in the first frame")
    return pts[sample_indices(len(pts), n, rng)], len(pts)


def pointflow(f0: np.ndarray, pose0: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """F0 [N, 3] (world, at pose0 [7]) moved to each pose [K, 7] -> [K, N, 3]."""
    local = quat_rotate(pose_inv(pose0)[None, 3:], f0) + pose_inv(pose0)[:3]  # [N, 3] in the body frame
    return quat_rotate(poses[:, None, 3:], local[None]) + poses[:, None, :3]


def rotri_ground_truth(tcp: np.ndarray, body_pose: np.ndarray) -> np.ndarray:
    """[T, 21] RoTri of TCPs [T, 2, 7] and a body's poses [T, 7]."""
    return rotri_vector(tcp[:, 0], tcp[:, 1], body_pose)


__all__ = ["Workspace", "fuse", "initial_object_points", "point_cloud", "pointflow", "rotri_ground_truth"]
