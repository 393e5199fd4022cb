"""Run a task's scripted expert: plan each segment, simulate the world, collect the record.

:func:`run_expert` drives the script (a generator of :class:`~rotri_exec.tasks.base.Segment`)
segment by segment: the segment's Cartesian path is planned by
:class:`~rotri_exec.tasks.motion.SegmentPlanner` from the current joint state, executed
sample by sample in the :class:`~rotri_exec.tasks.world.World` at the controller rate,
and a gripper change is held for ``1 + dwell`` recording periods with the arms at rest.
The result holds the controller-rate trajectory and the recording-rate frames, the
script's own keypose frames, the world's events and the success predicate.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from rotri_exec.exceptions import NotFound
from rotri_exec.ik import tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.tasks.base import WORLDS, Task, TaskInstance
from rotri_exec.tasks.executor_backend import ExecutorSegmentPlanner
from rotri_exec.tasks.motion import MotionConfig, SegmentPlanner
from rotri_exec.tasks.perturb import Perturbation, is_free_approach, perturbation_rng
from rotri_exec.tasks.physics_world import PhysicsWorld
from rotri_exec.tasks.recovery import MissedGrasp, closing_arms, recovery_segments
from rotri_exec.tasks.world import ARMS, Event, World, WorldConfig

log = logging.getLogger(__name__)


class RolloutStatus(enum.Enum):
    SUCCESS = "success"
    PLANNING_FAILED = "planning_failed"  # a segment had no feasible motion
    TASK_FAILED = "task_failed"  # all motions executed, the success predicate is false


@dataclass
class Rollout:
    """An expert episode before recording.

    Frames are at ``record_hz``; ``fine_*`` arrays at the controller rate.
    """

    status: RolloutStatus
    reason: str
    instance: TaskInstance
    record_hz: float
    q: np.ndarray  # [T, 12] rad
    qd: np.ndarray  # [T, 12] rad/s
    gripper: np.ndarray  # [T, 2] commanded openness (left, right)
    tcp: np.ndarray  # [T, 2, 7]
    body_poses: dict[str, np.ndarray]  # body -> [T, 7]
    held: dict[str, list]  # arm -> [T] body name or None
    script_keyposes: list[int]  # frame of each script keypose
    segment_names: list[str]
    events: list[Event] = field(default_factory=list)
    segment_plans: list[str] = field(default_factory=list)  # how each motion was planned
    time_ms: float = 0.0
    # frames before this one show a deliberate mistake (a recovery demonstration's missed grasp
    # and the approach to it): a policy should learn from the recovery after it, not imitate them
    imitate_from: int = 0

    @property
    def T(self) -> int:
        return len(self.q)

    @property
    def success(self) -> bool:
        return self.status is RolloutStatus.SUCCESS


class _Recorder:
    def __init__(self, world, sub: int, rate_hz: float):
        self.world, self.sub, self.rate_hz = world, sub, rate_hz
        self.physics = isinstance(world, PhysicsWorld)
        self.q, self.qd, self.g, self.tcp = [], [], [], []
        self.poses = {k: [] for k in world.bodies}
        self.held = {"left": [], "right": []}
        self.n_fine = 0

    def add(self, q, qd, g, tcp, qdd=None):
        """Feed controller samples [n, ...]; every ``sub``-th one is recorded. ``qdd``: the
        planned accelerations (physics streams them as feedforward; default: at rest)."""
        qdd = np.zeros_like(q) if qdd is None else qdd
        for k in range(len(q)):
            if self.physics:
                self.world.stream(q[k], qd[k], qdd[k], g[k], self.rate_hz)
            else:
                self.world.step(tcp[k], g[k])
            if self.n_fine % self.sub == 0:
                self.q.append(q[k])
                self.qd.append(qd[k])
                self.g.append(g[k])
                self.tcp.append(tcp[k])
                for name, b in self.world.bodies.items():
                    self.poses[name].append(b.pose.copy())
                for arm in ("left", "right"):
                    self.held[arm].append(self.world.held_by(arm))
            self.n_fine += 1
        if self.physics:
            self.world.sync()

    @property
    def frames(self) -> int:
        return len(self.q)


BACKENDS = ("executor", "chain")
# [s] rest after a gripper command in physics: the MJCF gripper closes its 43 mm per finger in
# ~0.3 s (force-limited at 0.15 m/s); the kinematic world's grippers act at once
PHYSICS_GRIPPER_S = 0.4


def make_planner(model: DualArmModel, backend: str = "executor", motion: MotionConfig | None = None):
    """The segment planner: ``executor`` (rotri_exec.pipeline.Executor, the default) or
    ``chain`` (IK + TOPPRA + checks of :mod:`rotri_exec.tasks.motion`, no projection/fallback)."""
    if backend == "executor":
        return ExecutorSegmentPlanner(model, motion)
    if backend == "chain":
        return SegmentPlanner(model, motion)
    raise NotFound("planner backend", backend, BACKENDS)


def _plan_segment(planner, q, start, target, seg, world, grip):
    """Plan one segment's motion from joints q (TCPs ``start``) to ``target``."""
    targets = planner.waypoints(start, target, seg.path)
    targets[0] = start
    return planner.plan(q, targets, world, seg.allow, gripper=grip)


def run_expert(task: Task, inst: TaskInstance, model: DualArmModel, planner=None,
               motion: MotionConfig | None = None, world_config: WorldConfig | None = None,
               dwell: int = 1, max_segments: int = 40, perturb: Perturbation | None = None,
               recovery: MissedGrasp | None = None, world: str = "kinematic") -> Rollout:
    """Execute the task's script on its instance; never raises for an infeasible motion.

    ``perturb`` (DART-style, :mod:`rotri_exec.tasks.perturb`) moves the target of every free-space
    approach segment by a random offset drawn from the instance's seed; when the perturbed
    waypoint cannot be planned the segment falls back to the script's own target.

    ``recovery`` (:mod:`rotri_exec.tasks.recovery`) makes the first grasp of some episodes miss
    (drawn from the seed); when the world then holds nothing for a missing arm, the recovery
    segments (open, back off, the exact grasp again) run before the script goes on.

    ``world``: ``kinematic`` (the task's rules) or ``mujoco`` (every controller sample streamed
    into contact physics, :class:`~rotri_exec.tasks.physics_world.PhysicsWorld`; the success is
    judged on the physics state after it settles)."""
    t0 = time.perf_counter()
    planner = planner or make_planner(model, "executor", motion)
    cfg = planner.cfg
    sub = round(cfg.control_hz / cfg.record_hz)
    q = model.home.copy()
    grip = np.ones(2)
    tcp0 = tcp_poses(model, q[None])[0]
    if world == "mujoco":
        world = PhysicsWorld(task, inst, model, q0=q, world_config=world_config or WorldConfig())
    elif world == "kinematic":
        world = World(task, inst.bodies, table_z=model.table_top_z if np.isfinite(model.table_top_z) else 0.0,
                      config=world_config or WorldConfig())
        world.tcp = tcp0
    else:
        raise NotFound("world", world, WORLDS)
    rec = _Recorder(world, sub, cfg.control_hz)
    rec.add(q[None], np.zeros((1, 12)), grip[None], tcp0[None])
    keys: list[int] = []
    names: list[str] = []
    plans: list[str] = []
    status, reason = RolloutStatus.SUCCESS, ""
    imitate_from = 0
    rng = perturbation_rng(inst.seed) if perturb is not None and perturb.active else None
    miss = recovery.draw(inst.seed) if recovery is not None else None
    pending: list = []  # recovery segments, run before the script's next one

    def segments():
        for s in task.expert(inst, world):
            yield s
            while pending:
                yield pending.pop(0)

    for n_seg, seg in enumerate(segments()):
        if n_seg >= max_segments:
            status, reason = RolloutStatus.PLANNING_FAILED, f"script exceeded {max_segments} segments"
            break
        start = tcp_poses(model, q[None])[0]
        target = np.asarray(seg.target, float)
        moves = seg.path is not None or bool(np.max(np.abs(target - start)) > 1e-3)
        if not moves:
            target = start
        tcps = start[None]
        if not (moves or np.all(np.asarray(seg.gripper) == grip)):
            plans.append("gripper only")
        closing = closing_arms(seg, grip)
        grip_before, missing = grip.copy(), None
        if moves or np.all(np.asarray(seg.gripper) == grip):
            nominal = target
            if rng is not None and moves and is_free_approach(seg, grip, any(world.held_by(a) for a in ARMS)):
                target = perturb.apply(target, rng)
            hit = miss.arms & closing if miss is not None and moves else None
            if hit is not None and hit.any():
                target, missing, miss = miss.apply(target, hit), hit, None  # the first grasp only
            res = _plan_segment(planner, q, start, target, seg, world, grip)
            if not res.ok and target is not nominal:
                log.info("segment %d '%s': %s waypoint not plannable (%s), using the script's target",
                         n_seg, seg.name, "missed-grasp" if missing is not None else "perturbed", res.reason)
                target, missing = nominal, None
                res = _plan_segment(planner, q, start, target, seg, world, grip)
            if not res.ok:
                status = RolloutStatus.PLANNING_FAILED
                reason = f"segment {n_seg} '{seg.name}': {res.status.value}: {res.reason}"
                break
            tag = "" if target is nominal else " (missed grasp)" if missing is not None else " (perturbed waypoint)"
            plans.append((res.reason or "planned") + tag)
            n = len(res.q)
            tcps = tcp_poses(model, res.q[1:])
            rec.add(res.q[1:], res.qd[1:], np.repeat(grip[None], n - 1, 0), tcps, res.qdd[1:])
            q = res.q[-1].copy()
        new_grip = np.asarray(seg.gripper, float)
        if np.any(new_grip != grip):
            grip = new_grip
            rec_start = rec.frames
            m = (1 + dwell) * sub
            if rec.physics:  # a real gripper takes its time: wait at rest until it has opened or closed
                m = max(m, sub * math.ceil(PHYSICS_GRIPPER_S * cfg.record_hz))
            tcp_end = tcps[-1]
            rec.add(np.repeat(q[None], m, 0), np.zeros((m, 12)), np.repeat(grip[None], m, 0),
                    np.repeat(tcp_end[None], m, 0))
            if not moves and keys and keys[-1] == rec_start - 1:
                keys.pop()  # a gripper change right after a stop: the change is the keypose
            keys.append(rec_start)  # the frame where the gripper command changes
        else:
            keys.append(rec.frames - 1)  # the frame where the arms come to rest
        names.append(seg.name)
        empty = [arm for a, arm in enumerate(ARMS) if missing is not None and missing[a] and not world.held_by(arm)]
        if empty:
            log.info("segment %d '%s': grasp missed on purpose by %s, recovering", n_seg, seg.name, empty)
            pending.extend(recovery_segments(seg, start, tcps[-1], closing, grip_before))
            imitate_from = keys[-1] + 1  # the first frame after the missed grasp's gripper command
    if isinstance(world, PhysicsWorld):
        world.finish()  # what was let go comes to rest before the success is judged
    if status is RolloutStatus.SUCCESS:
        ok = task.success(world)
        if not ok:
            status, reason = RolloutStatus.TASK_FAILED, ok.reason
        else:
            reason = ok.reason
    # the last frame is always a keypose (as in the heuristic)
    if rec.frames - 1 not in keys:
        keys.append(rec.frames - 1)
    return Rollout(status, reason, inst, cfg.record_hz, np.array(rec.q), np.array(rec.qd), np.array(rec.g),
                   np.array(rec.tcp), {k: np.array(v) for k, v in rec.poses.items()}, rec.held, keys, names,
                   world.events, plans, 1e3 * (time.perf_counter() - t0), imitate_from)
