"""Nearest collision pairs of a configuration and the gradients of their distances.

One interface ``nearest_pairs(q [12], held, threshold) -> list[pair]`` (and its batched
``nearest_pairs_batch``, ``min_distances_batch``, ``segment_motion``), where each pair carries
``name_a, name_b, frame_a, frame_b, distance, point_a, point_b, normal, allowance`` (points in the
world, normal from a to b, frame = Pinocchio frame id carrying the geometry or None for
world-fixed geometry; allowance: how far the pair may penetrate, the allowed touch of a hand on
the object it is about to grasp). Every source asks the one
:class:`~rotri_exec.geometry.world.CollisionWorld` of its scene (its layouts, disabled pairs,
held and carried objects, Coal witnesses):

* :class:`WorldProximity`: the pairs of a CollisionWorld (robot, table, scene and held objects);
* :class:`RobotProximity`: the same over the model alone (both arms and the table), with the
  per-pair distances and lower bounds the tests and the swept certificate read;
* :class:`~rotri_exec.projection.kernel_proximity.KernelProximity`: the same pairs from the
  world's compiled kernel, batched (what the projector uses when the kernel is available).

The gradient of a signed distance d (positive = free) is
``grad d = n^T (J_p(b) - J_p(a))`` with the point Jacobian
``J_p = J_lin(f) - [p - o_f]_x J_ang(f)`` (``getFrameJacobian``, LOCAL_WORLD_ALIGNED).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from rotri_exec.geometry.config import GeometryConfig
from rotri_exec.geometry.world import CollisionWorld, PairProximity, _holding_key
from rotri_exec.model import DualArmModel
from rotri_exec.projection.linear import skew
from rotri_exec.types import ARMS

Proximity = PairProximity  # one close pair: the collision world's own record


class WorldProximity:
    """The close pairs of a :class:`~rotri_exec.geometry.world.CollisionWorld`.

    ``held`` (per configuration, or one for all) is a held dict as
    :func:`rotri_exec.projection.holds.held_per_step` writes them: the arms' holds and
    optionally ``"carried"`` and ``"approach"``.
    """

    def __init__(self, world: CollisionWorld):
        self.world = world
        self.arm_kinematics = [world.fk.kin[a] for a in ARMS]

    def segment_motion(self, Q: np.ndarray) -> np.ndarray:
        """[N-1] bound on the relative motion of any two points along each segment of Q [m]."""
        return self.world.segment_motion(Q)

    def nearest_pairs(self, q: np.ndarray, held=None, threshold: float = np.inf) -> list[PairProximity]:
        held = held or {}
        return self.world.nearest_pairs(q, held={a: held.get(a) for a in ARMS}, threshold=threshold,
                                        carried=held.get("carried") or None, approach=held.get("approach") or None)

    def nearest_pairs_batch(self, Q: np.ndarray, held=None, threshold: float = np.inf) -> list[list[PairProximity]]:
        """:meth:`nearest_pairs` for every row of Q [N, 12]; ``held``: None or one held dict per row."""
        return self.world.nearest_pairs_batch(Q, held, threshold)

    def min_distances_batch(self, Q: np.ndarray, held=None, threshold: float = np.inf) -> np.ndarray:
        """[N] smallest pair distance per configuration: exact below ``threshold``, else ``threshold``
        (the world's per-group minima, the rows of one holding state at once)."""
        Q = np.atleast_2d(np.asarray(Q, float))
        rows: dict = {}
        for n in range(len(Q)):
            h = None if held is None else held[n]
            rows.setdefault(_holding_key(h), (h or {}, []))[1].append(n)
        out = np.empty(len(Q))
        for h, idx in rows.values():
            out[idx] = self.world.min_distances(Q[idx], {a: h.get(a) for a in ARMS}, carried=h.get("carried") or None)
        return np.minimum(out, float(threshold))


class RobotProximity(WorldProximity):
    """The model's own collision pairs (self, inter-arm, table): a collision world without a scene.

    ``distances`` and ``lower_bounds`` index the pairs as the model does (``model.pair_names``).
    """

    def __init__(self, model: DualArmModel, config: GeometryConfig | None = None):
        super().__init__(CollisionWorld(model, None, config or GeometryConfig()))
        self.model = model
        self._layout = self.world.layout()

    def centers(self, Q: np.ndarray) -> np.ndarray:
        """[N, G] world centres of every geometry object for configurations Q [N, 12]."""
        W = self.world.fk.joints(np.atleast_2d(np.asarray(Q, float)))
        lay = self._layout
        return (W[:, lay.joint, :, :3] @ lay.local[None, :, :, 3:4])[..., 0] + W[:, lay.joint, :, 3]

    def lower_bounds(self, Q: np.ndarray) -> np.ndarray:
        """[N, P] lower bounds of the pair distances (bounding spheres; point-box for the table)."""
        return self.world.lower_bounds(Q, self._layout)

    def distances(self, q: np.ndarray, threshold: float = np.inf) -> np.ndarray:
        """[P] signed distances at q [m]: exact where below ``threshold``, else a lower bound."""
        return self.world.pair_distances(q, self._layout, threshold)


def make_proximity(model: DualArmModel, scene=None, check_config=None, robot: RobotProximity | None = None,
                   world: CollisionWorld | None = None):
    """The proximity of a scene: ``world``'s when given; a :class:`RobotProximity` (``robot``,
    or a new one) without scene objects; else a :class:`WorldProximity` over a new collision
    world of the scene (``check_config``: a GeometryConfig, or a CheckConfig carrying its fields)."""
    if world is not None:
        return WorldProximity(world)
    if scene is None or not scene.objects:
        return robot or RobotProximity(model)
    return WorldProximity(CollisionWorld(model, scene, check_config or GeometryConfig()))


def point_jacobian(model: pin.Model, data: pin.Data, frame: int | None, p: np.ndarray) -> np.ndarray:
    """[3, nv] Jacobian of the world point p rigidly attached to ``frame`` (zeros for None).

    ``data`` must hold joint Jacobians and frame placements of the configuration.
    """
    if frame is None:
        return np.zeros((3, model.nv))
    J = pin.getFrameJacobian(model, data, int(frame), pin.LOCAL_WORLD_ALIGNED)
    r = np.asarray(p) - data.oMf[int(frame)].translation
    return J[:3] - skew(r) @ J[3:]


def distance_gradient(model: pin.Model, data: pin.Data, pair) -> np.ndarray:
    """[nv] gradient of the pair's signed distance: n^T (J_p(b) - J_p(a))."""
    n = np.asarray(pair.normal)
    return n @ (point_jacobian(model, data, pair.frame_b, pair.point_b)
                - point_jacobian(model, data, pair.frame_a, pair.point_a))
