"""What an audit finds: per-check findings with a severity, and the audit of one episode.

A :class:`Finding` is one check's verdict on one episode (passed or not, the worst value,
the step where it is worst, the limit it is held against). An :class:`EpisodeAudit`
gathers the findings of one episode with its status, a few scalar metrics for the
dataset histograms, per-step series for the plots, and timings. Both round-trip through
plain JSON dicts (one line per episode in ``results.jsonl``).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rotri_exec.jsonsafe import to_jsonable

AUDIT_FORMAT = "rotri-audit/1"


class Severity(enum.IntEnum):
    """How bad a finding is; an episode's severity is that of its worst finding."""

    PASS = 0  # within limits with margin
    NEAR_MISS = 1  # within limits but closer than the margin
    WARNING = 2  # beyond the planned limits (e.g. 10 rad/s^2), within the hardware's
    ERROR = 3  # beyond a hard limit (joint range, hardware velocity, closure), or unreadable
    CRITICAL = 4  # a collision

    @property
    def label(self) -> str:
        return self.name.lower()


class AuditStatus(str, enum.Enum):
    PASSED = "passed"  # every check passed (near misses allowed)
    FAILED = "failed"  # at least one check failed
    UNREADABLE = "unreadable"  # the file or record could not be read or is invalid
    IK_FAILED = "ik_failed"  # TCP poses only, and IK found no joint path for some step
    ERROR = "error"  # an unexpected exception inside the audit (a bug): see findings


@dataclass
class Finding:
    """One check on one episode.

    Sign convention of the checker (rotri_exec.checks): ``worst`` is a margin, positive =
    safe (distance to collision [m], headroom to a joint limit [rad] or to a velocity
    limit [rad/s], tolerance minus drift); a failed check has ``worst < 0`` (collision:
    ``<= 0``).

    Attributes:
        check: check name (``collision``, ``joint_limits``, ``joint_acceleration``, ...).
        passed: the check passed.
        severity: :class:`Severity`.
        worst: the worst margin (unit ``unit``, positive = safe); None where there is none.
        unit: unit of ``worst``.
        step: the step (waypoint) where it is worst; None where not per step.
        where: more location data (``pair``, ``arm``, ``joint``, ``substep``, ``field``).
        limit: the limit the margin is measured from (scale for sorting), where known.
        details: extra numbers (per-group distances, drift in mm and deg, raw maxima).
        message: one readable sentence.
        source: ``checker`` (rotri_exec.checks), ``audit`` (computed here), ``reader``,
            ``ik`` or ``plan``.
    """

    check: str
    passed: bool
    severity: Severity
    worst: float | None = None
    unit: str = ""
    step: int | None = None
    where: dict = field(default_factory=dict)
    limit: float | None = None
    details: dict = field(default_factory=dict)
    message: str = ""
    source: str = "checker"

    def to_dict(self) -> dict:
        return {"check": self.check, "passed": self.passed, "severity": self.severity.label,
                "worst": to_jsonable(self.worst), "unit": self.unit, "step": self.step, "where": to_jsonable(self.where),
                "limit": to_jsonable(self.limit), "details": to_jsonable(self.details), "message": self.message,
                "source": self.source}

    @classmethod
    def from_dict(cls, d: dict) -> Finding:
        return cls(check=d["check"], passed=bool(d["passed"]), severity=Severity[d["severity"].upper()],
                   worst=d.get("worst"), unit=d.get("unit", ""), step=d.get("step"), where=d.get("where") or {},
                   limit=d.get("limit"), details=d.get("details") or {}, message=d.get("message", ""),
                   source=d.get("source", "checker"))


@dataclass
class EpisodeAudit:
    """The audit of one episode or proposal.

    Attributes:
        id: the episode's id (from its :class:`~rotri_exec.episodes.EpisodeRef`).
        path: its file.
        status: :class:`AuditStatus`.
        findings: every finding, passed ones included.
        T: number of steps (0 where unreadable); rate_hz: its rate [Hz].
        metrics: scalars for the dataset histograms: ``min_inter_arm_distance`` [m],
            ``max_closure_drift_mm``, ``max_closure_drift_deg``, ``max_joint_velocity``
            [rad/s], ``max_joint_acceleration`` [rad/s^2] (None where undefined).
        series: per-step ``inter_arm_distance`` [T] m and ``closure_drift_mm`` [T]
            (NaN outside bimanual holds) for the worst-episode plots.
        plan: with ``--plan``: the executor's status, reason and what projection changed.
        timings_ms: wall time per stage [ms].
    """

    id: str
    path: str
    status: AuditStatus
    findings: list[Finding] = field(default_factory=list)
    T: int = 0
    rate_hz: float | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    series: dict[str, np.ndarray] = field(default_factory=dict)
    plan: dict | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)
    ref: dict = field(default_factory=dict)  # how to load it again: kind, offset, line

    @property
    def severity(self) -> Severity:
        return max((f.severity for f in self.findings), default=Severity.PASS)

    @property
    def failed(self) -> list[Finding]:
        return [f for f in self.findings if not f.passed]

    def finding(self, check: str) -> Finding | None:
        for f in self.findings:
            if f.check == check:
                return f
        return None

    @property
    def score(self) -> float:
        """Sort key within a severity: how far the worst failure is beyond its limit (relative)."""
        s = 0.0
        for f in self.failed:
            if f.worst is not None and f.worst < 0:
                s = max(s, -f.worst / (abs(f.limit) if f.limit else 1.0))
        return float(s)

    def to_dict(self, series: bool = True) -> dict:
        d = {"id": self.id, "path": self.path, "status": self.status.value, "severity": self.severity.label,
             "score": round(self.score, 6), "T": self.T, "rate_hz": self.rate_hz,
             "findings": [f.to_dict() for f in self.findings], "metrics": to_jsonable(self.metrics),
             "plan": to_jsonable(self.plan), "timings_ms": {k: round(v, 3) for k, v in self.timings_ms.items()},
             "ref": self.ref}
        if series:
            d["series"] = {k: [None if not np.isfinite(x) else round(float(x), 6) for x in v]
                           for k, v in self.series.items()}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> EpisodeAudit:
        return cls(id=d["id"], path=d["path"], status=AuditStatus(d["status"]),
                   findings=[Finding.from_dict(f) for f in d.get("findings", [])], T=d.get("T", 0),
                   rate_hz=d.get("rate_hz"), metrics=d.get("metrics") or {},
                   series={k: np.array([np.nan if x is None else x for x in v], float)
                           for k, v in (d.get("series") or {}).items()},
                   plan=d.get("plan"), timings_ms=d.get("timings_ms") or {}, ref=d.get("ref") or {})

    def summary(self) -> str:
        bad = ", ".join(f"{f.check}@{f.step}" for f in self.failed) or "none"
        return f"{self.id}: {self.status.value} ({self.severity.label}); failed: {bad}"

