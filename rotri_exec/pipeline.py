"""The executor: the only module that knows the stage order.

``Executor.plan(proposal, state, scene) -> Plan`` runs

    1. ik          TCP targets -> joint path q[T, 12] (warm-started, continuous)
    2. checks      limits, reachability, swept collisions, RoTri -> report_before
    3. projection  SQP (proxsuite) -> nearest feasible joint path
    4. planning    OMPL fallback where the projection cannot remove a collision
    5. timing      TOPPRA -> timed trajectory at the controller rate
    6. final check the sampled trajectory at the controller rate -> report_after

A stage that fails returns its typed status; the plan's ``reason_code`` comes from the one
table of :mod:`rotri_exec.reasons`, never from a message's words. The replan splice is
:func:`rotri_exec.planning.splice.splice`, a handover's deferral :mod:`rotri_exec.grasping.handover`.
``Mode.IK_ONLY`` runs the same IK, checks, timing and final check without the projection, the
planner or any refusal (the evaluation's baseline).

Expected infeasibility is a status with a reason; broken contracts (bad shapes, NaN,
unknown names, a start outside the limits or in collision, targets far outside the
workspace) raise :class:`~rotri_exec.exceptions.InvalidInput`. Nothing reaches a backend
without passing the final check.

``ExecutorConfig.budget_s`` bounds the work, not only the wait: one
:class:`~rotri_exec.budget.Deadline`, started when ``plan`` is called, goes down to the
checks, the projection (its SQP, its samples, proxsuite), the planner, the timing and the
final check; a stage that meets it stops, and the plan is infeasible with reason code
``budget_exceeded`` and a reason naming the stage and the seconds of each stage so far.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import time
from contextlib import contextmanager

import numpy as np

from rotri_exec.anchor import anchor_at_state
from rotri_exec.budget import Deadline
from rotri_exec.checks import FeasibilityChecker
from rotri_exec.config import ExecutorConfig
from rotri_exec.exceptions import BudgetExceeded, InvalidInput
from rotri_exec.grasping.handover import deferred_release, hold_until, with_note
from rotri_exec.ik import IKStatus, TrajectoryIK, tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.plan import InfeasibleReason, Plan, PlanStatus
from rotri_exec.planning import FallbackPlanner
from rotri_exec.planning.splice import splice
from rotri_exec.projection import Projector
from rotri_exec.projection.result import ProjectionFailure, ProjectionStatus
from rotri_exec.reasons import CheckVerdict, Stage, reason_code
from rotri_exec.timing import TimeParameterizer
from rotri_exec.timing.result import TimingStatus
from rotri_exec.types import (
    ARMS,
    JointTrajectory,
    Proposal,
    RobotStateIn,
    Scene,
    SceneObject,
    Shape,
)
from rotri_exec.warmup import warm_executor

log = logging.getLogger(__name__)


def default_scene(model: DualArmModel) -> Scene:
    """The movable objects of the robot's scene file (nothing held)."""
    objs = tuple(SceneObject(o["name"], Shape.from_dict(o["shape"]), np.asarray(o["pose"], float))
                 for o in model.scene_data.get("objects", []))
    return Scene(objs, {"left": None, "right": None})


class Mode(str, enum.Enum):
    """Which stages :meth:`Executor.plan` runs."""

    FULL = "full"  # every stage; a stage that fails refuses the plan
    # IK, checks, timing and the final check, no projection, planning, deferral or retime, and no
    # refusal: the first failure the full pipeline would refuse on is the plan's verdict, and the
    # plan carries what was timed (the ablation baseline executes it)
    IK_ONLY = "ik_only"


class _Clock:
    """Wall time per stage; a :class:`BudgetExceeded` leaving a stage is labelled with it
    (``pipeline_stage``: the innermost stage, whichever loop inside it raised)."""

    def __init__(self):
        self.ms: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        except BudgetExceeded as exc:
            if not hasattr(exc, "pipeline_stage"):
                exc.pipeline_stage = name
            raise
        finally:
            self.ms[name] = self.ms.get(name, 0.0) + 1e3 * (time.perf_counter() - t0)


def budget_reason(deadline: Deadline, stage: str, ms: dict[str, float]) -> str:
    """"the time budget (5 s) was spent in projection after 5.02 s (ik 0.20 s, ...)"."""
    spent = ", ".join(f"{k} {v / 1e3:.2f} s" for k, v in ms.items())
    return (f"the time budget ({deadline.budget_s:g} s) was spent in {stage} after {deadline.elapsed():.2f} s"
            + (f" ({spent})" if spent else ""))


class Executor:
    """Keypose/dense proposals -> checked, projected, timed plans.

    Args:
        model: the dual-arm model (default: ``DualArmModel.load()``).
        config: one validated :class:`ExecutorConfig`.
    """

    def __init__(self, model: DualArmModel | None = None, config: ExecutorConfig | None = None):
        self.model = model or DualArmModel.load()
        self.config = config or ExecutorConfig()
        c = self.config
        self.ik = TrajectoryIK(self.model, c.ik)
        self.checker = FeasibilityChecker(self.model, c.checks)
        # one checks config for every stage (grasp detection, allowed touches, swept resolution)
        self.projector = Projector(self.model, c.projection, checker=self.checker, check_config=c.checks)
        self.planner = FallbackPlanner(self.model, c.planning, check_config=c.checks, checker=self.checker)
        self.timer = TimeParameterizer(self.model, c.timing)
        tight = c.retime_tolerance
        self.retimer = (TimeParameterizer(self.model, dataclasses.replace(c.timing, path_tolerance=tight))
                        if 0 < tight < c.timing.path_tolerance else None)
        self._shoulders = {arm: self.model.base_placements[arm][:3, 3] + np.array([0, 0, 0.267])
                           for arm in ("left", "right")}
        # compile (or load from numba's cache) every kernel now, so a plan's budget measures planning
        warm_executor(self)

    # ---- input validation (broken contracts raise) ---------------------------------
    def _within_workspace(self, field: str, arm: str, poses: np.ndarray) -> None:
        """Raise when a pose [N, 7] is farther than ``workspace_radius`` from the arm's shoulder."""
        d = np.linalg.norm(poses[:, :3] - self._shoulders[arm], axis=1)
        if np.any(d > self.config.workspace_radius):
            i = int(np.argmax(d))
            raise InvalidInput(f"{field}[{i}]", f"target {np.round(poses[i, :3], 3).tolist()} is {d[i]:.2f} m "
                               f"from the {arm} shoulder: outside the workspace "
                               f"(radius {self.config.workspace_radius} m)")

    def _validate(self, proposal: Proposal, state: RobotStateIn, scene: Scene) -> None:
        if proposal.T > self.config.max_steps:
            raise InvalidInput("dense", f"{proposal.T} steps exceed the limit of {self.config.max_steps}")
        q = state.q
        m = self.model
        if not m.within_limits(q, 1e-9):
            j = int(np.argmax((q < m.lower - 1e-9) | (q > m.upper + 1e-9)))
            raise InvalidInput(f"state.q[{j}]", f"{m.description.joint_names[j]} = {q[j]:.4f} rad is outside "
                               f"[{m.lower[j]:.4f}, {m.upper[j]:.4f}]")
        for arm in ("left", "right"):
            self._within_workspace(f"dense.{arm}.pose", arm, getattr(proposal, arm).pose)
            if proposal.keyposes is not None:
                self._within_workspace(f"keyposes.{arm}.pose", arm, getattr(proposal.keyposes, arm).pose)
        start = self.checker.evaluate(JointTrajectory(q[None], state.gripper[None], None), scene, None)
        col = start.check("collision")
        if col is not None and not col.passed:
            raise InvalidInput("state.q", f"the start configuration is in collision: {col.where} "
                               f"(distance {col.worst:.4f} {col.unit})")

    def anchor(self, proposal: Proposal, state: RobotStateIn):
        """``(proposal planned from state, StartGap or None)``: :func:`rotri_exec.anchor.anchor_at_state`
        (the proposal as it is when ``anchor_start`` is off)."""
        if not self.config.anchor_start:
            return proposal, None
        tcp = tcp_poses(self.model, np.asarray(state.q, float)[None])[0]
        c = self.config
        return anchor_at_state(proposal, state, tcp, self.checker.cfg.grasp_threshold, c.bridge_step or None,
                               c.bridge_rot or None)

    def solve_ik(self, proposal: Proposal, state: RobotStateIn, q_init: np.ndarray | None = None,
                 deadline: Deadline | None = None):
        """``(anchored proposal, StartGap or None, IKResult)``: the proposal anchored at ``state``
        (:meth:`anchor`) and its IK from ``state.q``; an anchored sample 0 is the measured joints
        themselves, not an IK solution near them. ``q_init``: [T, 12] warm start for the proposal
        as given (the state's joints are prepended to it for the samples the anchoring adds)."""
        T_given = proposal.T
        proposal, gap = self.anchor(proposal, state)
        anchored = gap is not None and not gap.at_state
        if q_init is not None and anchored and len(q_init) == T_given:
            # the state (and any bridge samples to the first target) start from the state's joints
            q_init = np.vstack([np.repeat(np.asarray(state.q, float)[None], proposal.T - T_given, 0), q_init])
        ik = self.ik.solve(proposal.targets(), state.q, q_init, deadline=deadline)
        if anchored:
            ik.q[0] = state.q
        return proposal, gap, ik

    def check(self, proposal: Proposal, state: RobotStateIn | None = None, scene: Scene | None = None,
              deadline: Deadline | None = None):
        """IK the proposal and run every check (no projection): a ``FeasibilityReport``.

        An unreachable target is reported by the reachability check, not raised.
        ``deadline``: default ``ExecutorConfig.budget_s`` from now.

        Raises:
            InvalidInput: a broken contract (as :meth:`plan`).
            BudgetExceeded: the budget was spent (its ``stage``, ``elapsed_s`` and message say
                where and after how long).
        """
        deadline = deadline or Deadline(self.config.budget_s)
        self.checker.forget()
        state = state or proposal.state
        scene = scene or proposal.scene or default_scene(self.model)
        self._validate(proposal, state, scene)
        proposal, _, ik = self.solve_ik(proposal, state, deadline=deadline)
        deadline.check("ik")
        return self.checker.evaluate(JointTrajectory(ik.q, proposal.grippers(), proposal.dt), scene, proposal,
                                     deadline=deadline)

    # ---- the stages ---------------------------------------------------------------
    def plan(self, proposal: Proposal, state: RobotStateIn | None = None, scene: Scene | None = None,
             q_init: np.ndarray | None = None, deadline: Deadline | None = None,
             mode: Mode | str = Mode.FULL) -> Plan:
        """Plan a proposal.

        Args:
            proposal: the policy's proposal (dense TCP targets per arm, keyposes optional).
            state: measured start state (default: the proposal's).
            scene: objects and what is held (default: the proposal's, else the robot's scene).
            q_init: optional [T, 12] warm start for the IK (e.g. the previous plan).
            deadline: the plan's :class:`~rotri_exec.budget.Deadline` (default
                ``ExecutorConfig.budget_s`` from now). Once it has passed the stage running stops
                and the plan is infeasible, ``budget_exceeded``.
            mode: :class:`Mode` (``full``, or ``ik_only``: the ablation baseline).
        """
        mode = Mode(mode)
        deadline = deadline or Deadline(self.config.budget_s)
        self.checker.forget()  # one plan's checks share their work, plans do not
        clock = _Clock()
        done: dict = {}  # what the pipeline did before a stop (the path, the anchoring, a deferral's cut)
        try:
            return self._plan(proposal, state, scene, q_init, deadline, clock, done, mode)
        except BudgetExceeded as exc:
            stage = getattr(exc, "pipeline_stage", exc.stage)
            reason = with_note(budget_reason(deadline, stage, clock.ms), done.get("deferred"))
            log.info("plan stopped: %s", reason)
            details = dict(done.get("details", {}))
            details["budget"] = {"stage": stage, "elapsed_s": round(deadline.elapsed(), 4),
                                 "budget_s": deadline.budget_s}
            path = done.get("path")
            return Plan(PlanStatus.INFEASIBLE, reason, InfeasibleReason.BUDGET_EXCEEDED, timings_ms=clock.ms,
                        path=None if path is None else path.q, report_before=done.get("report_before"),
                        details=details)

    def _plan(self, proposal: Proposal, state, scene, q_init, deadline: Deadline, clock: _Clock,
              done: dict, mode: Mode) -> Plan:
        full = mode is Mode.FULL
        state = state or proposal.state
        scene = scene or proposal.scene or default_scene(self.model)
        if full:  # the baseline refuses nothing, bad input included
            if proposal.object is not None:
                scene.object(proposal.object)
            with clock.stage("validate"):
                self._validate(proposal, state, scene)

        with clock.stage("ik"):
            proposal, gap, ik = self.solve_ik(proposal, state, q_init, deadline)
            deadline.check("ik")
        anchored = gap is not None and not gap.at_state
        first: list = []  # ik_only: the first refusal (code, reason); the baseline goes on regardless
        if np.any(ik.status == IKStatus.UNREACHABLE):
            t, a = ik.unreachable[0]
            why = (f"the {ARMS[a]} target at step {t} is unreachable "
                   f"(IK residual {1e3 * ik.pos_err[t, a]:.1f} mm)")
            code = reason_code(Stage.IK, IKStatus.UNREACHABLE)
            if full:
                return Plan(PlanStatus.INFEASIBLE, why, code, timings_ms=clock.ms)
            first.append((code, why))
        path = JointTrajectory(ik.q, proposal.grippers(), proposal.dt)
        with clock.stage("checks"):
            before = self.checker.evaluate(path, scene, proposal, deadline=deadline)
        status = PlanStatus.UNCHANGED
        details: dict = {"start_anchored": gap.to_dict()} if anchored else {}
        plan_kw: dict = {}
        q_ik, raw = ik.q, before  # raw: the proposal as given (report_before), before a deferral's cut
        deferred = deferred_release(before) if full and self.config.confirm_handover else None
        if deferred is not None:
            proposal, path = hold_until(proposal, path, deferred)
            q_ik = path.q
            details["deferred_release"] = deferred
        done.update(path=path, report_before=raw, deferred=deferred, details=details)
        if deferred is not None:
            with clock.stage("checks"):
                before = self.checker.evaluate(path, scene, proposal, deadline=deadline)

        def refuse(stage: Stage, outcome, reason: str, **kw) -> Plan | None:
            """The infeasible plan of a stage that failed with ``outcome`` (its code from the one
            table), with what the pipeline did so far (anchoring, the deferral's cut); ik_only:
            None, the refusal kept for the plan's verdict. A budget outcome stops the plan."""
            code = reason_code(stage, outcome)
            if code is InfeasibleReason.BUDGET_EXCEEDED:
                raise BudgetExceeded(stage.value, deadline.elapsed(), deadline.budget_s)
            if not full:
                first.append((code, reason))
                return None
            return Plan(PlanStatus.INFEASIBLE, with_note(reason, deferred), code, path=path.q,
                        report_before=raw, timings_ms=clock.ms, details=details, **kw)

        if CheckVerdict.of(before) is CheckVerdict.RELEASE_UNSUPPORTED:
            # a gripper command: nothing the projection or planner moves
            refused = refuse(Stage.CHECKS, CheckVerdict.RELEASE_UNSUPPORTED, self._release_reason(before))
            if refused is not None:
                return refused
        if full and not before.feasible:
            with clock.stage("projection"):
                proj = self.projector.project(path, proposal=proposal, scene=scene, q_ik=q_ik, deadline=deadline)
            if proj.status is ProjectionStatus.PROJECTED:
                path = proj.traj
                status = PlanStatus.PROJECTED
                plan_kw.update(max_ee_deviation=float(proj.max_ee_deviation), deviation_step=proj.where)
            elif self.config.replan and self._collision_only(proj):
                with clock.stage("planning"):
                    rp = splice(self.checker, self.planner, path, scene, proposal, deadline)
                if not rp.ok:
                    return refuse(Stage.PLANNING, rp.outcome, rp.reason)
                path = rp.path
                status = PlanStatus.REPLANNED
                plan_kw.update(planner=rp.planner)
            elif proj.status is ProjectionStatus.INFEASIBLE:
                return refuse(Stage.PROJECTION, proj.failure, proj.reason)
            else:  # UNCHANGED: what fails is nothing the projection changes (its own checks pass)
                failed = ", ".join(c.name for c in before.checks if not c.passed)
                return refuse(Stage.PROJECTION, proj.status, f"projection failed: it changes nothing and the "
                              f"checks still fail ({failed})")

        if anchored and not np.array_equal(path.q[0], state.q):
            # the projection may move step 0 by a trace (it is a QP variable): the plan starts at the
            # measured joints; the final check below judges the result
            log.debug("step 0 moved %.2e rad by the projection: reset to the state", np.abs(path.q[0] - state.q).max())
            q = np.array(path.q, float, copy=True)
            q[0] = state.q
            path = JointTrajectory(q, path.gripper, path.dt)
        with clock.stage("timing"):
            timing = self.timer.parameterize(path, deadline=deadline)
        if not timing.ok:
            refused = refuse(Stage.TIMING, timing.status, f"time parameterization failed: {timing.status.name}"
                             f" (TOPPRA code {timing.toppra_code})")
            if refused is not None:
                return refused
            return self._baseline(first, None, path, raw, None, clock, details)
        timed = timing.timed
        with clock.stage("final_check"):
            after = self.checker.evaluate(timed.as_joint_trajectory(), scene, None, deadline=deadline)
        over = deadline.expired()
        if (full and not after.feasible and not over and self.retimer is not None
                and timing.path_deviation > self.retimer.config.path_tolerance):
            with clock.stage("retime"):
                retimed = self._retime(path, timing, after, scene, deadline)
            if retimed is not None:
                info, timing, after = retimed
                details["retimed"] = info
                timed = timing.timed
        verdict = CheckVerdict.of(after)
        if verdict is not None:
            failed = ", ".join(c.name for c in after.checks if not c.passed)
            twice = (" (also when timed again closer to the path)" if "retimed" in details
                     else " (the plan's budget was spent: not timed again)" if full and over and self.retimer is not None
                     else "")
            refused = refuse(Stage.FINAL_CHECK, verdict, f"the timed trajectory fails the final check ({failed}){twice}",
                             report_after=after)
            if refused is not None:
                return refused
        if not full:
            return self._baseline(first, timed, path, raw, after, clock, details)
        if status == PlanStatus.REPLANNED or "max_ee_deviation" not in plan_kw:
            dev = self._deviation(path.q, proposal)
            if status != PlanStatus.UNCHANGED:
                plan_kw.update(max_ee_deviation=dev[0], deviation_step=dev[1])
        reason = None
        if status == PlanStatus.PROJECTED:
            reason = "projected onto the feasible set: " + ", ".join(c.name for c in before.checks if not c.passed)
        elif status == PlanStatus.REPLANNED:
            reason = "a colliding segment was replanned around the obstacle"
        reason = with_note(reason, deferred)
        return Plan(status, reason, None, timed=timed, path=path.q, gripper_path=path.gripper,
                    report_before=raw, report_after=after, timings_ms=clock.ms, details=details, **plan_kw)

    @staticmethod
    def _baseline(first: list, timed, path: JointTrajectory, raw, after, clock: _Clock, details: dict) -> Plan:
        """The ik_only plan: its verdict is the first refusal the full pipeline would have made
        (unchanged when none), and it carries whatever was timed, checked or not: the baseline
        executes it."""
        code, reason = first[0] if first else (None, None)
        return Plan(PlanStatus.UNCHANGED if code is None else PlanStatus.INFEASIBLE, reason, code, timed=timed,
                    path=path.q, gripper_path=path.gripper, report_before=raw, report_after=after,
                    timings_ms=clock.ms, details=details)

    def _release_reason(self, report) -> str:
        """The sentence of a failed ``release_support``."""
        drop = report.check("release_support")
        w = drop.where
        return (f"the {w['arm']} gripper lets go of {w['object']!r} at step {w['step']} "
                f"{100 * drop.details['drop_height']:.1f} cm from the nearest support "
                f"({drop.details['support'] or 'none'}) and the other gripper does not hold it: it would "
                f"fall (release_drop {100 * self.checker.cfg.release_drop:.1f} cm)")

    def _retime(self, path: JointTrajectory, timing, after, scene: Scene, deadline: Deadline | None = None):
        """The spline of ``timing`` left the checked path by more than the retimer's tolerance and
        its samples failed the final check ``after``: time the path once more, closer to it.
        -> (details, timing, report): the new timing and report where they pass, else the old
        ones; None when the second timing itself fails."""
        again = self.retimer.parameterize(path, deadline=deadline)
        if again.status is TimingStatus.BUDGET_EXCEEDED:
            raise BudgetExceeded("retime", deadline.elapsed(), deadline.budget_s)
        if not again.ok:
            return None
        report = self.checker.evaluate(again.timed.as_joint_trajectory(), scene, None, deadline=deadline)
        failed = ", ".join(c.name for c in after.checks if not c.passed)
        log.info("final check failed (%s) at path deviation %.4f rad; retimed at %.4f: %s", failed,
                 timing.path_deviation, again.path_deviation, "passes" if report.feasible else "still fails")
        info = {"failed": failed, "passed": bool(report.feasible), "path_deviation": float(timing.path_deviation),
                "retimed_deviation": float(again.path_deviation), "path_tolerance": self.retimer.config.path_tolerance}
        return (info, again, report) if report.feasible else (info, timing, after)

    @staticmethod
    def _collision_only(proj) -> bool:
        """The projection failed only on a collision it could not remove (the planner's case)."""
        if proj.failure not in (ProjectionFailure.COLLISION_REMAINS, ProjectionFailure.CHECKER_REJECTS):
            return False
        rep = getattr(proj, "report", None)
        if rep is None:
            return True
        failed = {c.name for c in rep.checks if not c.passed}
        return failed <= {"collision", "reachability"}

    def _deviation(self, q: np.ndarray, proposal: Proposal) -> tuple[float, int | None]:
        """Largest TCP position deviation from the proposal [m] and its step.

        A replanned path has another number of waypoints: each proposed target is then
        compared with the nearest TCP position of the path.
        """
        got = tcp_poses(self.model, q)[..., :3]  # [N, 2, 3]
        want = proposal.targets()[..., :3]  # [T, 2, 3]
        if len(got) == len(want):
            d = np.linalg.norm(got - want, axis=-1).max(axis=1)
        else:
            diff = np.linalg.norm(want[:, None] - got[None], axis=-1)  # [T, N, 2]
            d = diff.min(axis=1).max(axis=1)
        i = int(np.argmax(d))
        return float(d[i]), i
