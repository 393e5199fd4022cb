"""The audit of one episode: read it, IK where only TCP poses are given, run every check.

``EpisodeAuditor(config).audit(ref) -> EpisodeAudit`` never raises for a bad episode:
an unreadable file, a missing field or a NaN becomes a ``read`` finding with the field
and step; an IK failure an ``ik`` finding; an unexpected exception (a bug) an
``audit_error`` finding with status ``error``. Nothing is skipped silently.

Checks: those of :class:`rotri_exec.checks.FeasibilityChecker` (joint limits, joint
velocity, reachability, swept collisions, RoTri closure and prediction) on the joint
path at the episode's rate, plus the joint acceleration at that rate against the xArm6
limits (:mod:`rotri_exec.audit.metrics`) where the checker does not check it.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rotri_exec import episodes
from rotri_exec.audit import metrics as M
from rotri_exec.audit.findings import AuditStatus, EpisodeAudit, Finding, Severity
from rotri_exec.audit.plan_runner import PlanProcess, plan_finding
from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.exceptions import ConfigError, InvalidInput, NonFiniteError
from rotri_exec.ik import TrajectoryIK, tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.types import ArmTrajectory, JointTrajectory, Keyposes, Proposal, RobotStateIn
from rotri_exec.validation import require

log = logging.getLogger(__name__)

PER_STEP_FIELDS = ("q", "tcp", "gripper", "held", "rotri")
MAX_DETAIL_LIST = 16  # longer lists in a check's details (per-step series) stay out of results.jsonl


@dataclass(frozen=True)
class AuditConfig:
    """What an audit checks and against which limits.

    Attributes:
        checks: the checker's ``CheckConfig`` (None: its defaults: 5 mm swept
            resolution, 1 cm near-miss margin, hardware velocity limits, 2 mm / 1 deg
            closure tolerance, except ``start_contact_depth=0``: a recorded episode's first
            step is judged like every other step, not excused as the executor's measured
            start; see :func:`audit_check_config`).
        accel_planned: planned joint acceleration limit [rad/s^2] (the vendor's motion
            planning default); above it is a warning.
        accel_limit: hard joint acceleration limit [rad/s^2] (the SDK's clamp); above it
            is an error.
        plan: also run the full executor and report what projection would change.
        plan_timeout_s: longest executor run per episode [s] (then reported as a timeout).
    """

    checks: CheckConfig | None = None
    accel_planned: float = M.ACCEL_PLANNED
    accel_limit: float = M.ACCEL_SDK
    plan: bool = False
    plan_timeout_s: float = 60.0

    def __post_init__(self):
        if self.checks is None:  # one meaning for "defaults" (manifests, resumes, custom factories)
            object.__setattr__(self, "checks", audit_check_config())
        require(self, positive=("accel_planned", "plan_timeout_s"))
        if not (np.isfinite(self.accel_limit) and self.accel_limit >= self.accel_planned):
            raise ConfigError(f"`accel_limit` must be >= `accel_planned` ({self.accel_planned}). "
                              f"Got {self.accel_limit}")

    def to_dict(self) -> dict:
        c = self.checks
        cd = None
        if c is not None:
            cd = {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(c).items()}
        return {"checks": cd, "accel_planned": self.accel_planned, "accel_limit": self.accel_limit,
                "plan": self.plan, "plan_timeout_s": self.plan_timeout_s}


def audit_check_config(**overrides):
    """The checker's configuration for an audit: its defaults with ``start_contact_depth=0``.

    The executor lets a trajectory leave a shallow contact it starts in (the measured state of
    a real robot, ``CheckConfig.start_contact_depth``); an audit's first step is recorded
    data like the others, so a contact there is a finding. ``overrides`` (e.g.
    ``start_contact_depth=0.005``) replace any field.
    """
    return CheckConfig(**{"start_contact_depth": 0.0, **overrides})


def default_checker_factory(model, check_config):
    """The project's checker (rotri_exec.checks)."""
    return FeasibilityChecker(model, check_config or audit_check_config())


def finding_from_check(c) -> Finding:
    """A checker ``CheckReport`` as a finding with a severity."""
    if c.passed:
        sev = Severity.NEAR_MISS if getattr(c, "near_miss", False) else Severity.PASS
    elif c.name == "collision":
        sev = Severity.CRITICAL
    elif getattr(c, "advisory", False):
        sev = Severity.WARNING
    else:
        sev = Severity.ERROR
    where = dict(c.where or {})
    step = where.pop("step", None)
    worst = None if c.worst is None else float(c.worst)
    state = "passed" if c.passed else ("advisory failure" if getattr(c, "advisory", False) else "FAILED")
    msg = f"{c.name} {state}" + ("" if worst is None else f": worst margin {worst:.4g} {c.unit}") + \
        ("" if step is None else f" at step {step}")
    details = {}
    omitted = []
    for k, v in (getattr(c, "details", {}) or {}).items():
        if isinstance(v, (list, tuple, np.ndarray)) and len(v) > MAX_DETAIL_LIST:
            omitted.append(k)  # per-step series: the report's plots recompute them
        else:
            details[k] = v
    if omitted:
        details["omitted_per_step"] = omitted
    return Finding(check=c.name, passed=bool(c.passed), severity=sev, worst=worst, unit=c.unit,
                   step=None if step is None else int(step), where=where, details=details, message=msg,
                   source="checker")


class _Clock:
    def __init__(self):
        self.ms: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        t = time.perf_counter()
        self.ms[name] = self.ms.get(name, 0.0) + 1e3 * (t - self._t)
        self._t = t


class EpisodeAuditor:
    """Audits episodes one at a time; holds the models and checkers (one per scene).

    Args:
        config: limits and options.
        checker_factory: ``(model, check_config) -> checker`` with
            ``evaluate(JointTrajectory, Scene, proposal) -> FeasibilityReport``;
            default: :class:`rotri_exec.checks.FeasibilityChecker`.
    """

    def __init__(self, config: AuditConfig | None = None, checker_factory: Callable | None = None):
        self.config = config or AuditConfig()
        self.checker_factory = checker_factory or default_checker_factory
        self._tools: dict[str, dict] = {}

    def tools(self, scene: dict | None) -> dict:
        """Model, checker, IK (and executor) for a scene (cached by its JSON)."""
        key = json.dumps(scene, sort_keys=True) if scene is not None else ""
        if key not in self._tools:
            model = DualArmModel.load(scene=scene)
            tools = {"model": model, "checker": self.checker_factory(model, self.config.checks),
                     "ik": TrajectoryIK(model), "executor": None}
            if self.config.plan:
                tools["executor"] = PlanProcess(scene, self.config.plan_timeout_s)
            self._tools[key] = tools
        return self._tools[key]

    def forked(self) -> None:
        """Call in a process forked from the owner: the executor children stay the owner's."""
        for tools in self._tools.values():
            if tools["executor"] is not None:
                tools["executor"].detach()

    # ---- one episode ------------------------------------------------------------
    def audit(self, ref: episodes.EpisodeRef) -> EpisodeAudit:
        out = self._audit(ref)
        out.ref = {"kind": ref.kind, "offset": ref.offset, "line": ref.line}
        return out

    def _audit(self, ref: episodes.EpisodeRef) -> EpisodeAudit:
        clock = _Clock()
        try:
            ep = episodes.load(ref)
        except (InvalidInput, OSError) as exc:
            clock.lap("load")
            return self._unreadable(ref, exc, clock)
        except Exception as exc:  # the reader itself broke: report, never skip
            clock.lap("load")
            return self._error(ref, exc, clock, "load")
        clock.lap("load")
        try:
            return self._audit_episode(ref, ep, clock)
        except Exception as exc:
            log.exception("audit of %s failed", ref.id)
            return self._error(ref, exc, clock, "audit", T=ep.T, rate_hz=ep.rate_hz)

    def _audit_episode(self, ref, ep: episodes.Episode, clock: _Clock) -> EpisodeAudit:
        out = EpisodeAudit(ref.id, ref.path, AuditStatus.PASSED, T=ep.T, rate_hz=ep.rate_hz)
        if ep.robot != "dual_xarm6":
            out.status = AuditStatus.UNREADABLE
            out.findings.append(Finding("read", False, Severity.ERROR, where={"field": "robot"},
                                        message=f"unknown robot {ep.robot!r}; valid: dual_xarm6", source="reader"))
            return out
        tools = self.tools(ep.scene)
        model = tools["model"]
        clock.lap("model")
        q = ep.q
        if q is None:
            q0 = ep.q_start if ep.q_start is not None else model.home
            res = tools["ik"].solve(ep.tcp, q0)
            clock.lap("ik")
            out.metrics["ik_max_pos_err_mm"] = 1e3 * float(res.pos_err.max())
            if not res.ok:
                bad = np.argwhere(res.status != 0)
                step, arm = int(bad[0, 0]), ("left", "right")[int(bad[0, 1])]
                out.status = AuditStatus.IK_FAILED
                out.findings.append(Finding(
                    "ik", False, Severity.ERROR, worst=-float(res.pos_err[step, bad[0, 1]]), unit="m", step=step,
                    where={"arm": arm, "n_failed": len(bad)}, source="ik",
                    message=f"no IK solution for the {arm} TCP at step {step} ({len(bad)} arm-steps fail)"))
                out.timings_ms = clock.ms
                return out
            q = res.q
        traj = JointTrajectory(q, ep.gripper, ep.dt)
        scene = ep.scene_at(0)
        proposal = self._proposal(ep, q, model) if (ep.tcp is not None or ep.rotri is not None
                                                    or self.config.plan) else None
        try:
            report = tools["checker"].evaluate(traj, scene, proposal, object_poses=self._object_poses(ep))
        except InvalidInput as exc:  # the data breaks a contract of the checker (e.g. a huge jump)
            clock.lap("checks")
            out.status = AuditStatus.FAILED
            out.findings.append(Finding("invalid", False, Severity.ERROR, where={"field": exc.field},
                                        message=f"the checker rejected the episode: {exc}", source="checker"))
            out.timings_ms = clock.ms
            return out
        clock.lap("checks")
        out.findings.extend(finding_from_check(c) for c in report.checks)
        names = {c.name for c in report.checks}
        if "joint_acceleration" not in names:
            f, _ = M.acceleration_finding(q, ep.dt, self.config.accel_planned, self.config.accel_limit)
            out.findings.append(f)
        out.metrics.update(M.episode_metrics(model, q, ep, report))
        clock.lap("metrics")
        if tools["executor"] is not None:
            out.plan = tools["executor"].plan(proposal, q)
            out.findings.append(plan_finding(out.plan))
            clock.lap("plan")
        if any(not f.passed for f in out.findings):
            out.status = AuditStatus.FAILED
        out.timings_ms = clock.ms
        return out

    @staticmethod
    def _object_poses(ep: episodes.Episode) -> np.ndarray | None:
        """[T, N, 4, 4] recorded object poses (sorted names), for the closure drift of single holds."""
        if not ep.objects or not ep.recorded_objects:
            return None
        return pose_to_matrix(np.stack([o.pose for o in ep.objects.values()], axis=1))

    @staticmethod
    def _proposal(ep: episodes.Episode, q: np.ndarray, model) -> Proposal:
        """The episode as a proposal: its TCP poses (or FK of q), grippers, rate, scene."""
        tcp = ep.tcp if ep.tcp is not None else tcp_poses(model, q)
        q0 = ep.q_start if ep.q_start is not None else q[0]
        kp = None
        if len(ep.keyposes):
            k = ep.keyposes
            kp = Keyposes(ArmTrajectory(tcp[k, 0], ep.gripper[k, 0]), ArmTrajectory(tcp[k, 1], ep.gripper[k, 1]), k)
        return Proposal(state=RobotStateIn(q0, ep.gripper[0]), left=ArmTrajectory(tcp[:, 0], ep.gripper[:, 0]),
                        right=ArmTrajectory(tcp[:, 1], ep.gripper[:, 1]), dt=ep.dt, keyposes=kp,
                        scene=ep.scene_at(0), object=ep.object, rotri=ep.rotri, robot=ep.robot)

    # ---- failures ---------------------------------------------------------------
    @staticmethod
    def _unreadable(ref, exc: Exception, clock: _Clock) -> EpisodeAudit:
        fld = getattr(exc, "field", None)
        step = None
        if isinstance(exc, NonFiniteError) and exc.index and (fld in PER_STEP_FIELDS or "/pose" in str(fld)):
            step = int(exc.index[0])
        f = Finding("read", False, Severity.ERROR, step=step, where={"field": fld, "error": type(exc).__name__},
                    message=str(exc), source="reader")
        return EpisodeAudit(ref.id, ref.path, AuditStatus.UNREADABLE, [f], timings_ms=clock.ms)

    @staticmethod
    def _error(ref, exc: Exception, clock: _Clock, stage: str, T: int = 0, rate_hz=None) -> EpisodeAudit:
        f = Finding("audit_error", False, Severity.ERROR, where={"stage": stage, "error": type(exc).__name__},
                    message=f"{type(exc).__name__}: {exc}", source="audit")
        return EpisodeAudit(ref.id, ref.path, AuditStatus.ERROR, [f], T=T, rate_hz=rate_hz, timings_ms=clock.ms)
