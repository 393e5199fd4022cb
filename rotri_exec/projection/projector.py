"""The sequential-QP projection of a joint trajectory onto what the dual xArm6 can execute.

Each iteration linearises at the current trajectory (:class:`TrajectoryState`), stacks

* costs: EE tracking of the targets, smoothness of the correction, closeness to the IK;
* box: joint limits and the trust region;
* inequalities: per-step velocity limits, collision rows (velocity damper) at the
  waypoints and on the segments the swept certificate (or the checker) flags;
* equalities: the closure of every bimanual hold;

solves the QP (proxsuite, built once, then updated and warm-started) and steps. It
stops when the samples are collision-free, the closure holds and the checker passes
the output at its swept resolution, or when the iteration budget is spent (infeasible,
``ITERATIONS_SPENT`` unless a collision or the closure is what remains), or when its
deadline passes (checked between chunks of collision samples, SQP iterations, slices of
proxsuite iterations and inside the checker): then it is infeasible, ``BUDGET_EXHAUSTED``.

Only the steps near a violation are QP variables (``window``), and the QP is assembled
over their columns alone, so memory follows the stretch being fixed; a stretch wider
than ``max_variables`` allows is refused (``TOO_LARGE``) before anything is linearised.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from rotri_exec.budget import NEVER, Deadline
from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.exceptions import BudgetExceeded, InvalidInput, ShapeError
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
from rotri_exec.projection.kernel_proximity import KernelProximity
from rotri_exec.projection.proximity import make_proximity
from rotri_exec.projection.result import ProjectionFailure, ProjectionResult, ProjectionStatus
from rotri_exec.projection.swept import segment_samples
from rotri_exec.projection.trajectory_state import TrajectoryState
from rotri_exec.projection.velocity_limit import INNER, VelocityLimit
from rotri_exec.spatial import rotation_angle
from rotri_exec.types import NQ, JointTrajectory, as_array

log = logging.getLogger(__name__)


def default_checker(model: DualArmModel, check_config=None) -> FeasibilityChecker:
    """The FeasibilityChecker of ``check_config`` (default :class:`CheckConfig`)."""
    return FeasibilityChecker(model, check_config or CheckConfig())


MAX_REDERIVE = 2  # how often one projection takes up the holds its own path makes


def _hold_runs(holds) -> list[tuple[int, int, str | None]]:
    return [(h.first, h.last, h.object) for h in holds]


class Projector:
    """Nearest executable trajectory to a proposal (see the module docstring).

    Args:
        model: the dual-arm model.
        config: weights, margins, budgets.
        checker: object with ``evaluate(traj, scene, proposal) -> report`` (``report.feasible``,
            ``report.check(name)``); default the ``FeasibilityChecker``. Pass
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
        self._iterations = 0  # SQP iterations of the running projection (for a deadline's reason)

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

    def _check(self, traj, scene, deadline=NEVER):
        if self.checker is None:
            return None
        if deadline.bounded:
            return self.checker.evaluate(traj, scene, None, deadline=deadline)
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
        world = self.checker.world(scene) if hasattr(self.checker, "world") else None
        if world is not None and world.fast:
            # the checker's own collision world (its pairs, groups and allowed touches) through
            # the compiled kernel: one pass over all samples instead of a Coal call per pair
            return KernelProximity(self._robot_proximity, world)
        if scene is None or not scene.objects:
            return self._robot_proximity
        return make_proximity(self.model, scene, self.check_config, robot=self._robot_proximity)

    def project(self, traj: JointTrajectory, proposal=None, scene=None, q_ik=None,
                holds: list[Hold] | None = None, report=None, budget_s: float | None = None,
                deadline: Deadline | None = None) -> ProjectionResult:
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
            budget_s: wall-clock budget [s] from now (used when no ``deadline`` is given).
            deadline: a :class:`~rotri_exec.budget.Deadline`; when it passes the projection
                stops, infeasible (``BUDGET_EXHAUSTED``, its reason names the seconds). None and
                no ``budget_s``: iterations only.
        """
        t_start = time.perf_counter()
        if deadline is None:
            deadline = NEVER if budget_s is None else Deadline(max(0.0, float(budget_s)), t_start)
        try:
            return self._project(traj, proposal, scene, q_ik, holds, report, deadline, t_start)
        except BudgetExceeded as exc:
            it = self._iterations
            log.info("projection stopped by its deadline: %s", exc)
            return ProjectionResult(ProjectionStatus.INFEASIBLE, traj, 0.0, 0.0, None, it,
                                    1e3 * (time.perf_counter() - t_start), reason=(
                                        f"the time budget ({exc.budget_s:.2f} s) is spent after {it} SQP iterations "
                                        f"({exc.elapsed_s:.2f} s)"), failure=ProjectionFailure.BUDGET_EXHAUSTED)

    def _project(self, traj, proposal, scene, q_ik, holds, report, deadline: Deadline, t_start: float):
        self._iterations = 0
        cfg = self.cfg
        if not isinstance(traj, JointTrajectory):
            raise InvalidInput("traj", f"expected a JointTrajectory. Got {type(traj).__name__}")
        T = len(traj)
        q_ik = traj.q if q_ik is None else as_array(q_ik, "q_ik", (T, NQ))
        targets = self._targets(traj, proposal)
        if targets.shape != (T, 2, 7):
            raise ShapeError("targets", f"[{T}, 2, 7]", targets.shape)

        schedule = schedule_for(self.model, traj, scene, self.check_config, APPROACH_SHRINK)
        derive = holds is None  # the holds follow the path: a projected path may make or end one
        if holds is None:
            holds = holds_from_schedule(schedule)
        for h in holds:
            h.validate(T)
        closures = [ClosureEquality(h.steps, h.T_lr0) for h in holds]

        if report is None or self.checker is None:
            report = self._check(traj, scene, deadline)
        elif not self._projectable_failures(report):
            report = self._check(traj, scene, deadline)  # a report with reachability etc.: check what we fix
        if report is not None and report.feasible:
            dev, rot, where = self._deviation(traj.q, targets)
            return ProjectionResult(ProjectionStatus.UNCHANGED, traj, dev, rot, where, 0,
                                    1e3 * (time.perf_counter() - t_start), report=report)

        dt = traj.dt or (proposal.dt if proposal is not None else None)
        anchor = self._anchor(traj, proposal, dt)
        if report is not None and cfg.window is not None:
            # the steps that need fixing whatever the collisions (holds, limits, speed): too many
            # for one QP is known before any linearisation
            pre = self._widen(self._needed(np.asarray(traj.q, float), closures, dt, anchor))
            if NQ * len(pre) > cfg.max_variables:
                return self._too_large(traj, targets, pre, t_start, report)
        proximity = self._proximity(scene)
        state = TrajectoryState(self.model, proximity, cfg.trigger, held_per_step(schedule, T), deadline=deadline)
        costs = [EETracking(targets, cfg.w_position, cfg.w_rotation),
                 CorrectionSmoothness(q_ik, cfg.w_smooth), IKProximity(q_ik, cfg.w_ik)]
        boxes = [JointLimitBox(self.model.lower, self.model.upper, cfg.limit_clearance, cfg.max_step)]
        names = frozenset(scene.names) if scene is not None else frozenset()
        inequalities = [CollisionAvoidance(cfg.clearance, cfg.damper_gain, cfg.max_push, names, cfg.object_clearance)]
        if dt is not None:
            inequalities.append(VelocityLimit(cfg.velocity, dt, anchor))

        q = np.array(traj.q, float)
        self.qp.new_problem()
        active_steps = np.zeros(0, int)
        forced: set[int] = set()  # segments the checker flagged: sampled densely
        qp_ms, qp_its, history = 0.0, 0, []
        failure, reason = None, None
        it = 0
        rederived = 0
        while True:
            deadline.check("projection")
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
                report = self._check(out, scene, deadline)
                if report is None or report.feasible:
                    dev, rot, where = self._deviation(q, targets)
                    return ProjectionResult(ProjectionStatus.PROJECTED, out, dev, rot, where, it,
                                            1e3 * (time.perf_counter() - t_start), qp_ms, qp_its,
                                            report=report, min_distance=dmin, closure_drift=drift,
                                            history=history)
                if derive and rederived < MAX_REDERIVE:
                    # the projected path holds differently (hands that now press an object between
                    # them squeeze it): constrain the holds it makes, from where they begin
                    again = schedule_for(self.model, out, scene, self.check_config, APPROACH_SHRINK)
                    renewed = holds_from_schedule(again)
                    if _hold_runs(renewed) != _hold_runs(holds):
                        rederived += 1
                        log.debug("projection: the projected path's holds differ %s -> %s: again with them",
                                  _hold_runs(holds), _hold_runs(renewed))
                        schedule, holds = again, renewed
                        closures = [ClosureEquality(h.steps, h.T_lr0) for h in holds]
                        state = TrajectoryState(self.model, proximity, cfg.trigger, held_per_step(schedule, T),
                                                deadline=deadline)
                        self.qp.new_problem()
                        active_steps = np.zeros(0, int)
                        continue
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
            if deadline.expired():
                failure = ProjectionFailure.BUDGET_EXHAUSTED
                reason = (f"the time budget ({deadline.budget_s:.2f} s) is spent after {it} SQP iterations "
                          f"({deadline.elapsed():.2f} s; distance {1e3 * dmin:.1f} mm, closure drift "
                          f"{1e3 * drift:.2f} mm)")
                break
            active_steps = self._active_steps(state, closures, dt, anchor, active_steps)
            active = (active_steps[:, None] * NQ + np.arange(NQ)[None]).ravel()
            if len(active) > cfg.max_variables:
                failure, reason = ProjectionFailure.TOO_LARGE, self._too_large_reason(len(active_steps))
                break
            state.active = np.zeros(T, bool)
            state.active[active_steps] = True
            if dt is not None:
                why = self._velocity_out_of_reach(q, dt, anchor, state.active)
                if why is not None:  # the QP would be infeasible: said without solving it
                    failure, reason = ProjectionFailure.QP_INFEASIBLE, why
                    break
            problem = self.qp.build(state, costs, boxes, inequalities, closures, active)
            sol = self.qp.solve(problem, deadline)
            qp_ms += sol.solve_ms
            qp_its += sol.iterations
            it += 1
            self._iterations = it
            if sol.status in (QPStatus.PRIMAL_INFEASIBLE, QPStatus.MAX_ITER):
                failure, reason = self._why_infeasible(state, costs, boxes, inequalities, closures, active, deadline)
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
                failure = ProjectionFailure.ITERATIONS_SPENT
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
        need = self._needed(state.q, closures, dt, anchor)
        need[list(previous)] = True
        for s in state.samples:  # pairs inside the margin (rows elsewhere are satisfied and stay)
            if len(s.distance) and s.distance.min() < self.cfg.clearance:
                need[s.t0] = need[s.t1] = True
        return self._widen(need)

    def _needed(self, q: np.ndarray, closures, dt, anchor) -> np.ndarray:
        """[T] bool: steps with a row to satisfy whatever the collisions (a hold's closure, a
        joint near its limit, a step near the speed limit)."""
        T, m = len(q), self.model
        need = np.zeros(T, bool)
        for c in closures:
            need[c.steps] = True
        need |= np.any((q < m.lower + self.cfg.limit_clearance) | (q > m.upper - self.cfg.limit_clearance), axis=1)
        if dt is not None and T > 1:
            fast = np.any(np.abs(np.diff(q, axis=0)) > 0.9 * self.cfg.velocity * dt, axis=1)
            need[:-1] |= fast
            need[1:] |= fast
            if anchor is not None:
                need[0] |= bool(np.any(np.abs(q[0] - anchor) > 0.9 * self.cfg.velocity * dt))
        return need

    def _widen(self, need: np.ndarray) -> np.ndarray:
        """Indices of the steps within ``window`` steps of a needed one."""
        w, T = self.cfg.window, len(need)
        if w is None:
            return np.arange(T)
        wide = np.zeros(T, bool)
        for i in np.flatnonzero(need):
            wide[max(0, i - w):i + w + 1] = True
        return np.flatnonzero(wide)

    def _velocity_out_of_reach(self, q: np.ndarray, dt: float, anchor, active: np.ndarray) -> str | None:
        """Why the velocity rows cannot be met within one trust region, or None.

        The rows ask ``|q[b] + d[b] - q[a] - d[a]| <= (b - a) v dt`` of every pair of steps
        a < b (chaining the per-step rows), and each step moves by at most ``max_step`` (0:
        a fixed step, the measured state): a pair farther apart than that makes the QP
        infeasible. A necessary condition of the rows and the box alone, found in one pass
        per joint (prefix minima).
        """
        lim = self.cfg.velocity * dt * (1.0 - INNER)
        r = self.cfg.max_step * active.astype(float)
        Q = q
        if anchor is not None:
            Q, r = np.vstack([anchor[None], q]), np.concatenate([[0.0], r])
        ramp = (np.arange(len(Q)) * lim)[:, None]
        row = (r[:-1] > 0) | (r[1:] > 0)  # the QP has the row Q[k] -> Q[k+1] (not between two fixed steps)
        worst, where = 0.0, None
        # chains of consecutive rows: the pairs within one chain
        cuts = np.flatnonzero(~row)
        for s, e in zip(np.concatenate([[0], cuts + 1]), np.concatenate([cuts, [len(row)]])):
            if e <= s:
                continue
            for sign in (1.0, -1.0):
                y = sign * Q[s:e + 1] - ramp[s:e + 1]
                rr = r[s:e + 1, None]
                pref = np.minimum.accumulate(y + rr, axis=0)
                gap = (y - rr)[1:] - pref[:-1]  # > 0: out of reach
                k = np.unravel_index(int(np.argmax(gap)), gap.shape)
                if gap[k] > max(worst, 1e-9):
                    worst, where = float(gap[k]), (int(s + k[0]), int(k[1]))
        if where is None:
            return None
        t = where[0] + (0 if anchor is not None else 1)
        joint = self.model.description.joint_names[where[1]]
        return (f"the velocity limit ({self.cfg.velocity:.3g} rad/s at dt {dt:.3g} s) cannot be met within the "
                f"trust region ({self.cfg.max_step} rad per SQP step): {joint} up to step {t} would have to "
                f"move {worst:.3g} rad farther")

    def _too_large_reason(self, steps: int) -> str:
        return (f"{steps} steps need projecting at once ({NQ * steps} QP variables, more "
                f"than max_variables = {self.cfg.max_variables}): send shorter chunks")

    def _too_large(self, traj, targets, steps: np.ndarray, t_start: float, report) -> ProjectionResult:
        dev, rot, _ = self._deviation(traj.q, targets)
        reason = self._too_large_reason(len(steps))
        log.info("projection infeasible: %s", reason)
        return ProjectionResult(ProjectionStatus.INFEASIBLE, traj, dev, rot, int(steps[0]), 0,
                                1e3 * (time.perf_counter() - t_start), reason=reason,
                                failure=ProjectionFailure.TOO_LARGE, report=report)

    def _why_infeasible(self, state, costs, boxes, inequalities, closures, active=None, deadline=NEVER):
        """Name the constraint family that makes the QP infeasible (probe QPs without it)."""
        probe = QPAssembler(self.cfg.qp_eps_abs)
        solvable = (QPStatus.SOLVED, QPStatus.OTHER)
        if closures:
            p = self.qp.build(state, costs, boxes, inequalities, [], active)
            if probe.solve(p, deadline).status in solvable:
                return (ProjectionFailure.CLOSURE_IMPOSSIBLE,
                        ("the closure of the bimanual hold cannot be kept within the joint limits, "
                         "velocity limits and collision constraints"))
        if state.min_distance() < self.cfg.clearance:
            others = [c for c in inequalities if c is not inequalities[0]]  # [0]: the collision rows
            p = self.qp.build(state, costs, boxes, others, closures, active)
            if probe.solve(p, deadline).status in solvable:
                return (ProjectionFailure.COLLISION_REMAINS,
                        (f"the collision (distance {1e3 * state.min_distance():.1f} mm) cannot be removed by "
                         "a local correction within the trust region: the fallback planner's case"))
        return (ProjectionFailure.QP_INFEASIBLE,
                "the linearised constraints (joint limits, velocity limits, collision rows) have no solution")
