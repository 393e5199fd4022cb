"""A whole plan or proposal in one call: scene, robot, paths, keyposes, RoTri, highlights.

``show_plan(vis, model, view)`` draws a :class:`~rotri_exec.viz.plan_view.PlanView`
at one step (by default the step of the first reported collision, else the last step)
and adds the playback animation. The tree it builds:

``/scene/table``, ``/scene/objects/<name>``, ``/robot/<geometry>``,
``/paths/{proposed,executed}/{left,right}``, ``/keyposes/<k>/...``, ``/rotri/...``,
``/highlights/<a>--<b>/...`` (the plan's final report, ``report_after``, on the timed
trajectory; without one -- an infeasible plan, or a proposal -- ``report_before``),
``/highlights/before/<a>--<b>/...`` (a plan's ``report_before`` beside its
``report_after``, at ``view.q_before``, the IK path its steps index, translucent; only
its witness points when that is unknown).

A page shows the final report: ``/highlights/before`` starts hidden, because the raw
proposal's collisions are not those of the plan drawn. A static page has a checkbox
(:data:`BEFORE_TOGGLE`) that shows the raw proposal's report in place of the final one;
a live server, which does not forward GUI controls, leaves it to the Scene panel's
``highlights/before`` visibility box.
"""

from __future__ import annotations

import json
import logging

import meshcat
import numpy as np

from rotri_exec.ik import tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.viz.animate import animate
from rotri_exec.viz.held import object_trajectories
from rotri_exec.viz.highlights import HIGHLIGHTS, highlight_pairs, pairs_from_report
from rotri_exec.viz.overlays import show_keyposes, show_paths, show_rotri_triangle
from rotri_exec.viz.plan_view import PlanView, from_plan_dict
from rotri_exec.viz.robot import show_robot
from rotri_exec.viz.scene import show_scene
from rotri_exec.viz.viewer import (
    absolute,
    add_checkbox,
    at,
    close_viewer,
    export_html,
    offline_viewer,
)

log = logging.getLogger(__name__)

BEFORE_OPACITY = 0.4  # ghosts of report_before (another configuration than the one shown)
BEFORE_TOGGLE = "raw proposal report"  # the static page's checkbox: report_before in place of report_after
BEFORE = f"{HIGHLIGHTS}/before"


def default_step(view: PlanView) -> int:
    """The first reported collision's step (final report, else the one before), else the last step."""
    report = view.reports.get("after")
    if report is None and view.q_before is view.q:
        report = view.reports.get("before")
    if report is not None:
        hits = [h for h in pairs_from_report(report) if h.step is not None]
        hits.sort(key=lambda h: (h.kind != "collision", h.step))
        if hits:
            return round(min(max(hits[0].step, 0), view.N - 1))
    return view.N - 1


CAMERA_FOV_DEG = 75.0  # meshcat's default perspective camera (vertical field of view)


def set_camera(vis: meshcat.Visualizer, target=(0.3, 0.0, 0.2), eye=(1.05, -0.75, 0.8)) -> None:
    """Look at ``target`` from ``eye`` (world, z up) [m].

    meshcat 0.3.2's orbit controls always look at (and orbit) the three.js origin, so the
    ``/meshcat`` root is shifted by ``-target`` (every node below keeps its world pose
    relative to the root) and the camera is put at ``eye - target``, in three.js's y-up
    frame under ``/Cameras/default/rotated``.
    """
    t = np.asarray(target, float)
    T = np.eye(4)
    T[:3, 3] = -t
    vis.set_transform(T)
    e = np.asarray(eye, float) - t
    absolute(vis, "/Cameras/default").set_transform(np.eye(4))
    absolute(vis, "/Cameras/default/rotated/<object>").set_property("position", [e[0], e[2], -e[1]])


def project(points: np.ndarray, size: tuple[int, int], target=(0.3, 0.0, 0.2), eye=(1.05, -0.75, 0.8),
            fov_deg: float = CAMERA_FOV_DEG) -> np.ndarray:
    """Pixel coordinates (column, row) [N, 2] of world points [N, 3] in a page drawn with
    :func:`set_camera` (same target and eye) and rendered at ``size`` = (width, height)."""
    P = np.atleast_2d(np.asarray(points, float)) - np.asarray(target, float)
    e = np.asarray(eye, float) - np.asarray(target, float)
    f = -e / np.linalg.norm(e)  # forward
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = P - e
    x, y, z = d @ r, d @ u, d @ f
    w, h = size
    k = 1.0 / np.tan(np.radians(fov_deg) / 2.0)
    ndc_x = k * x / z / (w / h)
    ndc_y = k * y / z
    return np.stack([(ndc_x + 1.0) * w / 2.0, (1.0 - ndc_y) * h / 2.0], axis=-1)


def hide_helpers(vis: meshcat.Visualizer, grid: bool = True, axes: bool = True) -> None:
    """Hide meshcat's own grid and world axes (its red x axis would read as a collision)."""
    if grid:
        absolute(vis, "/Grid").set_property("visible", False)
    if axes:
        absolute(vis, "/Axes").set_property("visible", False)


def before_toggle_js(after_keys: list[str]) -> str:
    """The checkbox's callback: checked shows ``/highlights/before`` and hides the final report's
    pairs (``/highlights/<key>``), unchecked the reverse."""
    root = ["meshcat", *HIGHLIGHTS.split("/")]
    keys = json.dumps(list(after_keys))
    return ("(raw) => { const root = " + json.dumps(root) + "; "
            "this.set_property([...root, 'before'], 'visible', raw); "
            "for (const k of " + keys + ") this.set_property([...root, k], 'visible', !raw); "
            "this.set_dirty(); }")


def before_toggle(vis: meshcat.Visualizer, after_keys: list[str]) -> str | None:
    """Hide ``/highlights/before`` and, on a static page, add the :data:`BEFORE_TOGGLE` checkbox
    (unchecked) that swaps it with the final report's pairs ``after_keys``; returns the
    checkbox's name, or None where the viewer has no GUI controls (a live server)."""
    at(vis, BEFORE).set_property("visible", False)
    return BEFORE_TOGGLE if add_checkbox(vis, BEFORE_TOGGLE, before_toggle_js(after_keys), False) else None


def show_plan(vis: meshcat.Visualizer, model: DualArmModel, view: PlanView, step: int | None = None,
              collision: bool = True, playback: bool = True, fps: float = 30.0) -> dict:
    """Draw a plan or a proposal at ``step`` (negative: from the end; None: :func:`default_step`).

    Returns what was drawn: ``step``, ``paths``, ``keyposes``, ``pairs`` (PairHit list, the
    report shown: ``report_after`` where the view has it), ``pairs_before`` (a plan's
    ``report_before``, drawn hidden) with ``toggle`` (the checkbox that shows it, or None),
    ``keyframes``.
    """
    if step is not None and step < 0:  # -1: the last step
        step += view.N
    step = default_step(view) if step is None else int(np.clip(step, 0, view.N - 1))
    hide_helpers(vis)
    set_camera(vis)
    tcp = view.executed_tcp(model)
    obj, holder = object_trajectories(view.scene, tcp, view.gripper)
    show_scene(vis, model, view.scene, poses={n: p[step] for n, p in obj.items()},
               held={n for k, n in enumerate(view.scene.names) if np.any(holder[:, k] >= 0)})
    show_robot(vis, model, view.q[step], collision=collision)
    drawn = {"step": step, "paths": show_paths(vis, view.proposed, tcp if view.kind == "plan" else None)}
    if view.keyposes is not None and len(view.keyposes):
        drawn["keyposes"] = show_keyposes(vis, view.keyposes)
    rotri_object = view.manipulated_object()
    if rotri_object is not None and rotri_object not in obj:
        log.warning("object %r is not in the scene (%s): no RoTri triangle", rotri_object, sorted(obj))
        rotri_object = None
    if rotri_object is not None:
        show_rotri_triangle(vis, tcp[step, 0], tcp[step, 1], obj[rotri_object][step])
    drawn["pairs"] = []
    after, before = view.reports.get("after"), view.reports.get("before")
    obj_before = None
    if view.q_before is view.q:
        obj_before = obj
    elif view.q_before is not None and view.gripper_before is not None:
        obj_before, _ = object_trajectories(view.scene, tcp_poses(model, view.q_before), view.gripper_before)
    if after is not None:
        drawn["pairs"] = highlight_pairs(vis, model, after, view.q, view.scene, obj, prefix=HIGHLIGHTS)
        if before is not None:
            drawn["pairs_before"] = highlight_pairs(vis, model, before, view.q_before, view.scene, obj_before,
                                                    prefix=BEFORE, opacity=BEFORE_OPACITY)
            drawn["toggle"] = before_toggle(vis, [h.key for h in drawn["pairs"]])
    elif before is not None:
        drawn["pairs"] = highlight_pairs(vis, model, before, view.q_before, view.scene, obj_before,
                                         prefix=HIGHLIGHTS)
    if playback and view.N > 1:
        drawn["keyframes"] = animate(vis, model, view, view.scene, collision, rotri_object, fps=fps, step=step)
    return drawn


def export_plan_html(model: DualArmModel, plan, proposal=None, scene=None, path="plan.html", step: int | None = None,
                     fps: float = 30.0):
    """Write the static page of a :class:`rotri_exec.plan.Plan` (or a ``rotri-plan/1`` dict).

    Args:
        model: the dual-arm model.
        plan: the executor's Plan (``to_dict()`` is used) or its dict.
        proposal: the :class:`~rotri_exec.types.Proposal` it was planned from (proposed
            paths, keyposes, object), or None.
        scene: the scene it was planned in (default: the proposal's, else the robot's).
        path: the HTML file to write.

    Returns:
        The path written.
    """
    d = plan.to_dict() if hasattr(plan, "to_dict") else plan
    view = from_plan_dict(d, model, proposal)
    if scene is not None:
        view.scene = scene
    vis = offline_viewer()
    try:
        show_plan(vis, model, view, step=step, fps=fps)
        return export_html(vis, path)
    finally:
        close_viewer(vis)
