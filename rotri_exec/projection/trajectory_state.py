"""Kinematics of a whole joint trajectory at the current SQP linearisation point.

``TrajectoryState.update(q)`` computes, once per SQP iteration, every step's TCP
placements and world-aligned TCP Jacobians and, at every collision sample, the pairs
closer than the trigger distance with their distance gradients. Constraints and costs
read the state; none of them touches Pinocchio data (pink's ``Configuration``).

A collision sample is a configuration on the segment between steps ``t0`` and ``t1``:
``q_s = (1 - alpha) q[t0] + alpha q[t1]`` (waypoints are ``alpha = 0``, ``t0 = t1``), so a
collision between two waypoints (found by the swept check) is linearised where it
happens and its row acts on both neighbouring steps.

Only the steps in ``active`` are QP variables: every term builds its matrices over those
steps' columns alone (:meth:`TrajectoryState.offsets`), so a QP's size follows the
stretch that needs fixing, not the trajectory's length. Extra (segment) samples are
evaluated in chunks of :data:`CHUNK` configurations, with the deadline checked between
chunks, and only those with a pair under the trigger are kept (the others give no row).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from rotri_exec.budget import NEVER
from rotri_exec.kinematics import ArmKinematics
from rotri_exec.model import DualArmModel
from rotri_exec.projection.proximity import distance_gradient
from rotri_exec.types import NQ

CHUNK = 2048  # collision samples evaluated at once (bounds the broadphase's arrays)


class SampleRows:
    """Close pairs at one collision sample; distance gradients computed on first use.

    Attributes:
        t0, t1, alpha: the sample is ``(1 - alpha) q[t0] + alpha q[t1]``.
        distance: [k] signed distances plus each pair's allowance [m] (the room left before
            a collision: an allowed touch counts from its allowed depth); pairs: k (name_a, name_b).
        gradient: [k, 12] d distance / d q_s (lazy: only an iteration that solves a QP
            needs it).
    """

    def __init__(self, t0: int, t1: int, alpha: float, q: np.ndarray, proximities: list, state):
        self.t0, self.t1, self.alpha = t0, t1, alpha
        self.q = q
        self.proximities = proximities
        if hasattr(proximities, "keys"):  # a PairSet (kernel_proximity): arrays already, names on first use
            self.distance = proximities.distance + proximities.allowance
            self._pairs = None
        else:
            self.distance = np.array([p.distance + getattr(p, "allowance", 0.0) for p in proximities], float)
            self._pairs = tuple((p.name_a, p.name_b) for p in proximities)
        self._state = state
        self._gradient = None

    @property
    def pairs(self) -> tuple:
        """k (name_a, name_b)."""
        if self._pairs is None:
            self._pairs = self.proximities.names
        return self._pairs

    @property
    def gradient(self) -> np.ndarray:
        if self._gradient is None:
            batch = getattr(self._state.proximity, "pair_gradients", None)
            if self.proximities and batch is not None:
                self._gradient = batch(list(self.proximities))
            elif self.proximities:
                st = self._state
                st._kinematics(self.q)
                self._gradient = np.array([distance_gradient(st.model.model, st.data, p)
                                           for p in self.proximities])
            else:
                self._gradient = np.zeros((0, NQ))
        return self._gradient


class TrajectoryState:
    """Per-step kinematics of q [T, 12] and the close pairs at the collision samples.

    Args:
        model: the dual-arm model.
        proximity: object with ``nearest_pairs(q, held, threshold)`` (see proximity.py).
        trigger: pairs closer than this are reported [m].
        held: optional per-step held-object dicts (``held[t]`` -> {"left": ..., "right": ...}).
        deadline: :class:`~rotri_exec.budget.Deadline` checked between chunks of samples
            (stage ``projection``).
    """

    def __init__(self, model: DualArmModel, proximity, trigger: float, held=None, deadline=NEVER):
        self.deadline = deadline
        self.model = model
        self.proximity = proximity
        self.trigger = trigger
        self.held = held
        self.data = model.model.createData()
        self.q = np.zeros((0, NQ))
        self.tcp = np.zeros((0, 2, 4, 4))  # [T, 2, 4, 4] world
        self.tcp_jacobian = np.zeros((0, 2, 6, NQ))  # [T, 2, 6, 12] rows v, w (world-aligned)
        self.samples: list[SampleRows] = []
        self.active: np.ndarray | None = None  # [T] bool: steps that are QP variables (None: all)
        kin = getattr(proximity, "arm_kinematics", None)
        if kin is None:
            kin = [ArmKinematics(base=model.base_placements[a]) for a in ("left", "right")]
        self._kin = kin

    @property
    def T(self) -> int:
        return len(self.q)

    @property
    def steps(self) -> np.ndarray:
        """Indices of the steps that are QP variables (all when ``active`` is None)."""
        return np.arange(self.T) if self.active is None else np.flatnonzero(self.active)

    @property
    def n(self) -> int:
        """Number of QP variables (12 per variable step)."""
        return NQ * (self.T if self.active is None else int(np.count_nonzero(self.active)))

    def offsets(self) -> np.ndarray:
        """[T] column of each step's first joint in the QP variables (-1: a fixed step)."""
        out = np.full(self.T, -1, np.int64)
        st = self.steps
        out[st] = NQ * np.arange(len(st))
        return out

    def _kinematics(self, q: np.ndarray) -> None:
        pin.computeJointJacobians(self.model.model, self.data, q)
        pin.updateFramePlacements(self.model.model, self.data)

    def _batch_rows(self, t0s, t1s, alphas, Q: np.ndarray, keep_empty: bool = True) -> list[SampleRows]:
        out: list[SampleRows] = []
        for a in range(0, len(Q), CHUNK):
            self.deadline.check("projection")
            sl = slice(a, a + CHUNK)
            out.extend(self._chunk_rows(t0s[sl], t1s[sl], alphas[sl], Q[sl], keep_empty))
        return out

    def _chunk_rows(self, t0s, t1s, alphas, Q: np.ndarray, keep_empty: bool = True) -> list[SampleRows]:
        if hasattr(self.proximity, "nearest_pairs_batch"):
            held = None if self.held is None else [self.held[t] for t in t0s]
            all_pairs = self.proximity.nearest_pairs_batch(Q, held, self.trigger)
        else:
            all_pairs = [self.proximity.nearest_pairs(q, None if self.held is None else self.held[t], self.trigger)
                         for t, q in zip(t0s, Q)]
        return [SampleRows(int(t0), int(t1), float(a), q, pairs, self)
                for t0, t1, a, q, pairs in zip(t0s, t1s, alphas, Q, all_pairs) if keep_empty or len(pairs)]

    def update(self, q: np.ndarray, extra_samples=()) -> TrajectoryState:
        """Linearise at q [T, 12] (waypoints), plus ``extra_samples`` (see :meth:`add_samples`)."""
        self.q = np.array(q, float)
        T = len(self.q)
        tcp = np.zeros((T, 2, 4, 4))
        J = np.zeros((T, 2, 6, NQ))
        for a, kin in enumerate(self._kin):
            sl = slice(6 * a, 6 * a + 6)
            R, p, Jl = kin.jacobian_fast(self.q[:, sl])  # world (the base is in kin)
            tcp[:, a, :3, :3] = R
            tcp[:, a, :3, 3] = p
            tcp[:, a, 3, 3] = 1.0
            J[:, a, :, sl] = Jl
        t = np.arange(T)
        self.tcp, self.tcp_jacobian = tcp, J
        self.samples = self._batch_rows(t, t, np.zeros(T), self.q)
        return self.add_samples(extra_samples)

    def add_samples(self, extra_samples) -> TrajectoryState:
        """Add collision samples (t, alpha) on the segments t -> t+1 of the current q (only
        those with a pair under the trigger are kept)."""
        if len(extra_samples) == 0:
            return self
        T = self.T
        t0 = np.array([int(t) for t, _ in extra_samples])
        a = np.array([float(al) for _, al in extra_samples])
        t1 = np.minimum(t0 + 1, T - 1)
        Q = (1.0 - a)[:, None] * self.q[t0] + a[:, None] * self.q[t1]
        self.samples.extend(self._batch_rows(t0, t1, a, Q, keep_empty=False))
        return self

    def pair_gradients(self, items) -> np.ndarray:
        """[m, 12] distance gradients of the pairs ``(sample, k)``: in one batch when the
        proximity source has ``pair_gradients`` (only these pairs' witness points are computed),
        else each sample's :attr:`SampleRows.gradient` row."""
        batch = getattr(self.proximity, "pair_gradients", None)
        if batch is not None:
            return batch([s.proximities[k] for s, k in items]).reshape(-1, NQ)
        return np.array([s.gradient[k] for s, k in items], float).reshape(-1, NQ)

    def waypoint_distances(self) -> np.ndarray:
        """[T] smallest distance at each waypoint (the trigger where no pair is under it)."""
        return np.array([s.distance.min() if len(s.distance) else self.trigger for s in self.samples[:self.T]])

    def is_active(self, t: int) -> bool:
        """Whether step t is a QP variable (rows touching only fixed steps may be skipped)."""
        return self.active is None or bool(self.active[t])

    def min_distance(self) -> float:
        """Smallest distance over all samples (inf when no pair is under the trigger)."""
        ds = [s.distance.min() for s in self.samples if len(s.distance)]
        return float(min(ds)) if ds else np.inf
