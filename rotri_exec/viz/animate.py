"""Playback of a timed trajectory with meshcat's animation (play / pause / time slider).

Every keyframe is one sample of the trajectory, placed at its own time
(``frame = t * fps``, which three.js turns back into seconds), so playback runs at real
time and the robot, the held objects and the RoTri triangle at a keyframe are exactly
those of that sample. Long trajectories are thinned to about ``fps`` samples per second
(the kept samples are still exact). meshcat's Animations panel has the time scrubber;
a static page also gets a ``step`` slider (0 .. N-1) that seeks to sample k's time.
"""

from __future__ import annotations

import logging

import meshcat
import meshcat.animation as ma
import numpy as np

from rotri_exec.exceptions import InvalidInput
from rotri_exec.ik import tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.state import RobotState
from rotri_exec.types import JointTrajectory, Scene, TimedTrajectory
from rotri_exec.viz.held import default_scene, object_trajectories
from rotri_exec.viz.overlays import rotri_placements
from rotri_exec.viz.placements import write_keyframe
from rotri_exec.viz.plan_view import PlanView
from rotri_exec.viz.robot import robot_placements
from rotri_exec.viz.scene import object_placements
from rotri_exec.viz.viewer import add_step_slider

log = logging.getLogger(__name__)

UNTIMED_DT = 0.05  # [s] between samples of a trajectory without timing


def _arrays(timed) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t [N], q [N, 12], gripper [N, 2]) of a TimedTrajectory, JointTrajectory or PlanView."""
    if isinstance(timed, TimedTrajectory):
        return np.asarray(timed.t, float), timed.q, timed.gripper
    if isinstance(timed, PlanView):
        t = timed.t if timed.t is not None else UNTIMED_DT * np.arange(timed.N)
        return np.asarray(t, float), timed.q, timed.gripper
    if isinstance(timed, JointTrajectory):
        dt = timed.dt if timed.dt is not None else UNTIMED_DT
        return dt * np.arange(len(timed)), timed.q, timed.gripper
    raise InvalidInput("timed", f"expected TimedTrajectory, JointTrajectory or PlanView, got {type(timed).__name__}")


def keyframe_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Sample indices to keep: the first sample at or after each 1/fps tick, plus the last."""
    t = np.asarray(t, float)
    if len(t) == 0:
        raise InvalidInput("t", "empty trajectory")
    if np.any(np.diff(t) <= 0):
        raise InvalidInput("t", "sample times must increase strictly")
    ticks = t[0] + np.arange(0.0, t[-1] - t[0] + 1e-12, 1.0 / fps)
    idx = np.unique(np.minimum(np.searchsorted(t, ticks - 1e-9), len(t) - 1))
    return np.unique(np.append(idx, len(t) - 1))


def animate(vis: meshcat.Visualizer, model: DualArmModel, timed, scene: Scene | None = None,
            collision: bool = True, rotri_object: str | None = None, fps: float = 30.0,
            play: bool = False, repetitions: int = 1, step: int | None = None) -> np.ndarray:
    """Animate the robot (and held objects, RoTri triangle) along a timed trajectory.

    The nodes must have been drawn (``show_robot``, ``show_scene``, ``show_rotri_triangle``):
    animation only moves them.

    Args:
        vis: the viewer handle.
        model: the dual-arm model.
        timed: TimedTrajectory, JointTrajectory (``dt`` or 0.05 s per sample) or PlanView.
        scene: objects (held ones follow their gripper); None: the robot's default.
        collision: animate the collision primitives (True) or the skeleton (False).
        rotri_object: animate ``/rotri`` with this object's pose (None: no triangle).
        fps: keyframes per second (the clip's frame rate).
        play: start playing on load.
        repetitions: loops when playing.
        step: initial value of the page's step slider (static pages only).

    Returns:
        The sample indices used as keyframes.
    """
    if not fps > 0:
        raise InvalidInput("fps", f"must be > 0. Got {fps}")
    t, q, gripper = _arrays(timed)
    if isinstance(timed, PlanView) and scene is None:
        scene = timed.scene
    scene = default_scene(model) if scene is None else scene
    tcp = tcp_poses(model, q)
    obj, _ = object_trajectories(scene, tcp, gripper)
    if rotri_object is not None and rotri_object not in obj:
        raise InvalidInput("rotri_object", f"unknown object {rotri_object!r}; valid: {sorted(obj)}")
    idx = keyframe_indices(t, fps)
    anim = ma.Animation(default_framerate=fps)
    state = RobotState(model)
    for i in idx:
        state.update(q[i])
        placements = robot_placements(model, state, collision)
        placements.update(object_placements({n: p[i] for n, p in obj.items()}))
        if rotri_object is not None:
            placements.update(rotri_placements(tcp[i, 0], tcp[i, 1], obj[rotri_object][i]))
        with anim.at_frame(vis, float((t[i] - t[0]) * fps)) as frame:
            write_keyframe(frame, placements)
    vis.set_animation(anim, play=play, repetitions=repetitions)
    add_step_slider(vis, t - t[0], value=0 if step is None else int(step))
    log.info("animation: %d keyframes over %.2f s", len(idx), t[-1] - t[0])
    return idx
