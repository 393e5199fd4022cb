"""Small synthetic ``rotri-episode/1`` episodes for tests and benchmarks.

A box on a table is grasped by both TCPs from its sides, lifted and turned, then held;
the scene point cloud (box surface + table patch) is rendered per step from the box
pose, F0 is 200 points of the box surface at step 0. Real demonstrations come from the
task experts (``rotri-exec demos``); these only exercise the data path and the network.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rotri_exec.episodes import Episode, write_episode
from rotri_exec.spatial import pose_mul, quat_rotate


def _yaw_quat(yaw: np.ndarray) -> np.ndarray:
    yaw = np.asarray(yaw, float)
    return np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], -1)


def _box_surface(size: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """[n, 3] points uniformly on the faces of a box centred at the origin."""
    areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]]).repeat(2)
    face = rng.choice(6, size=n, p=areas / areas.sum())
    p = (rng.random((n, 3)) - 0.5) * size
    axis = face // 2
    p[np.arange(n), axis] = np.where(face % 2 == 0, -0.5, 0.5) * size[axis]
    return p


def make_episode(seed: int, T: int = 60, n_points: int = 1024, n_q: int = 200) -> Episode:
    """One synthetic bimanual lift (deterministic in ``seed``)."""
    rng = np.random.default_rng(seed)
    size = np.array([0.12, 0.30, 0.08]) * rng.uniform(0.9, 1.1, 3)
    start = np.array([0.45 + rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.04 + size[2] / 2])
    t = np.arange(T)
    grasp, lift_end = int(0.3 * T), int(0.75 * T)
    s = np.clip((t - grasp) / (lift_end - grasp), 0.0, 1.0)
    s = 0.5 - 0.5 * np.cos(np.pi * s)  # smooth lift
    yaw = 0.4 * s * (1 if seed % 2 == 0 else -1)
    box = np.zeros((T, 7))
    box[:, :3] = start + s[:, None] * np.array([0.0, 0.0, 0.20])
    box[:, 3:] = _yaw_quat(yaw)
    # TCPs: approach along y from 0.12 m outside each side face, then move with the box
    a = np.clip(t / grasp, 0.0, 1.0)
    a = 0.5 - 0.5 * np.cos(np.pi * a)
    off = size[1] / 2 + 0.12 * (1 - a)  # [T]
    down = np.array([1.0, 0.0, 0.0, 0.0])  # TCP z axis pointing down (180 deg about x)
    tcp = np.zeros((T, 2, 7))
    for k, sign in enumerate((+1.0, -1.0)):  # left at +y, right at -y
        local = np.zeros((T, 7))
        local[:, 1] = sign * off
        local[:, 3:] = down
        tcp[:, k] = pose_mul(box, local)
    gripper = np.where(t[:, None] >= grasp, 0.0, 1.0).repeat(2, 1)
    held = np.where(t[:, None] >= grasp, 0, -1).repeat(2, 1)
    keyposes = np.array([grasp, lift_end, T - 1])
    # scene point cloud: 40 % box, 60 % table patch around the start
    n_box = int(0.4 * n_points)
    body = _box_surface(size, n_box, rng)
    table = np.column_stack([start[0] + rng.uniform(-0.3, 0.3, n_points - n_box),
                             start[1] + rng.uniform(-0.4, 0.4, n_points - n_box), np.full(n_points - n_box, 0.0)])
    points = np.zeros((T, n_points, 3), np.float32)
    for i in range(T):
        points[i, :n_box] = quat_rotate(box[i, 3:], body) + box[i, :3]
        points[i, n_box:] = table
    colors = np.zeros((T, n_points, 3), np.float32)
    colors[:, :n_box] = [0.8, 0.2, 0.1]
    colors[:, n_box:] = [0.5, 0.5, 0.5]
    f0 = (quat_rotate(box[0, 3:], _box_surface(size, n_q, rng)) + box[0, :3]).astype(np.float32)
    return Episode.create(
        gripper=gripper, rate_hz=20.0, tcp=tcp, objects={"box": ({"type": "box", "size": size.tolist()}, box)},
        held=held, keyposes=keyposes, task="lift_box", instruction="lift the box with both hands", seed=seed,
        success=True, object="box", obs={"points": points, "colors": colors, "f0": f0}, name=f"synthetic_{seed:03d}")


def write_synthetic(directory: str | Path, n: int = 8, T: int = 60, n_points: int = 1024, seed: int = 0) -> list[Path]:
    """Write ``n`` synthetic episodes as ``episode_XXX.h5`` into ``directory``."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    return [write_episode(d / f"episode_{i:03d}.h5", make_episode(seed + i, T=T, n_points=n_points),
                          compression=None) for i in range(n)]
