"""Per-use kinematic state of the dual-arm model (pink's ``Configuration`` pattern).

``RobotState.update(q)`` runs forward kinematics, frame placements, joint Jacobians and
geometry placements once; readers take the state, never a bare q plus a ``pin.Data``
that they might forget to update.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from rotri_exec.model import DualArmModel
from rotri_exec.spatial import matrix_to_pose
from rotri_exec.types import as_array


class RobotState:
    """Kinematics of one configuration of a :class:`DualArmModel`.

    Args:
        model: the immutable model.
        q: [12] joint configuration [rad]; default: the scene's home.
    """

    def __init__(self, model: DualArmModel, q: np.ndarray | None = None):
        self.model = model
        self.data = model.model.createData()
        self.geom_data = pin.GeometryData(model.geom_model)
        self._q = np.zeros(model.model.nq)
        self.update(model.home if q is None else q)

    @property
    def q(self) -> np.ndarray:
        return self._q.copy()

    def update(self, q: np.ndarray) -> "RobotState":
        """Set the configuration and recompute FK, frames, Jacobians and geometry."""
        q = as_array(q, "q", (self.model.model.nq,))
        self._q = q
        m, d = self.model.model, self.data
        pin.computeJointJacobians(m, d, q)  # also runs forward kinematics
        pin.updateFramePlacements(m, d)
        pin.updateGeometryPlacements(m, d, self.model.geom_model, self.geom_data)
        return self

    def frame_placement(self, name: str) -> np.ndarray:
        """4x4 world placement of a frame."""
        return self.data.oMf[self.model.frame_id(name)].homogeneous.copy()

    def frame_pose(self, name: str) -> np.ndarray:
        """[7] world pose of a frame."""
        return matrix_to_pose(self.frame_placement(name))

    def frame_jacobian(self, name: str, reference=pin.LOCAL_WORLD_ALIGNED) -> np.ndarray:
        """[6, 12] frame Jacobian (rows linear, angular) in the given reference frame."""
        return pin.getFrameJacobian(self.model.model, self.data, self.model.frame_id(name), reference)

    def tcp_poses(self) -> np.ndarray:
        """[2, 7] world TCP poses (left, right)."""
        return np.stack([matrix_to_pose(self.data.oMf[f].homogeneous) for f in self.model.tcp_frame_ids])

    def tcp_jacobians(self) -> np.ndarray:
        """[2, 6, 12] world-aligned TCP Jacobians (left, right)."""
        return np.stack([pin.getFrameJacobian(self.model.model, self.data, f, pin.LOCAL_WORLD_ALIGNED)
                         for f in self.model.tcp_frame_ids])

    def geometry_placement(self, index: int) -> np.ndarray:
        return self.geom_data.oMg[int(index)].homogeneous.copy()

    def compute_distances(self) -> np.ndarray:
        """[P] signed distances of every collision pair (positive = free) [m]."""
        pin.computeDistances(self.model.geom_model, self.geom_data)
        return np.array([r.min_distance for r in self.geom_data.distanceResults])

    def within_limits(self, tol: float = 0.0) -> bool:
        return bool(self.model.within_limits(self._q, tol))
