"""Static meshcat pages (rotri_exec.viz) of the worst episodes, linked from report.html.

Each page shows the episode's joint path at its worst step, the colliding or closest
pairs of its checker report highlighted, and a playback of the whole episode. A page that
cannot be made is logged and left out, never failing the audit.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from rotri_exec import episodes
from rotri_exec.types import JointTrajectory
from rotri_exec.viz import export_html, offline_viewer, show_plan
from rotri_exec.viz.plan_view import PlanView

log = logging.getLogger(__name__)


def episode_page(auditor, row: dict, out: Path, name: str) -> str | None:
    """Write ``out/name`` for one audited episode; returns the file name or None."""
    r = row.get("ref") or {}
    ref = episodes.EpisodeRef(row["id"], row["path"], r.get("kind", "hdf5"), r.get("offset", 0), r.get("line", 0))
    try:
        ep = episodes.load(ref)
        tools = auditor.tools(ep.scene)
        model = tools["model"]
        q = ep.q if ep.q is not None else tools["ik"].solve(
            ep.tcp, ep.q_start if ep.q_start is not None else model.home).q
        scene = ep.scene_at(0)
        report = tools["checker"].evaluate(JointTrajectory(q, ep.gripper, ep.dt), scene, None)
        steps = [f["step"] for f in row["failed"] if f.get("step") is not None]
        view = PlanView(q=q, gripper=ep.gripper, t=np.arange(len(q)) * ep.dt, scene=scene, object=ep.object,
                        reports={"after": report.to_dict()}, status=row["status"], kind="plan")
        vis = offline_viewer()
        show_plan(vis, model, view, step=steps[0] if steps else None, playback=True, fps=min(ep.rate_hz, 30.0))
        export_html(vis, out / name)
        return name
    except Exception as exc:  # viz is a debugging aid: never fail the report for it
        log.warning("no meshcat page for %s: %s: %s", row["id"], type(exc).__name__, exc)
        return None
