"""Record an expert rollout as a ``rotri-episode/1`` HDF5 file (via :mod:`rotri_exec.episodes`).

What one file holds (the episode format of rotri_exec.episodes, extended by optional groups):

* root: ``q``, ``tcp``, ``gripper``, ``objects/<part>/pose``, ``held``, ``keyposes`` (found by
  the keypose heuristic), ``rotri`` of the task's first primary body, attrs ``task``,
  ``instruction``, ``seed``, ``success``, ``rate_hz``, ``object``.
* ``obs/``: ``frames`` [F] (the steps that have observations: the first one and every
  keypose, plus every ``obs_every``-th step if asked), per camera ``<cam>/rgb`` [F, H, W, 3]
  uint8, ``<cam>/depth`` [F, H, W] float32 [m] (0 = no hit), ``<cam>/segmentation``
  [F, H, W] uint8, ``<cam>/intrinsics`` [3, 3], ``<cam>/cam_to_world`` [F, 4, 4];
  ``pcd/xyz`` [F, N, 3] float32 (world), ``pcd/rgb`` [F, N, 3] uint8, ``pcd/segmentation``
  [F, N]; ``segmentation_labels`` (JSON: id -> name); ``f0/<body>`` [200, 3] world points
  of the first frame's mask.
* ``gt/``: ``qd`` [T, 12] (joint velocities, what the heuristic reads), ``script_keyposes``
  [K'], ``pointflow/<body>`` [K, 200, 3] (F0 at each keypose), ``rotri/<body>`` [T, 21],
  ``body_pose/<body>`` [T, 7], ``events`` (JSON).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from rotri_exec import episodes
from rotri_exec.spatial import pose_mul
from rotri_exec.tasks.camera import Camera, default_cameras
from rotri_exec.tasks.expert import Rollout
from rotri_exec.tasks.keyposes import KeyposeConfig, discover_keyposes
from rotri_exec.tasks.observations import (
    Workspace,
    initial_object_points,
    point_cloud,
    pointflow,
    rotri_ground_truth,
)
from rotri_exec.tasks.render import SceneRenderer

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RecordConfig:
    """Attributes:
        cameras: the rig (default: front + one per wrist, 128 x 128).
        n_points: points per fused cloud.
        n_f0: initial object points per body.
        obs_every: also render every n-th step (0: only the first step and the keyposes).
        compression: HDF5 compression of the larger datasets.
    """

    cameras: tuple[Camera, ...] = field(default_factory=default_cameras)
    n_points: int = 4096
    n_f0: int = 200
    obs_every: int = 0
    workspace: Workspace = field(default_factory=Workspace)
    keyposes: KeyposeConfig = field(default_factory=KeyposeConfig)
    compression: str | None = "gzip"


def part_poses(rollout: Rollout, t: int):
    """(name, shape, world pose [7], colour) of every part at step t."""
    out = []
    for name, b in rollout.instance.bodies.items():
        P = rollout.body_poses[name][t]
        for p in b.parts:
            out.append((p.name, p.shape, pose_mul(P, p.offset), p.color))
    return out


def build_episode(rollout: Rollout, renderer: SceneRenderer, task, config: RecordConfig = RecordConfig()):
    """The episode (with obs) and the ground-truth tree of a rollout."""
    inst = rollout.instance
    T = rollout.T
    keys = discover_keyposes(rollout.qd, rollout.gripper, config.keyposes)
    frames = sorted({0, *keys.tolist(), *(range(0, T, config.obs_every) if config.obs_every else ())})
    rng = np.random.default_rng([inst.seed, 7])
    obs: dict = {"frames": np.asarray(frames, np.int64),
                 "segmentation_labels": np.bytes_(renderer.labels_json())}
    cams = {c.name: {"rgb": [], "depth": [], "segmentation": [], "cam_to_world": []} for c in config.cameras}
    pcd = {"xyz": [], "rgb": [], "segmentation": []}
    first = None
    for t in frames:
        fr = renderer.render_all(config.cameras, rollout.q[t], rollout.tcp[t], part_poses(rollout, t))
        if first is None:
            first = fr
        for c in config.cameras:
            f = fr[c.name]
            cams[c.name]["rgb"].append(f.rgb)
            cams[c.name]["depth"].append(f.depth)
            cams[c.name]["segmentation"].append(f.seg)
            cams[c.name]["cam_to_world"].append(f.cam_to_world)
        xyz, rgb, seg, _ = point_cloud(config.cameras, fr, config.n_points, rng, config.workspace)
        pcd["xyz"].append(xyz)
        pcd["rgb"].append(rgb)
        pcd["segmentation"].append(seg)
    for c in config.cameras:
        obs[c.name] = {k: np.stack(v) for k, v in cams[c.name].items()}
        obs[c.name]["intrinsics"] = c.K
    obs["pcd"] = {k: np.stack(v) for k, v in pcd.items()}
    gt: dict = {"qd": rollout.qd, "script_keyposes": np.asarray(rollout.script_keyposes, np.int64),
                "imitate_from": np.int64(rollout.imitate_from),
                "pointflow": {}, "rotri": {}, "body_pose": {},
                "events": json.dumps([e.__dict__ for e in rollout.events]),
                "segments": json.dumps([{"name": n, "plan": p} for n, p in zip(rollout.segment_names,
                                                                               rollout.segment_plans)])}
    obs["f0"] = {}
    for body in task.primary:
        ids = [renderer.seg_ids[p.name] for p in inst.bodies[body].parts]
        f0, _ = initial_object_points(config.cameras, first, ids, config.n_f0, rng, config.workspace)
        obs["f0"][body] = f0.astype(np.float64)
        P = rollout.body_poses[body]
        gt["pointflow"][body] = pointflow(f0, P[0], P[keys])
        gt["rotri"][body] = rotri_ground_truth(rollout.tcp, P)
        gt["body_pose"][body] = P
    objects, names, attached = {}, [], {}
    for name, b in inst.bodies.items():
        for p in b.parts:
            objects[p.name] = (p.shape, pose_mul(rollout.body_poses[name], p.offset))
            names.append(p.name)
        attached.update(b.attachments())
    names = sorted(names)
    held = np.array([[names.index(rollout.held[arm][t]) if rollout.held[arm][t] else -1
                      for arm in ("left", "right")] for t in range(T)], dtype=np.int64)
    main = task.primary[0]
    ep = episodes.Episode.create(
        gripper=rollout.gripper, rate_hz=rollout.record_hz, q=rollout.q, tcp=rollout.tcp, objects=objects,
        held=held, keyposes=keys, rotri=gt["rotri"][main], task=task.name, instruction=inst.instruction,
        seed=inst.seed, success=rollout.success, object=main, obs=obs, attached=attached)
    return ep, gt


def _write_tree(group, tree: dict, compression) -> None:
    for k, v in tree.items():
        if isinstance(v, dict):
            _write_tree(group.create_group(k), v, compression)
        elif isinstance(v, str):
            group.create_dataset(k, data=np.bytes_(v))
        else:
            a = np.asarray(v)
            group.create_dataset(k, data=a, compression=compression if a.size > 64 else None)


def write(path: str | Path, episode, gt: dict, compression: str | None = "gzip") -> Path:
    """Write the episode with rotri_exec.episodes, then add the ``gt/`` group."""
    path = Path(path)
    episodes.write_episode(path, episode, compression=compression)
    with h5py.File(path, "a") as f:
        _write_tree(f.create_group("gt"), gt, compression)
    return path
