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
