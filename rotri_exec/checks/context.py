"""`CheckContext`: everything a check reads about one trajectory, built once per evaluation.

Every check has one signature, ``evaluate(ctx: CheckContext) -> CheckReport``; the checker builds
the context (FK, grasp schedule, collision world) once and hands the same one to each check.
A check used on its own needs only the fields it reads (the others default to "none")::

    ReleaseSupportCheck(CheckConfig()).evaluate(CheckContext(schedule=sched, scene=scene, table_z=0.0))
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rotri_exec.budget import NEVER, Deadline
from rotri_exec.geometry.world import CollisionWorld
from rotri_exec.grasping.schedule import GraspSchedule
from rotri_exec.model import DualArmModel
from rotri_exec.types import JointTrajectory, Proposal, Scene


@dataclass(frozen=True, kw_only=True)
class CheckContext:
    """The inputs of every check for one trajectory.

    Attributes:
        traj: the validated joint trajectory (q [T, 12], gripper [T, 2], optional dt).
        model: the dual-arm model (joint limits and names).
        tcp: [T, 2, 4, 4] executed TCP placements (left, right), FK of ``traj.q``.
        schedule: what is held, carried and let go of at each step (None: nothing to hold).
        world: the collision world of ``scene``.
        scene: the objects and what is held at the start (None: none).
        proposal: the proposal the trajectory answers (targets, predicted RoTri), or None.
        object_poses: optional measured object poses [T, N, 4, 4] (``schedule.names`` order).
        table_z: height of the table top [m]; not finite: no table.
        deadline: checked between chunks of the swept collision check.
    """

    traj: JointTrajectory | None = None
    model: DualArmModel | None = None
    tcp: np.ndarray | None = None
    schedule: GraspSchedule | None = None
    world: CollisionWorld | None = None
    scene: Scene | None = None
    proposal: Proposal | None = None
    object_poses: np.ndarray | None = None
    table_z: float = -math.inf
    deadline: Deadline = NEVER
