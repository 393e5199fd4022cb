"""The policy's :class:`~policy.inference.Observation` of a live task world.

Same rig, crop, cloud size and F0 rule as the demonstrations (:mod:`rotri_exec.tasks.recording`):
the default cameras render the world, the fused cloud is cropped to the workspace and
``n_points`` are drawn; F0 is drawn once, at the first decision, from the mask of the task's
first primary body; R0 holds the RoTri vector of every scene part at the first decision
(sorted part names, as :func:`policy.data.read_episode_arrays` builds it from an episode);
R_cur is the measured RoTri of the manipulated body now, its quaternions kept
sign-continuous from decision to decision (training makes them continuous along an episode).
"""

from __future__ import annotations

import numpy as np

from policy.evaluation.object_views import view_points
from policy.inference import Observation
from rotri_exec.ik import tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.rotri import normalize_rotri, rotri_vector
from rotri_exec.spatial import pose_mul
from rotri_exec.tasks.base import TaskInstance
from rotri_exec.tasks.observations import initial_object_points, point_cloud
from rotri_exec.tasks.recording import RecordConfig
from rotri_exec.tasks.render import SceneRenderer
from rotri_exec.types import RobotStateIn


def world_parts(world) -> list:
    """(name, shape, world pose [7], colour) of every part of the world's bodies."""
    return [(p.name, p.shape, pose_mul(b.pose, p.offset), p.color)
            for b in world.bodies.values() for p in b.parts]


def continue_signs(r: np.ndarray, prev: np.ndarray | None) -> np.ndarray:
    """[21] RoTri with each quaternion's sign chosen closest to ``prev`` (canonical when None)."""
    r = normalize_rotri(r) if prev is None else np.array(r, float, copy=True)
    if prev is not None:
        for k in range(3):
            s = slice(7 * k + 3, 7 * k + 7)
            if np.dot(r[s], prev[s]) < 0:
                r[s] = -r[s]
    return r


class WorldObserver:
    """Renders observations of one episode (F0 / R0 fixed at the first call).

    Args:
        model: the dual-arm model.
        instance: the task instance (part names for the segmentation ids; its seed seeds the draws).
        body: the manipulated body (default: the task's first primary body, set by the caller).
        record: the recorder's configuration (cameras, cloud size, crop, F0 size).
        arm_bodies: (left, right) bodies whose F0 the observation carries as ``arm_f0`` (drawn at
            the first call like F0; the body's own F0 where it is ``body``), or None.
        arm_views: per arm ``"first"`` (that F0 at every decision) or ``"current"`` (the body's
            points drawn again from each observation's frames, :mod:`.object_views`).
    """

    def __init__(self, model: DualArmModel, instance: TaskInstance, body: str,
                 record: RecordConfig | None = None, arm_bodies: tuple[str, str] | None = None,
                 arm_views: tuple[str, str] | None = None):
        self.model, self.inst, self.body, self.arm_bodies = model, instance, body, arm_bodies
        self.arm_views = tuple(arm_views or ("first", "first"))
        self.view_rng = np.random.default_rng([instance.seed, 13])
        self.arm_f0: np.ndarray | None = None  # [2, n_f0, 3]
        self.cfg = record or RecordConfig()
        self.part_names = tuple(sorted(p.name for b in instance.bodies.values() for p in b.parts))
        self.renderer = SceneRenderer(model, self.part_names)
        self.rng = np.random.default_rng([instance.seed, 7])
        self.f0: np.ndarray | None = None  # [n_f0, 3]
        self.r0: np.ndarray | None = None  # [M, 21]
        self._prev: np.ndarray | None = None

    def _ids(self, world, body: str) -> list[int]:
        """Segmentation ids of a body's parts."""
        return [self.renderer.seg_ids[p.name] for p in world.bodies[body].parts]

    def observe(self, world, q: np.ndarray, gripper: np.ndarray, scene=None, obj: str | None = None) -> Observation:
        """Observation at joints q [12] and gripper openness [2] of the world now."""
        c = self.cfg
        tcp = tcp_poses(self.model, np.asarray(q, float)[None])[0]  # [2, 7]
        frames = self.renderer.render_all(c.cameras, q, tcp, world_parts(world))
        xyz, rgb, _, _ = point_cloud(c.cameras, frames, c.n_points, self.rng, c.workspace)
        if self.f0 is None:
            self.f0, _ = initial_object_points(c.cameras, frames, self._ids(world, self.body), c.n_f0, self.rng,
                                               c.workspace)
            if self.arm_bodies is not None:
                self.arm_f0 = np.stack([self.f0 if b == self.body else initial_object_points(
                    c.cameras, frames, self._ids(world, b), c.n_f0, self.rng, c.workspace)[0]
                    for b in self.arm_bodies])
            poses = {n: P for n, _, P, _ in world_parts(world)}
            self.r0 = np.stack([rotri_vector(tcp[0], tcp[1], poses[n]) for n in self.part_names])
        elif self.arm_bodies is not None:
            for a, (b, v) in enumerate(zip(self.arm_bodies, self.arm_views)):
                if v == "current":
                    self.arm_f0 = self.arm_f0.copy()
                    self.arm_f0[a] = view_points(c.cameras, frames, self._ids(world, b), c.n_f0, self.view_rng,
                                                 c.workspace, previous=self.arm_f0[a])
        cur = continue_signs(rotri_vector(tcp[0], tcp[1], world.bodies[self.body].pose), self._prev)
        self._prev = cur
        return Observation.create(xyz, world_instruction(self.inst), RobotStateIn.create(q, gripper), tcp, self.f0,
                                  self.r0, colors=rgb.astype(np.float64) / 255.0, rotri=cur, object=obj, scene=scene,
                                  arm_f0=self.arm_f0)


def world_instruction(inst: TaskInstance) -> str:
    return inst.instruction
