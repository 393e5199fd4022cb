"""Node placements shared by static drawing and animation.

A layer (robot, objects, RoTri triangle) computes ``{path: placement}`` for one step; a
placement is a 4x4 rigid transform, or ``(4x4, scale[3])`` for nodes that stretch (rods
between two moving points). :func:`apply_placements` sets them on a viewer; animation
writes the same dict into each keyframe, so the two can never disagree.
"""

from __future__ import annotations

import meshcat
import numpy as np

from rotri_exec.viz.viewer import at

Placement = np.ndarray | tuple  # 4x4, or (4x4, scale [3])
Placements = dict  # path -> Placement


def split(p: Placement) -> tuple[np.ndarray, np.ndarray | None]:
    if isinstance(p, tuple):
        return np.asarray(p[0], float), np.asarray(p[1], float)
    return np.asarray(p, float), None


def matrix(p: Placement) -> np.ndarray:
    """One 4x4 ``T @ diag(scale, 1)``: three.js decomposes it exactly (no shear)."""
    T, scale = split(p)
    if scale is None:
        return T
    return T @ np.diag([*scale, 1.0])


def apply_placements(vis: meshcat.Visualizer, placements: Placements) -> None:
    """Set each node's transform (scale folded in: a static page replays properties
    before transforms, so a separate ``scale`` property would be reset)."""
    for path, p in placements.items():
        at(vis, path).set_transform(matrix(p))


def write_keyframe(frame_vis, placements: Placements) -> None:
    """Write placements into one frame of a ``meshcat.animation.Animation``."""
    for path, p in placements.items():
        T, scale = split(p)
        node = frame_vis[path]
        node.set_transform(T)
        if scale is not None:
            node.set_property("scale", "vector3", [float(s) for s in scale])
