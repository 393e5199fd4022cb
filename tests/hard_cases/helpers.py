"""Builders shared by the checks tests and the hard-case suite (real model, real IK)."""

from __future__ import annotations

import numpy as np

from rotri_exec.ik import TrajectoryIK
from rotri_exec.types import JointTrajectory

DOWN = np.array([1.0, 0.0, 0.0, 0.0])  # TCP z pointing down (180 deg about world x), fingers close along y
DOWN_X = np.array([np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0])  # pointing down, fingers close along world x


def pose(p, quat=DOWN) -> np.ndarray:
    return np.concatenate([np.asarray(p, float), np.asarray(quat, float)])


def line(a, b, T: int) -> np.ndarray:
    """[T, ...] linear interpolation from a to b (inclusive)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    s = np.linspace(0.0, 1.0, T).reshape((T,) + (1,) * a.ndim)
    return a + s * (b - a)


def solve(model, targets, q0=None) -> np.ndarray:
    """IK of world TCP targets [T, 2, 7] (must succeed) -> q [T, 12]."""
    res = TrajectoryIK(model).solve(np.asarray(targets, float), model.home if q0 is None else q0)
    assert res.ok, res.summary()
    return res.q


def traj(q, gripper=None, dt=None) -> JointTrajectory:
    q = np.atleast_2d(np.asarray(q, float))
    return JointTrajectory.create(q, None if gripper is None else np.asarray(gripper, float), dt)


def drawer_held_by_right(model):
    """put_item_in_drawer (seed 0) with the right gripper closed on the drawer's handle, the left
    at home: (world, the executor's scene of it, the handle site pose [7])."""
    from rotri_exec.tasks.executor_backend import world_scene
    from rotri_exec.tasks.registry import get_task
    from rotri_exec.tasks.world import World

    task = get_task("put_item_in_drawer")
    w = World(task, task.sample(0).bodies)
    handle = w.bodies["drawer"].site_pose("handle")
    tcp = np.stack([model.tcp_poses(model.home)[0], handle])
    w.step(tcp, np.ones(2))
    w.step(tcp, np.array([1.0, 0.0]))
    return w, world_scene(w), handle
