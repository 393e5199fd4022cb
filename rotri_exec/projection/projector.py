"""The sequential-QP projection of a joint trajectory onto what the dual xArm6 can execute.

Each iteration linearises at the current trajectory (:class:`TrajectoryState`), stacks

* costs: EE tracking of the targets, smoothness of the correction, closeness to the IK;
* box: joint limits and the trust region;
* inequalities: per-step velocity limits, collision rows (velocity damper) at the
  waypoints and on the segments the swept certificate (or the checker) flags;
* equalities: the closure of every bimanual hold;

solves the QP (proxsuite, built once, then updated and warm-started) and steps. It
stops when the samples are collision-free, the closure holds and the checker passes
the output at its swept resolution, or when the iteration budget is spent.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from rotri_exec.exceptions import InvalidInput, ShapeError
from rotri_exec.ik import tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.projection.assembler import QPAssembler, QPStatus
from rotri_exec.projection.closure import ClosureEquality
from rotri_exec.projection.collision_avoidance import CollisionAvoidance
from rotri_exec.projection.config import ProjectionConfig
from rotri_exec.projection.costs import CorrectionSmoothness, EETracking, IKProximity
from rotri_exec.projection.holds import (
    APPROACH_SHRINK,
    Hold,
    held_per_step,
    holds_from_schedule,
    schedule_for,
)
from rotri_exec.projection.joint_limit import JointLimitBox
from rotri_exec.projection.proximity import make_proximity
from rotri_exec.projection.result import ProjectionFailure, ProjectionResult, ProjectionStatus
from rotri_exec.projection.swept import segment_samples
from rotri_exec.projection.trajectory_state import TrajectoryState
from rotri_exec.projection.velocity_limit import VelocityLimit
from rotri_exec.spatial import rotation_angle
from rotri_exec.types import NQ, JointTrajectory, as_array

log = logging.getLogger(__name__)


def default_checker(model: DualArmModel, check_config=None):
    """The issue-3 FeasibilityChecker, or None when ``rotri_exec.checks`` is not installed."""
    try:
        from rotri_exec.checks import CheckConfig, FeasibilityChecker
    except ImportError:
        log.warning("rotri_exec.checks is not available: the projection verifies its own samples only")
        return None
    return FeasibilityChecker(model, check_config or CheckConfig())


class Projector:
    """Nearest executable trajectory to a proposal (see the module docstring).

    Args:
        model: the dual-arm model.
        config: weights, margins, budgets.
        checker: object with ``evaluate(traj, scene, proposal) -> report`` (``report.feasible``,
            ``report.check(name)``); default the issue-3 ``FeasibilityChecker``. Pass
            ``checker=False`` to verify with the projection's own samples only.
        check_config: the checks' config (swept resolution, grasp detection).
    """

    def __init__(self, model: DualArmModel, config: ProjectionConfig | None = None, checker=None,
                 check_config=None):
        self.model = model
        self.cfg = config or ProjectionConfig()
        self.check_config = check_config
        if checker is None:
            checker = default_checker(model, check_config)
        self.checker = checker or None
        self.qp = QPAssembler(self.cfg.qp_eps_abs)
        self._robot_proximity = None

    # ---- helpers --------------------------------------------------------------------
    def _targets(self, traj: JointTrajectory, proposal) -> np.ndarray:
        if proposal is not None:
            if proposal.T != len(traj):
                raise InvalidInput("proposal", f"has {proposal.T} steps but the trajectory {len(traj)}")
            return proposal.targets()
        return tcp_poses(self.model, traj.q)

    def _deviation(self, q: np.ndarray, targets: np.ndarray) -> tuple[float, float, int]:
        got = tcp_poses(self.model, q)  # [T, 2, 7]
        dp = np.linalg.norm(got[..., :3] - targets[..., :3], axis=-1)  # [T, 2]
        dr = rotation_angle(got[..., 3:], targets[..., 3:])
        t = int(np.argmax(dp.max(axis=1)))
        return float(dp.max()), float(dr.max()), t

    def _check(self, traj, scene):
        if self.checker is None:
            return None
        return self.checker.evaluate(traj, scene, None)

    @staticmethod
    def _projectable_failures(report) -> bool:
        """True when the report was made without the proposal (no reachability verdict)."""
        rc = report.check("reachability")
        return rc is None or rc.worst is None

    @staticmethod
    def _collision_steps(report) -> list[int]:
        """Steps the checker's collision check flags (values < 0, else its worst step)."""
        if report is None:
            return []
        col = report.check("collision")
        if col is None or col.passed:
            return []
        vals = getattr(col, "values", None)
        if vals is not None and len(vals):
            bad = [int(i) for i in np.flatnonzero(np.nan_to_num(np.asarray(vals, float), nan=1.0) <= 0.0)]
            if bad:
                return bad
        step = (col.where or {}).get("step")
        return [] if step is None else [int(step)]

    # ---- the projection ---------------------------------------------------------------
    def _proximity(self, scene):
        if self._robot_proximity is None:
            self._robot_proximity = make_proximity(self.model, None)
        if scene is None or not scene.objects:
            return self._robot_proximity
        return make_proximity(self.model, scene, self.check_config, robot=self._robot_proximity)

    def project(self, traj: JointTrajectory, proposal=None, scene=None, q_ik=None,
                holds: list[Hold] | None = None, report=None, budget_s: float | None = None) -> ProjectionResult:
        """Project a joint trajectory.

        Args:
            traj: the IK result [T, 12] (the warm start), with gripper and dt.
            proposal: its TCP targets are the objective (default: the input's own TCP path);
                its measured state anchors the first velocity row.
            scene: objects and what is held (for collisions and the grasp schedule).
            q_ik: [T, 12] reference of the closeness and smoothness terms (default traj.q).
            holds: explicit bimanual holds (default: from the checks' grasp schedule).
            report: the checker's report of ``traj`` when the caller has it (saves a check;
                it must come from ``checker.evaluate(traj, scene, None)`` or with the proposal).
            budget_s: wall-clock budget [s]; when it is spent between two SQP iterations the
                projection stops, infeasible (``BUDGET_EXHAUSTED``). None: iterations only.
        """
        t_start = time.perf_counter()
        deadline = None if budget_s is None else t_start + max(0.0, float(budget_s))
        cfg = self.cfg
        if not isinstance(traj, JointTrajectory):
            raise InvalidInput("traj", f"expected a JointTrajectory. Got {type(traj).__name__}")
        T = len(traj)
        q_ik = traj.q if q_ik is None else as_array(q_ik, "q_ik", (T, NQ))
        targets = self._targets(traj, proposal)
        if targets.shape != (T, 2, 7):
            raise ShapeError("targets", f"[{T}, 2, 7]", targets.shape)

        schedule = schedule_for(self.model, traj, scene, self.check_config, APPROACH_SHRINK)
        if holds is None:
            holds = holds_from_schedule(schedule)
        for h in holds:
            h.validate(T)
        closures = [ClosureEquality(h.steps, h.T_lr0) for h in holds]

        if report is None or self.checker is None:
            report = self._check(traj, scene)
        elif not self._projectable_failures(report):
            report = self._check(traj, scene)  # a report with reachability etc.: check what we fix
        if report is not None and report.feasible:
            dev, rot, where = self._deviation(traj.q, targets)
            return ProjectionResult(ProjectionStatus.UNCHANGED, traj, dev, rot, where, 0,
                                    1e3 * (time.perf_counter() - t_start), report=report)

        dt = traj.dt or (proposal.dt if proposal is not None else None)
        proximity = self._proximity(scene)
        state = TrajectoryState(self.model, proximity, cfg.trigger, held_per_step(schedule, T))
        costs = [EETracking(targets, cfg.w_position, cfg.w_rotation),
                 CorrectionSmoothness(q_ik, cfg.w_smooth), IKProximity(q_ik, cfg.w_ik)]
        boxes = [JointLimitBox(self.model.lower, self.model.upper, cfg.limit_margin, cfg.max_step)]
        names = frozenset(scene.names) if scene is not None else frozenset()
        inequalities = [CollisionAvoidance(cfg.margin, cfg.damper_gain, cfg.max_push, names, cfg.object_margin)]
        anchor = self._anchor(traj, proposal, dt)
        if dt is not None:
            inequalities.append(VelocityLimit(cfg.velocity, dt, anchor))

        q = np.array(traj.q, float)
        self.qp.new_problem()
        active_steps = np.zeros(0, int)
        forced: set[int] = set()  # segments the checker flagged: sampled densely
        qp_ms, qp_its, history = 0.0, 0, []
        failure, reason = None, None
        it = 0
        while True:
            self._linearise(state, q, forced)
            dmin = state.min_distance()
            drift = max((float(np.abs(c.errors(state)[:, :3]).max()) if len(c.steps) else 0.0)
                        for c in closures) if closures else 0.0
            history.append({"iteration": it, "min_distance": dmin, "closure_drift": drift})
            own_ok = dmin > 0.0 and drift <= cfg.closure_tol and self._limits_ok(q, dt, anchor)
            if own_ok and it == 0 and report is None:  # no checker: the own samples decide
                dev, rot, where = self._deviation(traj.q, targets)
                return ProjectionResult(ProjectionStatus.UNCHANGED, traj, dev, rot, where, 0,
                                        1e3 * (time.perf_counter() - t_start), min_distance=dmin,
                                        closure_drift=drift, history=history)
            if own_ok and it > 0:
                out = JointTrajectory(q, traj.gripper, traj.dt)
                report = self._check(out, scene)
                if report is None or report.feasible:
                    dev, rot, where = self._deviation(q, targets)
                    return ProjectionResult(ProjectionStatus.PROJECTED, out, dev, rot, where, it,
                                            1e3 * (time.perf_counter() - t_start), qp_ms, qp_its,
                                            report=report, min_distance=dmin, closure_drift=drift,
                                            history=history)
                flagged = self._collision_steps(report)
                new = {s for t in flagged for s in (t - 1, t) if 0 <= s < T - 1} - forced
                if not new:
                    failed = ", ".join(c.name for c in report.checks if not c.passed)
                    failure, reason = ProjectionFailure.CHECKER_REJECTS, f"the checker still rejects: {failed}"
                    break
                forced |= new
                continue
            if it >= cfg.max_iterations:
                break
            if deadline is not None and time.perf_counter() > deadline:
                failure = ProjectionFailure.BUDGET_EXHAUSTED
                reason = (f"the time budget ({budget_s:.2f} s) is spent after {it} SQP iterations "
                          f"(distance {1e3 * dmin:.1f} mm, closure drift {1e3 * drift:.2f} mm)")
                break
            active_steps = self._active_steps(state, closures, dt, anchor, active_steps)
            active = (active_steps[:, None] * NQ + np.arange(NQ)[None]).ravel()
            if len(active) > cfg.max_variables:
                failure = ProjectionFailure.TOO_LARGE
                reason = (f"{len(active_steps)} steps need projecting at once ({len(active)} QP variables, more "
                          f"than max_variables = {cfg.max_variables}): send shorter chunks")
                break
            state.active = np.zeros(T, bool)
            state.active[active_steps] = True
            problem = self.qp.build(state, costs, boxes, inequalities, closures, active)
            sol = self.qp.solve(problem)
            qp_ms += sol.solve_ms
            qp_its += sol.iterations
            it += 1
            if sol.status in (QPStatus.PRIMAL_INFEASIBLE, QPStatus.MAX_ITER):
                failure, reason = self._why_infeasible(state, costs, boxes, inequalities, closures, active)
                break
            step = np.zeros(T * NQ)
            step[active] = sol.x
            q = q + step.reshape(T, NQ)

        # budget spent or the QP failed: say what still fails
        dmin = state.min_distance()
        if failure is None:
            if dmin <= 0.0:
                failure = ProjectionFailure.COLLISION_REMAINS
                reason = (f"a collision remains after {it} SQP iterations (distance {1e3 * dmin:.1f} mm): "
                          "a local minimum, the fallback planner's case")
            elif closures and drift > cfg.closure_tol:
                failure = ProjectionFailure.CLOSURE_IMPOSSIBLE
                reason = f"the closure drift stays at {1e3 * drift:.2f} mm after {it} iterations"
            else:
                failure = ProjectionFailure.BUDGET_EXHAUSTED
                reason = f"the iteration budget ({cfg.max_iterations}) is spent"
        out = JointTrajectory(q, traj.gripper, traj.dt)
        dev, rot, _ = self._deviation(q, targets)
        worst = self._worst_step(state)
        log.info("projection infeasible: %s", reason)
        return ProjectionResult(ProjectionStatus.INFEASIBLE, out, dev, rot, worst, it,
                                1e3 * (time.perf_counter() - t_start), qp_ms, qp_its, reason, failure,
                                report=report, min_distance=dmin, closure_drift=drift, history=history)

    def _linearise(self, state: TrajectoryState, q: np.ndarray, forced: set[int]) -> None:
        state.active = None
        state.update(q)
        d_way = state.waypoint_distances()
        motion = state.proximity.segment_motion(q) if hasattr(state.proximity, "segment_motion") else None
        extra = segment_samples(q, d_way, self.cfg.swept_resolution, threshold=0.0, motion=motion)
        have = {t for t, _ in extra}
        for t in sorted(forced - have):
            n = int(np.clip(np.ceil(np.abs(q[t + 1] - q[t]).sum() / self.cfg.swept_resolution), 2, 200))
            extra.extend((t, k / n) for k in range(1, n))
        state.add_samples(extra)

    def _anchor(self, traj: JointTrajectory, proposal, dt) -> np.ndarray | None:
        """The measured state as the fixed predecessor of step 0, when asked for and when
        the input already meets the velocity limit from it (the checker does not judge
        that step: the projection keeps it feasible, it does not make it a new failure)."""
        if not (self.cfg.anchor_start and proposal is not None and dt is not None):
            return None
        q_state = np.asarray(proposal.state.q, float)
        if np.any(np.abs(traj.q[0] - q_state) > self.cfg.velocity * dt + 1e-9):
            log.info("step 0 is farther from the measured state than the velocity limit allows: not anchored")
            return None
        return q_state

    def _limits_ok(self, q: np.ndarray, dt, anchor) -> bool:
        m = self.model
        if np.any(q < m.lower - 1e-9) or np.any(q > m.upper + 1e-9):
            return False
        if dt is None:
            return True
        steps = np.abs(np.diff(q, axis=0))
        if anchor is not None:
            steps = np.vstack([np.abs(q[0] - anchor)[None], steps])
        return bool(np.all(steps <= self.cfg.velocity * dt + 1e-7))

    @staticmethod
    def _worst_step(state: TrajectoryState) -> int | None:
        best, where = np.inf, None
        for s in state.samples:
            if len(s.distance) and s.distance.min() < best:
                best, where = float(s.distance.min()), s.t0
        return where

    def _active_steps(self, state: TrajectoryState, closures, dt, anchor, previous: np.ndarray) -> np.ndarray:
        """Steps that are QP variables: those with a row to satisfy, widened by the window."""
        T = state.T
        if self.cfg.window is None:
            return np.arange(T)
        need = np.zeros(T, bool)
        need[list(previous)] = True
        for s in state.samples:  # pairs inside the margin (rows elsewhere are satisfied and stay)
            if len(s.distance) and s.distance.min() < self.cfg.margin:
                need[s.t0] = need[s.t1] = True
        for c in closures:
            need[c.steps] = True
        q, m = state.q, self.model
        need |= np.any((q < m.lower + self.cfg.limit_margin) | (q > m.upper - self.cfg.limit_margin), axis=1)
        if dt is not None and T > 1:
            fast = np.any(np.abs(np.diff(q, axis=0)) > 0.9 * self.cfg.velocity * dt, axis=1)
            need[:-1] |= fast
            need[1:] |= fast
            if anchor is not None:
                need[0] |= bool(np.any(np.abs(q[0] - anchor) > 0.9 * self.cfg.velocity * dt))
        w = self.cfg.window
        idx = np.flatnonzero(need)
        wide = np.zeros(T, bool)
        for i in idx:
            wide[max(0, i - w):i + w + 1] = True
        return np.flatnonzero(wide)

    def _why_infeasible(self, state, costs, boxes, inequalities, closures, active=None):
        """Name the constraint family that makes the QP infeasible (probe QPs without it)."""
        probe = QPAssembler(self.cfg.qp_eps_abs)
        solvable = (QPStatus.SOLVED, QPStatus.OTHER)
        if closures:
            p = self.qp.build(state, costs, boxes, inequalities, [], active)
            if probe.solve(p).status in solvable:
                return (ProjectionFailure.CLOSURE_IMPOSSIBLE,
                        ("the closure of the bimanual hold cannot be kept within the joint limits, "
                         "velocity limits and collision constraints"))
        if state.min_distance() < self.cfg.margin:
            others = [c for c in inequalities if c is not inequalities[0]]  # [0]: the collision rows
            p = self.qp.build(state, costs, boxes, others, closures, active)
            if probe.solve(p).status in solvable:
                return (ProjectionFailure.COLLISION_REMAINS,
                        (f"the collision (distance {1e3 * state.min_distance():.1f} mm) cannot be removed by "
                         "a local correction within the trust region: the fallback planner's case"))
        return (ProjectionFailure.QP_INFEASIBLE,
                "the linearised constraints (joint limits, velocity limits, collision rows) have no solution")
