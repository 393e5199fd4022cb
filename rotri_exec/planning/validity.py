"""State validity for planning: joint limits and collisions with a clearance, and the
closure of a bimanual hold (the right arm derived from the left through IK).

Collisions are the :class:`~rotri_exec.geometry.world.CollisionWorld`'s (the checker's and the
projection's world: its layout of the holding state, its disabled pairs, held and carried objects),
asked one configuration at a time: the compiled kernel stops at the first pair closer than its
margin (the clearance for the robot's own pairs and the table, 0 for pairs with scene objects).
"""

from __future__ import annotations

import logging

import numpy as np
import pinocchio as pin

from rotri_exec.geometry.config import GeometryConfig
from rotri_exec.geometry.sets import GROUP_ID
from rotri_exec.geometry.world import CollisionWorld
from rotri_exec.ik import IKConfig, IKStatus, TrajectoryIK
from rotri_exec.model import DualArmModel
from rotri_exec.spatial import matrix_to_pose
from rotri_exec.types import ARMS

log = logging.getLogger(__name__)

# pairs that keep the planner's clearance: the robot's own and the table (the others, with scene
# objects, may touch: touching an object is what a grasp does; penetrating it is invalid)
_CLEARANCE_GROUPS = np.array([GROUP_ID[g] for g in ("self_left", "self_right", "inter_arm", "table")])


class StateValidity:
    """``validity(q [12]) -> bool``: inside the limits and no pair closer than its margin.

    Pairs and attachments are the collision world's layout of the holding state: ``held``:
    ``{"left": (name, T_tcp_obj) | None, ...}`` attached to their holder's TCP, ``carried``
    (``{name: (carrier, T_carrier_obj)}``, a carrier that is held) to their carrier's; a margin per
    pair, ``clearance`` for the robot's own pairs and the table, 0 for pairs with scene objects.

    Args:
        world: the collision world of ``scene`` to ask (default: a new one, with ``check_config``).
    """

    def __init__(self, model: DualArmModel, clearance: float, scene=None, held=None, check_config=None,
                 carried=None, world: CollisionWorld | None = None):
        self.model = model
        self.clearance = float(clearance)
        self.world = world or CollisionWorld(model, scene, check_config or GeometryConfig())
        held = {a: (held or {}).get(a) for a in ARMS}
        holding = {h[0] for h in held.values() if h is not None}
        carried = {n: c for n, c in (carried or {}).items() if c[0] in holding and n not in holding}
        self.layout = self.world.layout(held, None, carried or None)
        self.margins = np.where(np.isin(self.layout.group, _CLEARANCE_GROUPS), self.clearance, 0.0)
        self.calls = 0
        self._lower, self._upper = model.lower, model.upper

    def allow_contacts_at(self, q: np.ndarray, floor: float) -> bool:
        """Lower the margin of every pair closer than its margin at ``q`` [12] to its distance
        there (less 0.1 mm), so that a path may start (or end) where the robot already is, within
        the padding or in a shallow contact, and not come closer; False (nothing changed) when a
        pair at q penetrates deeper than ``floor`` [m]. The planner's path is re-checked by the
        feasibility checker, which alone decides what is a collision."""
        if not len(self.margins):
            return True
        pairs, d = self.world.distances_below(q, self.layout, float(self.margins.max()))
        close = d < self.margins[pairs]
        if np.any(d[close] < -floor):
            return False
        for p, dp in zip(pairs[close], d[close]):
            log.debug("planning: pair %d starts at %.2f mm (margin %.1f mm): margin lowered", p, 1e3 * dp,
                      1e3 * self.margins[p])
            self.margins[p] = float(dp) - 1e-4
        return True

    def __call__(self, q: np.ndarray) -> bool:
        self.calls += 1
        q = np.asarray(q, float)
        if not ((q >= self._lower).all() and (q <= self._upper).all()):
            return False
        return not self.world.closer_than(q, self.layout, self.margins)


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
        T_r = self.left_tcp(q_left) @ self.T_lr0
        q, status, _, _ = self.ik.solve_pose("right", matrix_to_pose(T_r), self.seed if seed is None else seed)
        return q if status == IKStatus.SUCCESS else None

    def full(self, q_left: np.ndarray, seed: np.ndarray | None = None) -> np.ndarray | None:
        qr = self.right(q_left, seed)
        return None if qr is None else np.concatenate([q_left, qr])
