"""Matplotlib figures of an audit, saved as PNG files into the report folder.

Figures are made with :class:`matplotlib.figure.Figure` directly (no pyplot): nothing is
shown, no GUI backend is chosen for the process, and each figure is freed with its object.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from rotri_exec import episodes
from rotri_exec.audit.metrics import InterArmDistance, closure_drift
from rotri_exec.audit.summary import DIST_EDGES, DRIFT_EDGES
from rotri_exec.types import JointTrajectory

log = logging.getLogger(__name__)


def _bar_hist(ax, edges, counts, xlabel, scale=1.0):
    edges = np.asarray(edges) * scale
    ax.bar(edges[:-1], counts, width=np.diff(edges), align="edge", color="#4878a8", edgecolor="white")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("episodes")


def histograms(summary, out: Path) -> dict[str, str]:
    """The two dataset histograms; returns {key: file name}."""
    files = {}
    fig = Figure(figsize=(6, 3.2), dpi=100)
    ax = fig.subplots()
    _bar_hist(ax, DIST_EDGES, summary.dist_hist, "min inter-arm distance per episode [cm]", 100.0)
    ax.axvline(0.0, color="#c0392b", lw=1)
    ax.set_title(f"min inter-arm distance ({summary.n_dist} episodes; <= 0 is a collision)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "hist_inter_arm_distance.png")
    files["distance"] = "hist_inter_arm_distance.png"
    fig = Figure(figsize=(6, 3.2), dpi=100)
    ax = fig.subplots()
    _bar_hist(ax, DRIFT_EDGES, summary.drift_hist, "max closure drift per episode [mm]")
    ax.set_title(f"closure drift during bimanual holds ({summary.n_drift} episodes with a hold)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "hist_closure_drift.png")
    files["drift"] = "hist_closure_drift.png"
    return files


def episode_series(auditor, row: dict) -> dict[str, np.ndarray] | None:
    """Per-step inter-arm distance [m] and closure drift [mm] of one audited episode."""
    r = row.get("ref") or {}
    ref = episodes.EpisodeRef(row["id"], row["path"], r.get("kind", "hdf5"), r.get("offset", 0), r.get("line", 0))
    try:
        ep = episodes.load(ref)
    except Exception as exc:  # unreadable: no series (the finding says why)
        log.debug("no series for %s: %s", row["id"], exc)
        return None
    tools = auditor.tools(ep.scene)
    model = tools["model"]
    q = ep.q
    if q is None:
        res = tools["ik"].solve(ep.tcp, ep.q_start if ep.q_start is not None else model.home)
        q = res.q
    dist = InterArmDistance(model)(q)
    mm, _ = closure_drift(model, q, ep.held)
    report = tools["checker"].evaluate(JointTrajectory(q, ep.gripper, ep.dt), ep.scene_at(0), None,
                                       object_poses=auditor._object_poses(ep))
    for c in report.checks:  # prefer the checker's per-step drift (the grasps it detects)
        if c.name == "rotri_closure" and (c.details or {}).get("drift_mm") is not None:
            mm = np.asarray(c.details["drift_mm"], float)
    return {"t": np.arange(len(q)) * ep.dt, "inter_arm_distance": dist, "closure_drift_mm": mm}


def worst_series(worst: list[dict], out: Path, auditor=None) -> list[dict]:
    """A plot over time for each of the worst episodes; returns [{id, file}]."""
    if not worst:
        return []
    made = []
    for i, row in enumerate(worst):
        s = episode_series(auditor, row)
        if s is None:
            continue
        fig = Figure(figsize=(7, 3), dpi=100)
        ax = fig.subplots()
        ax.plot(s["t"], 100 * s["inter_arm_distance"], color="#4878a8", label="min inter-arm distance [cm]")
        ax.axhline(0.0, color="#c0392b", lw=0.8)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("distance [cm]", color="#4878a8")
        for f in row["failed"]:
            if f["step"] is not None:
                ax.axvline(f["step"] * (s["t"][1] - s["t"][0] if len(s["t"]) > 1 else 0), color="#888",
                           ls=":", lw=0.8)
        if np.any(np.isfinite(s["closure_drift_mm"])):
            ax2 = ax.twinx()
            ax2.plot(s["t"], s["closure_drift_mm"], color="#d35400", label="closure drift [mm]")
            ax2.set_ylabel("closure drift [mm]", color="#d35400")
        ax.set_title(f"{row['id']} ({row['severity']})", fontsize=9)
        fig.tight_layout()
        name = f"worst_{i:02d}.png"
        fig.savefig(out / name)
        made.append({"id": row["id"], "file": name})
    return made
