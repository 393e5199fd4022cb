"""Meshcat visual debugging: plain functions on one viewer handle (placo's style).

::

    from rotri_exec.viz import offline_viewer, show_robot, show_scene, export_html
    vis = offline_viewer()                      # or server_viewer() for a live page
    show_scene(vis, model)
    show_robot(vis, model, q, collision=True)
    export_html(vis, "out/robot.html")

Nothing in rotri_exec depends on this package; it only reads models, proposals, plans
and reports.
"""

from rotri_exec.viz.animate import animate
from rotri_exec.viz.draw import default_step, export_plan_html, set_camera, show_plan
from rotri_exec.viz.highlights import PairHit, highlight_pairs, pairs_from_report
from rotri_exec.viz.overlays import show_keyposes, show_paths, show_rotri_triangle
from rotri_exec.viz.plan_view import PlanView, from_plan_dict, from_proposal, load_document
from rotri_exec.viz.robot import show_robot
from rotri_exec.viz.scene import show_scene
from rotri_exec.viz.viewer import (
    close_viewer,
    export_html,
    html_nodes,
    offline_viewer,
    scene_nodes,
    scene_paths,
    server_viewer,
)

__all__ = [
    "PairHit",
    "PlanView",
    "animate",
    "close_viewer",
    "default_step",
    "export_html",
    "export_plan_html",
    "from_plan_dict",
    "from_proposal",
    "highlight_pairs",
    "html_nodes",
    "load_document",
    "offline_viewer",
    "pairs_from_report",
    "scene_nodes",
    "scene_paths",
    "server_viewer",
    "set_camera",
    "show_keyposes",
    "show_paths",
    "show_plan",
    "show_robot",
    "show_rotri_triangle",
    "show_scene",
]
