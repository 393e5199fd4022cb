"""The experts' segments planned by the project's executor (``rotri_exec.pipeline.Executor``).

:class:`ExecutorSegmentPlanner` has the interface of
:class:`~rotri_exec.tasks.motion.SegmentPlanner` (``waypoints``, ``plan``): the segment's
Cartesian path becomes a ``Proposal`` (dense TCP targets, the current joint state and
grippers, the scene of the world's bodies with what is held), which the executor turns
into a checked, possibly projected or replanned, TOPPRA-timed trajectory at the
controller rate that passed its final check. That trajectory is then slowed down
uniformly to a whole number of recording periods (the segment ends on a recorded frame,
at rest; speeds and accelerations only shrink) and re-checked against the world's
bodies that the executor's scene cannot express (objects riding on a held one), with the
segment's allowances.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from rotri_exec.config import ExecutorConfig
from rotri_exec.model import DualArmModel
from rotri_exec.pipeline import Executor
from rotri_exec.tasks.motion import MotionConfig, MotionResult, MotionStatus, SegmentPlanner
from rotri_exec.timing import TimingConfig
from rotri_exec.types import ArmTrajectory, Proposal, RobotStateIn, Scene, SceneObject

log = logging.getLogger(__name__)


def omitted_bodies(world) -> set[str]:
    """Bodies whose motion the executor's scene cannot express: the riders of held bodies
    (they are left out of the scene; a held multi-part body is in it, its parts attached)."""
    held_bodies = {world.held_by(a) for a in ("left", "right")} - {None}
    return {r for r, (sup, _) in world.riders.items() if sup in held_bodies}


def world_scene(world) -> Scene:
    """The executor's view of the world: every part of the bodies, the grasped part as held.

    A held multi-part body is held by the part nearest to the holding TCP (the one between
    the fingers); the parts of a movable multi-part body are attached to its first part
    (``Scene.attached``), so the checker moves all of them with the held one. Bodies riding
    on a held body are left out (they move with it; the segment planner re-checks them).
    """
    held_bodies = {world.held_by(a) for a in ("left", "right")} - {None}
    riders = {r for r, (sup, _) in world.riders.items() if sup in held_bodies}
    objs, held, attached = [], {"left": None, "right": None}, {}
    for name, b in world.bodies.items():
        if name in riders:
            continue
        poses = b.part_poses()
        if name in held_bodies:
            arms = [a for a in ("left", "right") if world.held_by(a) == name]
            a = ("left", "right").index(arms[0])
            k = int(np.argmin(np.linalg.norm(poses[:, :3] - world.tcp[a, :3], axis=1)))
            for arm in arms:
                held[arm] = b.parts[k].name
        for k, part in enumerate(b.parts):
            objs.append(SceneObject(part.name, part.shape, poses[k]))
        attached.update(b.attachments())
    return Scene(tuple(objs), held, attached)


class ExecutorSegmentPlanner:
    """Segments through ``Executor.plan`` (IK, checks, projection, OMPL fallback, TOPPRA, final check)."""

    def __init__(self, model: DualArmModel, config: MotionConfig | None = None, executor=None):
        config = config or MotionConfig()
        self.model = model
        self.cfg = config
        self.chain = SegmentPlanner(model, config)
        self.executor = executor or Executor(model, ExecutorConfig(timing=TimingConfig(
            velocity=config.velocity, acceleration=config.acceleration, rate_hz=config.control_hz)))

    def waypoints(self, start, target, path=None):
        return self.chain.waypoints(start, target, path)

    def plan(self, q0, targets, world=None, allow=(), gripper=(1.0, 1.0)) -> MotionResult:
        t0 = time.perf_counter()
        empty = np.zeros((0, 12))
        g = np.repeat(np.asarray(gripper, float)[None], len(targets), 0)
        proposal = Proposal(RobotStateIn.create(q0, g[0]), ArmTrajectory.create(targets[:, 0], g[:, 0], "left"),
                            ArmTrajectory.create(targets[:, 1], g[:, 1], "right"),
                            scene=world_scene(world) if world is not None else None)
        plan = self.executor.plan(proposal)
        if not plan.feasible:
            log.info("executor: %s", plan.reason)
            return MotionResult(MotionStatus.EXECUTOR_INFEASIBLE, str(plan.reason), empty, empty, empty,
                                time_ms=1e3 * (time.perf_counter() - t0))
        q, qd, qdd = self._whole_periods(plan.timed)
        q[0] = q0
        dmin_r, dmin_o, where = self.chain._distances(q, world, allow, only=omitted_bodies(world) if world else set(),
                                                      robot=False)
        if dmin_o < self.cfg.object_margin:
            return MotionResult(MotionStatus.OBJECT_COLLISION, f"object distance {1e3 * dmin_o:.1f} mm ({where[1]})",
                                empty, empty, empty, time_ms=1e3 * (time.perf_counter() - t0))
        return MotionResult(MotionStatus.OK, plan.status.value, q, qd, qdd, dmin_r, dmin_o,
                            1e3 * (time.perf_counter() - t0))

    def _whole_periods(self, timed):
        """Resample the executor's timed trajectory, slowed to whole recording periods."""
        cfg = self.cfg
        t = timed.t - timed.t[0]
        T = float(t[-1])
        period = 1.0 / cfg.record_hz
        n_rec = max(2, math.ceil(T / period - 1e-9))
        Tp = n_rec * period
        n = round(Tp * cfg.control_hz) + 1
        k = T / Tp
        ts = np.clip(np.linspace(0.0, Tp, n) * k, 0.0, T)
        interp = lambda A: np.stack([np.interp(ts, t, A[:, j]) for j in range(A.shape[1])], 1)
        q, qd, qdd = interp(timed.q), interp(timed.qd) * k, interp(timed.qdd) * k * k
        q[-1] = timed.q[-1]
        qd[0] = qd[-1] = 0.0
        return q, qd, qdd
