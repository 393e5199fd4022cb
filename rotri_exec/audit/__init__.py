"""Offline feasibility audits of datasets and policy outputs (``rotri-exec audit``).

- :mod:`~rotri_exec.audit.findings`: findings with a severity, the audit of one episode.
- :mod:`~rotri_exec.audit.episode`: :class:`EpisodeAuditor`: read, IK, checks, metrics.
- :mod:`~rotri_exec.audit.metrics`: joint acceleration, closure drift, distance series.
- :mod:`~rotri_exec.audit.runner`: :class:`AuditRunner`: inline, process pool or Ray.
- :mod:`~rotri_exec.audit.state`: resumable results on disk (``results.jsonl``).
- :mod:`~rotri_exec.audit.report`: ``report.json``, ``report.html``, plots, text summary.
- :mod:`~rotri_exec.audit.synthetic`: a generated dataset with planted faults (tests, benchmarks).
"""

from rotri_exec.audit.episode import AuditConfig, EpisodeAuditor
from rotri_exec.audit.findings import AUDIT_FORMAT, AuditStatus, EpisodeAudit, Finding, Severity
from rotri_exec.audit.runner import AuditRunner, RunStats

__all__ = [
    "AUDIT_FORMAT",
    "AuditConfig",
    "AuditRunner",
    "AuditStatus",
    "EpisodeAudit",
    "EpisodeAuditor",
    "Finding",
    "RunStats",
    "Severity",
]
