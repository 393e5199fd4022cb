"""The table and the scene objects in meshcat.

Scene tree: ``/scene/table`` (the robot's table, from its geometry model) and
``/scene/objects/<name>`` (one node per scene object, its transform the object's world
pose; a held object's node moves in :func:`rotri_exec.viz.animate`).
"""

from __future__ import annotations

import meshcat
import numpy as np

from rotri_exec.model import TABLE, DualArmModel
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.types import Scene
from rotri_exec.viz.held import default_scene
from rotri_exec.viz.placements import Placements, apply_placements
from rotri_exec.viz.shapes import COLORS, coal_geometry, material, shape_geometry
from rotri_exec.viz.viewer import at

SCENE = "scene"


def object_placements(poses: dict[str, np.ndarray], prefix: str = SCENE) -> Placements:
    """{name: [7] world pose} -> placements of the ``/scene/objects/<name>`` nodes."""
    return {f"{prefix}/objects/{n}": pose_to_matrix(np.asarray(p, float)) for n, p in poses.items()}


def show_scene(vis: meshcat.Visualizer, model: DualArmModel, scene: Scene | None = None,
               poses: dict[str, np.ndarray] | None = None, held: set[str] = frozenset(),
               prefix: str = SCENE) -> Scene:
    """Draw the table and the scene objects.

    Args:
        vis: the viewer handle.
        model: the dual-arm model (its table).
        scene: objects to draw; None: the robot's default scene.
        poses: optional {name: [7]} world poses overriding the scene's start poses.
        held: names drawn in the "held" colour.
        prefix: tree path (``scene``).

    Returns:
        The scene that was drawn.
    """
    scene = default_scene(model) if scene is None else scene
    at(vis, prefix).delete()
    geoms = model.geom_model.geometryObjects
    for i in range(model.n_robot_geoms, len(geoms)):
        g = geoms[i]
        if g.name != TABLE:
            continue
        geom, offset = coal_geometry(g.geometry)
        node = at(vis, f"{prefix}/table")
        node.set_object(geom, material(COLORS["table"]))
        node.set_transform(g.placement.homogeneous @ offset)
    for o in scene.objects:
        geom, offset = shape_geometry(o.shape)
        node = at(vis, f"{prefix}/objects/{o.name}")
        color = COLORS["held"] if o.name in held else COLORS["object"]
        if np.allclose(offset, np.eye(4)):
            node.set_object(geom, material(color))
        else:
            node["shape"].set_object(geom, material(color))
            node["shape"].set_transform(offset)
    start = {o.name: o.pose for o in scene.objects}
    start.update(poses or {})
    apply_placements(vis, object_placements(start, prefix))
    return scene
