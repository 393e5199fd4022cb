"""State validity for planning: joint limits and collisions with a margin, and the
closure of a bimanual hold (the right arm derived from the left through IK).

Robot-robot and robot-table pairs go through Pinocchio's C++ broadphase
(``computeCollisions`` with a dynamic AABB tree and every request's
``security_margin`` set to the margin: a pair closer than the margin collides);
scene and held objects through the checks' ``CollisionWorld`` when a scene is given.
"""

from __future__ import annotations

import logging

import numpy as np
import pinocchio as pin

from rotri_exec.ik import IKConfig, IKStatus, TrajectoryIK
from rotri_exec.model import DualArmModel

log = logging.getLogger(__name__)


def _world(model: DualArmModel, scene, check_config):
    if scene is None or (not scene.objects):
        return None
    try:
        from rotri_exec.checks import CheckConfig, CollisionWorld
    except ImportError:
        log.warning("rotri_exec.checks is not available: scene objects are ignored while planning")
        return None
    return CollisionWorld(model, scene, check_config or CheckConfig())


class StateValidity:
    """``validity(q [12]) -> bool``: inside the limits and no pair closer than ``margin``.

    Args:
        model: the dual-arm model.
        margin: clearance required of every pair [m].
        scene: objects (checked through the checks' CollisionWorld).
        held: ``{"left": (name, T_tcp_obj) | None, "right": ...}`` held objects.
    """

    def __init__(self, model: DualArmModel, margin: float, scene=None, held=None, check_config=None):
        self.model = model
        self.margin = margin
        self.data = model.model.createData()
        self.geom_data = pin.GeometryData(model.geom_model)
        for r in self.geom_data.collisionRequests:
            r.security_margin = margin
        self.manager = pin.BroadPhaseManager_DynamicAABBTreeCollisionManager(
            model.model, model.geom_model, self.geom_data)
        self.world = _world(model, scene, check_config)
        self.held = held or {"left": None, "right": None}
        self.calls = 0
        self._lower, self._upper = model.lower, model.upper

    def __call__(self, q: np.ndarray) -> bool:
        self.calls += 1
        q = np.asarray(q, float)
        if not ((q >= self._lower).all() and (q <= self._upper).all()):
            return False
        if pin.computeCollisions(self.model.model, self.data, self.manager, q, True):
            return False
        if self.world is not None and self.world.nearest_pairs(q, held=self.held, threshold=self.margin):
            return False
        return True


class HoldClosure:
    """The right arm of a bimanual hold, derived from the left through the closure.

    ``T_right = T_left @ T_lr0``; the right joints come from IK (no random restarts),
    warm-started from the previous solution so that a path stays on one IK branch.
    """

    def __init__(self, model: DualArmModel, T_lr0: np.ndarray, q_right_seed: np.ndarray):
        self.model = model
        self.T_lr0 = np.asarray(T_lr0, float)
        self.ik = TrajectoryIK(model, IKConfig(restarts=0))
        self.seed = np.asarray(q_right_seed, float)
        self.data = model.model.createData()
        self._fl = model.tcp_frame_ids[0]

    def left_tcp(self, q_left: np.ndarray) -> np.ndarray:
        q = np.concatenate([q_left, self.seed])
        pin.framesForwardKinematics(self.model.model, self.data, q)
        return self.data.oMf[self._fl].homogeneous

    def right(self, q_left: np.ndarray, seed: np.ndarray | None = None) -> np.ndarray | None:
        """[6] right joints closing the chain for the left joints, or None."""
        from rotri_exec.spatial import matrix_to_pose

        T_r = self.left_tcp(q_left) @ self.T_lr0
        q, status, _, _ = self.ik.solve_pose("right", matrix_to_pose(T_r), self.seed if seed is None else seed)
        return q if status == IKStatus.SUCCESS else None

    def full(self, q_left: np.ndarray, seed: np.ndarray | None = None) -> np.ndarray | None:
        qr = self.right(q_left, seed)
        return None if qr is None else np.concatenate([q_left, qr])
