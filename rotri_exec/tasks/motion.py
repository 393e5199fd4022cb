"""Motion planning of one script segment: TCP path -> IK -> timing -> checks.

The experts' motions go through one function, :meth:`SegmentPlanner.plan`, so that the
chain can be switched to the project's executor (``rotri_exec.pipeline.Executor``) when
it exists. Until then the chain is: trajectory IK (``rotri_exec.ik.TrajectoryIK``) on
the Cartesian path, TOPPRA time-optimal parameterisation (seidel solver,
``ParametrizeConstAccel``) under scaled joint velocity / acceleration limits, the
duration rounded up to a whole number of recording periods (so that every segment ends
on a recorded frame, at rest), and checks at every controller sample: joint limits,
self / inter-arm / table distances and distances to the task's bodies (the segment's
``allow`` list excepted; a held body against the other arm only), both from the one
:class:`~rotri_exec.geometry.world.CollisionWorld` (its compiled kernel), and deviation from
the Cartesian path.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from dataclasses import dataclass

import numpy as np
import toppra as ta
import toppra.algorithm as ta_algo
import toppra.constraint as ta_constraint

from robots import xarm6_description as xd
from rotri_exec.exceptions import ConfigError
from rotri_exec.geometry.sets import GROUP_ID
from rotri_exec.geometry.world import CollisionWorld
from rotri_exec.ik import IKStatus, TrajectoryIK, tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.spatial import (
    canonicalize_quat,
    pose_mul,
    pose_to_matrix,
    quat_conj,
    quat_exp,
    quat_log,
    quat_mul,
)
from rotri_exec.state import RobotState
from rotri_exec.types import ARMS, Scene, SceneObject
from rotri_exec.validation import require

log = logging.getLogger(__name__)


class MotionStatus(enum.Enum):
    OK = "ok"
    IK_UNREACHABLE = "ik_unreachable"
    IK_DISCONTINUOUS = "ik_discontinuous"
    TIMING_FAILED = "timing_failed"
    JOINT_LIMITS = "joint_limits"
    ROBOT_COLLISION = "robot_collision"  # self, inter-arm or table
    OBJECT_COLLISION = "object_collision"
    PATH_DEVIATION = "path_deviation"
    EXECUTOR_INFEASIBLE = "executor_infeasible"  # the project's executor found no plan


@dataclass(frozen=True)
class MotionConfig:
    """Limits and margins of the experts' motions.

    Attributes:
        velocity: joint speed limit [rad/s] (vendor planning value 2.14).
        acceleration: joint acceleration limit [rad/s^2] (vendor planning value 10).
        control_hz: controller rate of the timed trajectory [Hz].
        record_hz: recording rate; segment durations are whole recording periods [Hz].
        waypoint_spacing: Cartesian distance between IK waypoints [m].
        robot_margin: minimum self / inter-arm / table distance [m].
        object_margin: minimum distance to bodies not in the segment's allow list [m].
        max_path_deviation: largest TCP distance from the Cartesian path [m].
        gridpoints: TOPPRA grid size.
    """

    velocity: float = 1.2
    acceleration: float = 5.0
    control_hz: float = 100.0
    record_hz: float = 20.0
    waypoint_spacing: float = 0.01
    robot_margin: float = 0.005
    object_margin: float = 0.003
    max_path_deviation: float = 0.003
    gridpoints: int = 200

    def __post_init__(self):
        require(self, positive=("velocity", "acceleration", "control_hz", "record_hz", "waypoint_spacing",
                                "max_path_deviation"))
        if self.velocity > xd.SDK_MAX_VELOCITY or self.acceleration > xd.SDK_MAX_ACCELERATION:
            raise ConfigError(f"`velocity` / `acceleration` exceed the SDK caps {xd.SDK_MAX_VELOCITY} rad/s, "
                              f"{xd.SDK_MAX_ACCELERATION} rad/s^2. Got {self.velocity}, {self.acceleration}")
        ratio = self.control_hz / self.record_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(f"`control_hz` must be a multiple of `record_hz`. Got {self.control_hz}, {self.record_hz}")


@dataclass
class MotionResult:
    status: MotionStatus
    reason: str
    q: np.ndarray  # [N, 12] at control_hz, q[0] = start
    qd: np.ndarray  # [N, 12]
    qdd: np.ndarray  # [N, 12]
    min_robot_distance: float = math.inf  # [m]; inf: never below the robot margin
    min_object_distance: float = math.inf  # [m]; inf: no body near the robot
    time_ms: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status is MotionStatus.OK


def interpolate_path(start: np.ndarray, target: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Straight line + slerp from start [2, 7] to target [2, 7] at s [N] -> [N, 2, 7]."""
    p = start[None, :, :3] + s[:, None, None] * (target[None, :, :3] - start[None, :, :3])
    q0 = start[:, 3:]
    dq = canonicalize_quat(quat_mul(target[:, 3:], quat_conj(q0)))
    w = quat_log(dq)  # [2, 3]
    q = quat_mul(quat_exp(s[:, None, None] * w[None]), q0[None])
    return np.concatenate([p, q], axis=-1)


def _point_polyline_distance(x: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance of points x [M, 3] to the polyline poly [N, 3] -> [M]."""
    if len(poly) == 1:
        return np.linalg.norm(x - poly[0], axis=-1)
    a, b = poly[:-1], poly[1:]
    ab = b - a
    L2 = np.maximum(np.sum(ab * ab, -1), 1e-18)
    t = np.clip(np.einsum("mnk,nk->mn", x[:, None] - a[None], ab) / L2, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(x[:, None] - closest, axis=-1), axis=1)




_ROBOT_GROUPS = np.array([GROUP_ID[g] for g in ("self_left", "self_right", "inter_arm", "table")])
_OBJECT_GROUPS = np.array([GROUP_ID["object"], GROUP_ID["held"]])
_NEAR = 0.02  # [m] an object distance at or beyond this is reported as inf: no body near the robot


class SegmentPlanner:
    """Plans the experts' segments (IK + TOPPRA + checks) on the dual xArm6."""

    def __init__(self, model: DualArmModel, config: MotionConfig | None = None):
        config = config or MotionConfig()
        self.model = model
        self.cfg = config
        self.ik = TrajectoryIK(model)
        self.state = RobotState(model)
        self._robot_world = CollisionWorld(model)  # the robot and the table: segments without bodies
        ta.setup_logging("WARNING") if hasattr(ta, "setup_logging") else None
        logging.getLogger("toppra").setLevel(logging.WARNING)

    def waypoints(self, start: np.ndarray, target: np.ndarray, path=None) -> np.ndarray:
        """[N, 2, 7] TCP path of a segment (N from the longer arm's distance)."""
        dist = float(np.max(np.linalg.norm(target[:, :3] - start[:, :3], axis=-1)))
        if path is not None:
            probe = path(np.linspace(0.0, 1.0, 21))
            dist = float(np.max(np.sum(np.linalg.norm(np.diff(probe[..., :3], axis=0), axis=-1), axis=0)))
        n = max(6, math.ceil(dist / self.cfg.waypoint_spacing) + 1)
        s = np.linspace(0.0, 1.0, n)
        return path(s) if path is not None else interpolate_path(start, target, s)

    def plan(self, q0: np.ndarray, targets: np.ndarray, world=None, allow: tuple[str, ...] = (),
             gripper=(1.0, 1.0)) -> MotionResult:
        """Plan a rest-to-rest motion from q0 [12] along TCP targets [N, 2, 7] (targets[0] = start)."""
        t0 = time.perf_counter()
        empty = np.zeros((0, 12))

        def fail(status, reason):
            log.info("segment rejected: %s (%s)", status.value, reason)
            return MotionResult(status, reason, empty, empty, empty, time_ms=1e3 * (time.perf_counter() - t0))

        ik = self.ik.solve(targets, q0)
        if np.any(ik.status == IKStatus.UNREACHABLE):
            w, a = ik.unreachable[0]
            return fail(MotionStatus.IK_UNREACHABLE, f"waypoint {w} of the {('left', 'right')[a]} arm is unreachable")
        if np.any(ik.status == IKStatus.DISCONTINUOUS):
            return fail(MotionStatus.IK_DISCONTINUOUS, "IK changed branch along the path")
        qw = ik.q.copy()
        qw[0] = q0
        jumps = np.max(np.abs(np.diff(qw, axis=0)), axis=1)
        if np.any(jumps > 0.25):
            return fail(MotionStatus.IK_DISCONTINUOUS, f"joint step of {jumps.max():.2f} rad between waypoints")
        timed = self._time(qw)
        if timed is None:
            return fail(MotionStatus.TIMING_FAILED, "TOPPRA found no parameterisation")
        q, qd, qdd = timed
        if not np.all(self.model.within_limits(q)):
            return fail(MotionStatus.JOINT_LIMITS, "a sample leaves the joint limits")
        dev = self._path_deviation(q, targets)
        if dev > self.cfg.max_path_deviation:
            return fail(MotionStatus.PATH_DEVIATION, f"TCP leaves the Cartesian path by {1e3 * dev:.1f} mm")
        dmin_robot, dmin_obj, where = self._distances(q, world, allow)
        if dmin_robot < self.cfg.robot_margin:
            return fail(MotionStatus.ROBOT_COLLISION, f"robot distance {1e3 * dmin_robot:.1f} mm ({where[0]})")
        if dmin_obj < self.cfg.object_margin:
            return fail(MotionStatus.OBJECT_COLLISION, f"object distance {1e3 * dmin_obj:.1f} mm ({where[1]})")
        return MotionResult(MotionStatus.OK, "", q, qd, qdd, dmin_robot, dmin_obj,
                            1e3 * (time.perf_counter() - t0))

    def _time(self, qw: np.ndarray):
        cfg = self.cfg
        seg = np.linalg.norm(np.diff(qw, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        if s[-1] < 1e-9:  # no motion: one recording period at rest
            n = round(cfg.control_hz / cfg.record_hz) + 1
            z = np.zeros((n, 12))
            return np.repeat(qw[:1], n, 0), z, z.copy()
        s = s / s[-1]
        path = ta.SplineInterpolator(s, qw)  # not-a-knot: nonzero path slope at the ends
        vl = np.full(12, cfg.velocity)
        al = np.full(12, cfg.acceleration)
        cons = [ta_constraint.JointVelocityConstraint(np.stack([-vl, vl], 1)),
                ta_constraint.JointAccelerationConstraint(
                    np.stack([-al, al], 1), discretization_scheme=ta_constraint.DiscretizationType.Interpolation)]
        inst = ta_algo.TOPPRA(cons, path, gridpoints=np.linspace(0.0, 1.0, cfg.gridpoints + 1),
                              solver_wrapper="seidel", parametrizer="ParametrizeConstAccel")
        jnt = inst.compute_trajectory(0.0, 0.0)
        if jnt is None:
            return None
        T = float(jnt.duration)
        period = 1.0 / cfg.record_hz
        n_rec = max(2, math.ceil(T / period - 1e-9))
        Tp = n_rec * period
        n = round(Tp * cfg.control_hz) + 1
        tau = np.linspace(0.0, Tp, n)
        k = T / Tp  # slow down uniformly so that the motion lasts whole recording periods
        t = np.clip(tau * k, 0.0, T)
        q = np.asarray(jnt(t))
        qd = np.asarray(jnt(t, 1)) * k
        qdd = np.asarray(jnt(t, 2)) * k * k
        q[0], q[-1] = qw[0], qw[-1]
        qd[0] = qd[-1] = 0.0
        return q, qd, qdd

    def _path_deviation(self, q: np.ndarray, targets: np.ndarray) -> float:
        tcp = tcp_poses(self.model, q)
        return max(float(_point_polyline_distance(tcp[:, a, :3], targets[:, a, :3]).max()) for a in range(2))

    def _segment_world(self, world, allow, only=None):
        """The collision world of a segment: (CollisionWorld, its layout, part -> body).

        Every part of the task's bodies is a scene object, less the ``allow`` list (and what rides
        on an allowed body) and, with ``only``, the bodies not in it. A held body and what rides on
        it move with the first holder's TCP (one part held, the others carried on it) and are
        checked against the other arm only; a body that both arms hold is not checked.
        """
        skip = set(allow)
        skip |= {r for r, (sup, _) in world.riders.items() if sup in skip}
        objs, part_body = [], {}
        moving: dict = {a: [] for a in ARMS}  # arm -> [(part, T_tcp_part [4, 4])] moving with its TCP
        for name, b in world.bodies.items():
            if name in skip or (only is not None and name not in only):
                continue
            holder_body, rel = (name, None) if world.holders(name) else world.riders.get(name, (None, None))
            holders = world.holders(holder_body) if holder_body else ()
            if set(holders) >= set(ARMS):
                continue
            for part, P in zip(b.parts, b.part_poses()):
                objs.append(SceneObject(part.name, part.shape, P))
                part_body[part.name] = name
                if holders:
                    T_body_part = part.offset if rel is None else pose_mul(rel, part.offset)
                    moving[holders[0]].append((part.name, pose_to_matrix(pose_mul(world.grasp[holders[0]][1],
                                                                                    T_body_part))))
        if not objs:
            return None
        held, carried, arm_of_part = {a: None for a in ARMS}, {}, {}
        for arm, parts in moving.items():
            for k, (part, T) in enumerate(parts):
                arm_of_part[part] = arm
                if k == 0:
                    held[arm] = (part, T)
                else:
                    carried[part] = (parts[0][0], np.linalg.inv(parts[0][1]) @ T)
        cw = CollisionWorld(self.model, Scene(tuple(objs)))
        lay = cw.layout(held, None, carried or None)
        g = cw.geometry
        # a moving part is checked against the other arm only
        part_arm = np.array([arm_of_part.get(n, "") for n in g.names])
        robot_arm = np.array([a or "" for a in g.arm])
        a, b = lay.pairs[:, 0], lay.pairs[:, 1]
        own = ((part_arm[a] != "") & (part_arm[a] == robot_arm[b])) | ((part_arm[b] != "") & (part_arm[b] == robot_arm[a]))
        return cw, lay.only(np.isin(lay.group, np.concatenate([_ROBOT_GROUPS, _OBJECT_GROUPS])) & ~own), part_body

    def _distances(self, q: np.ndarray, world, allow, only=None, robot: bool = True):
        """(min robot distance, min object distance, where) over the samples q [N, 12].

        Both from the segment's collision world (:meth:`_segment_world`), exact per-group minima
        of its compiled kernel. The robot distance is reported below ``robot_margin`` (else +inf,
        meaning ">= margin"), the object distance below 2 cm (else +inf: no body near).
        """
        found = self._segment_world(world, allow, only) if world is not None else None
        if found is None:
            if not robot:
                return math.inf, math.inf, ["", ""]
            cw, lay, part_body = self._robot_world, self._robot_world.layout(), {}
        else:
            cw, lay, part_body = found
        if not robot:
            lay = lay.only(np.isin(lay.group, _OBJECT_GROUPS))
        dmin_r, dmin_o, where = math.inf, math.inf, ["", ""]
        if not len(lay.pairs):
            return dmin_r, dmin_o, where
        dmin, arg = cw.group_minima(np.asarray(q, float), lay)
        names = cw.geometry.names
        for cols, k in ((_ROBOT_GROUPS, 0), (_OBJECT_GROUPS, 1)):
            d = dmin[:, cols]
            n, c = np.unravel_index(int(np.argmin(d)), d.shape)
            best = float(d[n, c])
            if best >= (self.cfg.robot_margin if k == 0 else _NEAR):
                continue
            ia, ib = (names[int(i)] for i in lay.pairs[arg[n, cols[c]]])
            if k == 0:
                dmin_r, where[0] = best, f"{ia}/{ib}"
            else:
                dmin_o, where[1] = best, f"{ia}/{part_body.get(ib, ib)}"
        return dmin_r, dmin_o, where
