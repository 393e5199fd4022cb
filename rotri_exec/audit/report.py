"""The audit report from ``results.jsonl``: ``report.json``, ``report.html``, plots, summary.

Everything is built in one streaming pass over ``results.jsonl``: counts, fixed-bin
histograms (min inter-arm distance, max closure drift), and bounded heaps of the worst
episodes (table rows and time plots), so memory does not grow with the dataset.
``report.json`` (``rotri-audit/1``) lists every finding of every episode, written as it
is read; the HTML holds the summary, the histograms, a per-episode table of the worst
``table_rows`` episodes sortable by any column, and for the ``worst_k`` worst episodes a
plot over time of the inter-arm distance and the closure drift (recomputed for those
episodes only).
"""

from __future__ import annotations

import heapq
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rotri_exec.audit.findings import AUDIT_FORMAT, Severity
from rotri_exec.audit.html import render_html
from rotri_exec.audit.state import MANIFEST, iter_results

log = logging.getLogger(__name__)

DIST_EDGES = np.round(np.linspace(-0.10, 0.40, 51), 6)  # [m], 1 cm bins; outside goes to the end bins
DRIFT_EDGES = np.round(np.linspace(0.0, 20.0, 41), 6)  # [mm], 0.5 mm bins
SEVERITY_RANK = {s.label: int(s) for s in Severity}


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


def _row(d: dict) -> dict:
    """The per-episode table row (small)."""
    m = d.get("metrics") or {}
    return {"id": d["id"], "path": d["path"], "ref": d.get("ref") or {}, "status": d["status"], "severity": d["severity"],
            "rank": SEVERITY_RANK[d["severity"]], "score": d.get("score", 0.0), "T": d.get("T", 0),
            "failed": [{"check": f["check"], "step": f["step"], "worst": f["worst"], "unit": f["unit"],
                        "message": f["message"]} for f in d["findings"] if not f["passed"]],
            "min_inter_arm_distance": m.get("min_inter_arm_distance"),
            "max_closure_drift_mm": m.get("max_closure_drift_mm"),
            "max_joint_velocity": m.get("max_joint_velocity"),
            "max_joint_acceleration": m.get("max_joint_acceleration"),
            "plan": (d.get("plan") or {}).get("status")}


class _TopK:
    """The k largest items by key, in bounded memory (ties: first seen wins)."""

    def __init__(self, k: int):
        self.k = k
        self.heap: list = []
        self.n = 0

    def push(self, key, item) -> None:
        self.n += 1
        entry = (key, -self.n, item)
        if len(self.heap) < self.k:
            heapq.heappush(self.heap, entry)
        elif entry > self.heap[0]:
            heapq.heapreplace(self.heap, entry)

    def sorted(self) -> list:
        return [e[2] for e in sorted(self.heap, reverse=True)]


def build_report(out_dir: str | Path, worst_k: int = 5, table_rows: int = 1000, auditor=None,
                 stats=None, meshcat: bool = True) -> tuple[Summary, str]:
    """Write report.json, report.html and the plots into ``out_dir``; return the summary and its text.

    Args:
        out_dir: the report folder holding ``results.jsonl``.
        worst_k: episodes that get a plot over time.
        table_rows: most rows of the HTML per-episode table (report.json has all).
        auditor: an :class:`~rotri_exec.audit.episode.EpisodeAuditor` to recompute the
            series of the worst episodes (default: a new one).
        stats: the :class:`~rotri_exec.audit.runner.RunStats` of the run, for the header.
        meshcat: write a static meshcat page for each of the worst episodes and link it.
    """
    out = Path(out_dir)
    summary = Summary()
    rows = _TopK(table_rows)
    manifest = json.loads((out / MANIFEST).read_text()) if (out / MANIFEST).exists() else {}
    tmp = out / "report.json.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write('{"format": %s, "config": %s, "episodes": [\n' % (json.dumps(AUDIT_FORMAT),
                                                                  json.dumps(manifest.get("config"))))
        first = True
        for d in iter_results(out):
            summary.add(d)
            if d["severity"] != "pass" or d["status"] != "passed":
                rows.push((SEVERITY_RANK[d["severity"]], d.get("score", 0.0)), _row(d))
            else:  # clean episodes: the closest calls first
                dist = (d.get("metrics") or {}).get("min_inter_arm_distance")
                rows.push((0, -dist if dist is not None else -np.inf), _row(d))
            f.write(("" if first else ",\n") + json.dumps(d, allow_nan=False))
            first = False
        sd = summary.to_dict()
        if stats is not None:
            sd["run"] = {"backend": stats.backend, "workers": stats.workers, "wall_s": round(stats.wall_s, 3),
                         "audited": stats.audited, "resumed": stats.resumed}
        f.write('\n], "summary": %s}\n' % json.dumps(sd, allow_nan=False))
    tmp.replace(out / "report.json")
    table = rows.sorted()
    worst = [r for r in table if r["rank"] >= int(Severity.WARNING)][:worst_k]
    from rotri_exec.audit import plots

    if auditor is None:
        from rotri_exec.audit.episode import EpisodeAuditor

        auditor = EpisodeAuditor()
    images = plots.histograms(summary, out)
    series_images = plots.worst_series(worst, out, auditor)
    if meshcat:
        from rotri_exec.audit.meshcat_pages import episode_page

        pages = {r["id"]: episode_page(auditor, r, out, f"meshcat_{i:02d}.html") for i, r in enumerate(worst)}
        for it in series_images:
            it["meshcat"] = pages.get(it["id"])
        for r in table:
            r["meshcat"] = pages.get(r["id"])
    (out / "report.html").write_text(render_html(summary, table, images, series_images, manifest, stats),
                                     encoding="utf-8")
    return summary, summary.text(table, out)
