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
from pathlib import Path

import numpy as np

from rotri_exec.audit import plots
from rotri_exec.audit.episode import EpisodeAuditor
from rotri_exec.audit.findings import AUDIT_FORMAT, Severity
from rotri_exec.audit.html import render_html
from rotri_exec.audit.meshcat_pages import episode_page
from rotri_exec.audit.state import MANIFEST, iter_results
from rotri_exec.audit.summary import Summary

log = logging.getLogger(__name__)

SEVERITY_RANK = {s.label: int(s) for s in Severity}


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
    if auditor is None:
        auditor = EpisodeAuditor()
    images = plots.histograms(summary, out)
    series_images = plots.worst_series(worst, out, auditor)
    if meshcat:
        pages = {r["id"]: episode_page(auditor, r, out, f"meshcat_{i:02d}.html") for i, r in enumerate(worst)}
        for it in series_images:
            it["meshcat"] = pages.get(it["id"])
        for r in table:
            r["meshcat"] = pages.get(r["id"])
    (out / "report.html").write_text(render_html(summary, table, images, series_images, manifest, stats),
                                     encoding="utf-8")
    return summary, summary.text(table, out)
