"""Policies of the closed loop: RoTri-Diff from a checkpoint, and the expert replayed.

A loop policy has ``reset(loop, instance, world)`` (once per episode) and
``propose(world, q, gripper, scene, k) -> Proposal`` (decision k; q [12] rad, gripper [2]).

* :class:`RoTriDiffLoopPolicy`: renders the observation (:class:`~.observe.WorldObserver`) and
  calls :meth:`policy.inference.RoTriDiffPolicy.propose` with noise drawn from a generator
  seeded by (episode seed, decision): deterministic, and a new draw after an infeasible plan.
  Predicted gripper openness is clipped to [0, 1] (the wire format's range) before the
  Proposal is built; ``time_ms`` of the last call separates rendering from inference. It
  observes (F0, RoTri) the body its checkpoint was trained on (meta.json ``object``), else the
  task's first primary body.
* :class:`ExpertReplayPolicy`: runs the task's scripted expert on the same instance once
  (through the same executor), then proposes its recorded TCP path keypose by keypose.
  Through the loop it must succeed exactly where the expert does: the loop loses nothing.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from pathlib import Path

import numpy as np

from policy.configs import ARM_VIEWS
from policy.evaluation.observe import WorldObserver
from policy.inference import RoTriDiffPolicy
from rotri_exec.exceptions import InvalidInput
from rotri_exec.tasks.executor_backend import ExecutorSegmentPlanner
from rotri_exec.tasks.expert import run_expert
from rotri_exec.tasks.motion import MotionConfig
from rotri_exec.types import ArmTrajectory, Keyposes, Proposal, RobotStateIn

log = logging.getLogger(__name__)


def _meta(checkpoint) -> dict:
    meta = Path(checkpoint) / "meta.json"
    return json.loads(meta.read_text()) if meta.is_file() else {}


def trained_object(checkpoint) -> str | None:
    """The ``object`` a checkpoint's meta.json records (the body of its F0), or None."""
    obj = _meta(checkpoint).get("object")
    return str(obj) if obj else None


def trained_arm_views(checkpoint) -> tuple[str, str] | None:
    """The ``arm_views`` (left, right: "first" / "current") a checkpoint's meta.json records, or None."""
    views = _meta(checkpoint).get("arm_views")
    return (str(views[0]), str(views[1])) if views else None


def trained_arm_objects(checkpoint) -> tuple[str, str] | None:
    """The ``arm_objects`` (left, right) a checkpoint's meta.json records (its arms' anchors), or None."""
    arms = _meta(checkpoint).get("arm_objects")
    return (str(arms[0]), str(arms[1])) if arms else None


class ClippedGripperPolicy(RoTriDiffPolicy):
    """RoTri-Diff whose predicted gripper openness is clipped to [0, 1] (the wire format's range)."""

    def predict(self, *a, **kw):
        o = super().predict(*a, **kw)
        clip = lambda g: None if g is None else np.clip(g, 0.0, 1.0)
        return dataclasses.replace(o, dense_gripper=clip(o.dense_gripper), kp_gripper=clip(o.kp_gripper))


class RoTriDiffLoopPolicy:
    def __init__(self, policy, body: str | None = None, steps: int | None = None,
                 arm_bodies: tuple[str, str] | None = None, arm_views: tuple[str, str] | None = None):
        self.policy = ClippedGripperPolicy(policy.net)
        self.body = body
        self.arm_bodies = arm_bodies  # each arm's object (a checkpoint with arm_anchors)
        self.arm_views = arm_views  # and whether it is its first view or the current one
        if arm_views is not None and (len(arm_views) != 2 or any(v not in ARM_VIEWS for v in arm_views)):
            raise InvalidInput("arm_views", f"two of {ARM_VIEWS}, left first. Got {arm_views!r}")
        if policy.cfg.arm_anchors and arm_bodies is None:
            raise InvalidInput("arm_bodies", "the checkpoint anchors each arm on its own object (arm_anchors) but "
                               "names no arm_objects in its meta.json: give arm_bodies=(left, right)")
        self.steps = steps  # denoising steps (None: the checkpoint's num_inference_steps)
        self.observer = None
        self.seed = 0
        self.last = {"observe_ms": 0.0, "inference_ms": 0.0}

    @classmethod
    def from_checkpoint(cls, path, body: str | None = None, steps: int | None = None) -> RoTriDiffLoopPolicy:
        """``body`` None: the object the checkpoint was trained on (its meta.json ``object``, written by
        training from the episodes' ``object``), else the task's first primary body."""
        return cls(RoTriDiffPolicy.from_checkpoint(path), body or trained_object(path), steps,
                   trained_arm_objects(path), trained_arm_views(path))

    def reset(self, loop, inst, world) -> None:
        body = self.body or loop.task.primary[0]
        if body not in inst.bodies:
            raise InvalidInput("policy body", f"the policy observes {body!r}, which task {loop.task.name!r} does not "
                               f"have (bodies: {sorted(inst.bodies)})")
        for b in self.arm_bodies or ():
            if b not in inst.bodies:
                raise InvalidInput("policy arm bodies", f"the policy anchors an arm on {b!r}, which task "
                                   f"{loop.task.name!r} does not have (bodies: {sorted(inst.bodies)})")
        self.observer = WorldObserver(loop.model, inst, body, arm_bodies=self.arm_bodies, arm_views=self.arm_views)
        self.seed = inst.seed

    def propose(self, world, q, gripper, scene, k: int) -> Proposal:
        t0 = time.perf_counter()
        names = {o.name for o in scene.objects}
        obj = self.observer.body if self.observer.body in names else None
        obs = self.observer.observe(world, q, gripper, scene=scene, obj=obj)
        t1 = time.perf_counter()
        rng = np.random.default_rng([self.seed, k, 11])
        noise = rng.standard_normal(self.policy.noise_shape)
        p = self.policy.propose(obs, noise=noise, steps=self.steps, seed=int(self.seed * 100 + k))
        self.last = {"observe_ms": 1e3 * (t1 - t0), "inference_ms": 1e3 * (time.perf_counter() - t1)}
        return p


class ExpertReplayPolicy:
    """The scripted expert's recorded path, proposed one keypose-to-keypose piece per decision."""

    def __init__(self):
        self.rollout = None
        self.pieces: list[tuple[int, int]] = []

    def reset(self, loop, inst, world) -> None:
        c = loop.cfg
        motion = MotionConfig(velocity=c.velocity, acceleration=c.acceleration, control_hz=c.control_hz,
                              record_hz=c.record_hz)
        planner = ExecutorSegmentPlanner(loop.model, motion, executor=loop.executor)
        self.rollout = r = run_expert(loop.task, inst, loop.model, planner, dwell=c.dwell)
        keys = sorted({int(k) for k in r.script_keyposes})
        starts = [0] + keys[:-1]
        self.pieces = [(a, b) for a, b in zip(starts, keys) if b > a]

    @property
    def expert_success(self) -> bool:
        return bool(self.rollout is not None and self.rollout.success)

    def propose(self, world, q, gripper, scene, k: int) -> Proposal:
        r = self.rollout
        a, b = self.pieces[min(k, len(self.pieces) - 1)]
        sl = slice(a + 1, b + 1)
        tcp, g = r.tcp[sl], r.gripper[sl]
        left, right = ArmTrajectory.create(tcp[:, 0], g[:, 0], "left"), ArmTrajectory.create(tcp[:, 1], g[:, 1], "right")
        kp = Keyposes(ArmTrajectory(tcp[-1:, 0], g[-1:, 0]), ArmTrajectory(tcp[-1:, 1], g[-1:, 1]),
                      np.array([len(tcp) - 1]))
        return Proposal(RobotStateIn.create(q, np.clip(gripper, 0, 1)), left, right, dt=1.0 / r.record_hz,
                        keyposes=kp, scene=scene)
