"""Dataset-level counts of an audit, built one result at a time: statuses, severities, the
failing checks, fixed-bin histograms of the min inter-arm distance and the max closure drift,
and the extremes (read by the report and its plots)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rotri_exec.audit.findings import Severity

DIST_EDGES = np.round(np.linspace(-0.10, 0.40, 51), 6)  # [m], 1 cm bins; outside goes to the end bins
DRIFT_EDGES = np.round(np.linspace(0.0, 20.0, 41), 6)  # [mm], 0.5 mm bins


@dataclass
class Summary:
    """Dataset-level counts of an audit."""

    total: int = 0
    by_status: dict = field(default_factory=dict)
    by_severity: dict = field(default_factory=lambda: {s.label: 0 for s in Severity})
    failed_checks: dict = field(default_factory=dict)  # check -> episodes failing it
    near_misses: dict = field(default_factory=dict)
    dist_hist: np.ndarray = field(default_factory=lambda: np.zeros(len(DIST_EDGES) - 1, int))
    drift_hist: np.ndarray = field(default_factory=lambda: np.zeros(len(DRIFT_EDGES) - 1, int))
    n_dist: int = 0
    n_drift: int = 0
    min_inter_arm: tuple = (np.inf, None)  # (value, id)
    max_drift: tuple = (-np.inf, None)
    time_ms: float = 0.0

    @property
    def unreadable(self) -> int:
        return self.by_status.get("unreadable", 0)

    def add(self, d: dict) -> None:
        self.total += 1
        self.by_status[d["status"]] = self.by_status.get(d["status"], 0) + 1
        self.by_severity[d["severity"]] = self.by_severity.get(d["severity"], 0) + 1
        for f in d["findings"]:
            if not f["passed"]:
                self.failed_checks[f["check"]] = self.failed_checks.get(f["check"], 0) + 1
            elif f["severity"] == "near_miss":
                self.near_misses[f["check"]] = self.near_misses.get(f["check"], 0) + 1
        m = d.get("metrics") or {}
        v = m.get("min_inter_arm_distance")
        if v is not None:
            self.dist_hist[_bin(v, DIST_EDGES)] += 1
            self.n_dist += 1
            if v < self.min_inter_arm[0]:
                self.min_inter_arm = (v, d["id"])
        v = m.get("max_closure_drift_mm")
        if v is not None:
            self.drift_hist[_bin(v, DRIFT_EDGES)] += 1
            self.n_drift += 1
            if v > self.max_drift[0]:
                self.max_drift = (v, d["id"])
        self.time_ms += sum((d.get("timings_ms") or {}).values())

    def to_dict(self) -> dict:
        return {"total": self.total, "by_status": self.by_status, "by_severity": self.by_severity,
                "unreadable": self.unreadable, "failed_checks": self.failed_checks, "near_misses": self.near_misses,
                "min_inter_arm_distance": {"value": _f(self.min_inter_arm[0]), "id": self.min_inter_arm[1]},
                "max_closure_drift_mm": {"value": _f(self.max_drift[0]), "id": self.max_drift[1]},
                "histograms": {"min_inter_arm_distance_m": {"edges": DIST_EDGES.tolist(),
                                                            "counts": self.dist_hist.tolist()},
                               "max_closure_drift_mm": {"edges": DRIFT_EDGES.tolist(),
                                                        "counts": self.drift_hist.tolist()}},
                "audit_cpu_s": round(self.time_ms / 1e3, 3)}

    def text(self, worst: list[dict], out_dir: Path) -> str:
        """One screen of text."""
        lines = [f"audit: {self.total} episodes -> {out_dir}",
                 "  status:   " + ", ".join(f"{k} {v}" for k, v in sorted(self.by_status.items())),
                 "  severity: " + ", ".join(f"{k} {v}" for k, v in self.by_severity.items() if v),
                 f"  unreadable episodes: {self.unreadable}"]
        if self.failed_checks:
            lines.append("  failing checks (episodes): " +
                         ", ".join(f"{k} {v}" for k, v in sorted(self.failed_checks.items())))
        if self.near_misses:
            lines.append("  near misses (episodes): " + ", ".join(f"{k} {v}" for k, v in sorted(self.near_misses.items())))
        if self.min_inter_arm[1] is not None:
            lines.append(f"  min inter-arm distance {100 * self.min_inter_arm[0]:.1f} cm ({self.min_inter_arm[1]})")
        if self.max_drift[1] is not None:
            lines.append(f"  max closure drift {self.max_drift[0]:.2f} mm ({self.max_drift[1]})")
        if worst:
            lines.append("  worst episodes:")
            for d in worst[:10]:
                bad = ", ".join(f"{f['check']}@{f['step']}" for f in d["failed"]) or "-"
                lines.append(f"    {d['severity']:<9s} {d['id']:<40s} {bad}")
        lines.append(f"  report: {out_dir / 'report.html'}, {out_dir / 'report.json'}")
        return "\n".join(lines)


def _f(x):
    return None if x is None or not np.isfinite(x) else float(x)


def _bin(v: float, edges: np.ndarray) -> int:
    return int(np.clip(np.searchsorted(edges, v, side="right") - 1, 0, len(edges) - 2))
