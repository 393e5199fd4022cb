"""`CollisionWorld`: signed distances between robot, table, scene and held objects.

Two engines give the same answers: the compiled kernel of :mod:`.kernels` (numba;
exact segment-segment distances for capsules, GJK for boxes and cylinders, bounding-sphere
culling of far pairs) and Coal (``coal.distance`` per pair), which is also what the kernel
falls back to for penetrating boxes (penetration depth by EPA). Distances are signed:
positive = free, negative = penetration depth.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import coal
import numpy as np

from rotri_exec.exceptions import InvalidInput
from rotri_exec.model import DualArmModel
from rotri_exec.types import ARMS, Scene, as_array

from .config import GeometryConfig
from .convert import transform
from .fk import JointFK
from .sets import BOX, GROUPS, GeometrySet, Layout

try:  # the compiled kernels need numba, an optional dependency: the Coal engine gives the same answers
    from . import kernels as _kernels
except ImportError:
    _kernels = None

log = logging.getLogger(__name__)


@dataclass
class PairProximity:
    """Nearest points of one pair (world frame [m]); ``normal`` is the unit vector a -> b.

    ``frame_a``/``frame_b``: Pinocchio frame id of the link carrying the geometry (a held
    object: its holder's TCP frame), None for world-fixed ones (table, free objects).
    ``point_b - point_a == distance * normal``.
    """

    name_a: str
    name_b: str
    frame_a: int | None
    frame_b: int | None
    distance: float
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    group: str = ""
    allowance: float = 0.0  # how far the pair may penetrate without a collision [m] (allowed touch)


def _holding_key(h: dict | None):
    """A hashable key of a held dict (arms -> (name, T) | None, "carried", "approach")."""
    if not h:
        return None
    arms = tuple((a, None if h.get(a) is None else (h[a][0], np.asarray(h[a][1]).tobytes())) for a in ARMS)
    carried = tuple(sorted((n, c, np.asarray(T).tobytes()) for n, (c, T) in (h.get("carried") or {}).items()))
    return arms, carried, tuple(sorted((h.get("approach") or {}).items()))


def distance_request() -> coal.DistanceRequest:
    """Coal's request with tight tolerances (the defaults, 1e-6, are looser than the kernel's)."""
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-10
    req.epa_tolerance = 1e-10
    req.gjk_max_iterations = 256
    req.epa_max_iterations = 256
    return req


def coal_witness(ga, Wa: np.ndarray, gb, Wb: np.ndarray,
                 req: coal.DistanceRequest) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Coal's signed distance of two geometries at placements [3, 4] with its witness points and
    the unit normal from a to b: (d, p_a, p_b, n)."""
    res = coal.DistanceResult()
    d = coal.distance(ga, transform(Wa), gb, transform(Wb), req, res)
    pa, pb = np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())
    n = np.array(res.normal, float)
    nn = np.linalg.norm(n)
    if abs(d) > 1e-12:
        n = (pb - pa) / d
    elif nn > 0:
        n = n / nn
    return float(d), pa, pb, n




def geometry_placements(J: np.ndarray, layout: Layout) -> np.ndarray:
    """Joint placements [B, 13, 3, 4] -> geometry placements [B, G, 3, 4]."""
    Jg = J[:, layout.joint]  # [B, G, 3, 4]
    R = Jg[..., :3] @ layout.local[None, :, :, :3]
    t = Jg[..., :3] @ layout.local[None, :, :, 3:4] + Jg[..., 3:4]
    return np.concatenate([R, t], axis=-1)


class CollisionWorld:
    """Robot + table + scene objects (+ held objects) of one scene.

    Args:
        model: the dual-arm model.
        scene: movable objects (None: none).
        config: a :class:`GeometryConfig` (or a ``CheckConfig``, which carries its fields).
    """

    def __init__(self, model: DualArmModel, scene: Scene | None = None, config: GeometryConfig | None = None):
        self.model = model
        self.cfg = config or GeometryConfig()
        self.geometry = GeometrySet(model, scene)
        self.fk = JointFK(model)
        self._req = distance_request()
        self._boxes: dict = {}  # layout -> its world-fixed boxes (see _fixed_boxes)
        self._kernel = _kernels if self.cfg.fast else None
        if self.cfg.fast and _kernels is None:
            log.info("numba not available: collision distances use the Coal engine")

    @property
    def fast(self) -> bool:
        return self._kernel is not None

    def layout(self, held: dict | None = None, object_poses: dict | None = None,
               carried: dict | None = None, approach: dict | None = None) -> Layout:
        return self.geometry.layout(held, object_poses, carried, approach)

    # ---- exact distances -------------------------------------------------------------
    def pair_distance(self, W: np.ndarray, a: int, b: int) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """Coal distance of geometries a, b at placements W [G, 3, 4]: (d, p_a, p_b, normal)."""
        g = self.geometry.geoms
        return coal_witness(g[a], W[a], g[b], W[b], self._req)

    def group_minima(self, q: np.ndarray, layout: Layout, engine: str | None = None, n_groups: int | None = None):
        """Per configuration and pair group, the exact minimum signed distance.

        Args:
            q: [B, 12] configurations.
            layout: attachments and pairs (see :meth:`layout`).
            engine: ``"kernel"``, ``"coal"`` or None (kernel when available).
            n_groups: columns of the result (default ``len(GROUPS)``; more when a caller gives
                some pairs group ids of their own beyond GROUPS, as the start contacts).
        Returns:
            dmin [B, len(GROUPS)] (inf where a group has no pairs) and
            argmin [B, len(GROUPS)] (index into ``layout.pairs``, -1 where none).
        """
        q = np.asarray(q, float)
        use_kernel = self._kernel is not None if engine is None else engine == "kernel"
        if not use_kernel:
            return self._coal_group_minima(geometry_placements(self.fk.joints(q), layout), layout, n_groups)
        if self._kernel is None:
            raise InvalidInput("engine", "the compiled kernel needs numba, which is not installed")
        g = self.geometry
        dmin, arg, fb = self._kernel.group_minima(q, self.fk.bases, self.fk.origins, layout.lever if layout.lever is not None else g.lever_arms(layout),
                                                  layout.joint, layout.local,
                                                  g.kind, g.params, g.radius, layout.pairs, layout.group,
                                                  n_groups or len(GROUPS))
        if len(fb):  # pairs whose cores intersect: penetration depth from Coal (EPA)
            W = geometry_placements(self.fk.joints(q[np.unique(fb[:, 0])]), layout)
            row = {b: k for k, b in enumerate(np.unique(fb[:, 0]))}
            for b, p in fb:
                a, c = layout.pairs[p]
                d = self.pair_distance(W[row[b]], int(a), int(c))[0]
                grp = layout.group[p]
                if d < dmin[b, grp] or arg[b, grp] == p:
                    dmin[b, grp], arg[b, grp] = d, p
        return dmin, arg

    def close_pairs(self, q: np.ndarray, layout: Layout, threshold: float):
        """Every pair of ``layout`` closer than ``threshold`` [m] at each row of q [B, 12], from the
        compiled kernel: (row [K], pair index [K], signed distance [K]), rows ascending; pairs whose
        cores intersect get Coal's penetration depth (EPA), as in :meth:`group_minima`."""
        if self._kernel is None:
            raise InvalidInput("engine", "the compiled kernel needs numba, which is not installed")
        g = self.geometry
        q = np.asarray(q, float)
        lever = layout.lever if layout.lever is not None else g.lever_arms(layout)
        rows, pairs, dist, status = self._kernel.close_pairs(q, self.fk.bases, self.fk.origins, lever, layout.joint,
                                                             layout.local, g.kind, g.params, g.radius, layout.pairs,
                                                             float(min(threshold, 1e6)))
        if np.any(status != 0):
            redo = np.flatnonzero(status != 0)
            W = geometry_placements(self.fk.joints(q[rows[redo]]), layout)
            for w, k in zip(W, redo):
                a, b = layout.pairs[pairs[k]]
                dist[k] = self.pair_distance(w, int(a), int(b))[0]
            keep = dist < threshold
            rows, pairs, dist = rows[keep], pairs[keep], dist[keep]
        return rows, pairs, dist

    def _coal_group_minima(self, W: np.ndarray, layout: Layout, n_groups: int | None = None):
        B = W.shape[0]
        ng = n_groups or len(GROUPS)
        dmin = np.full((B, ng), np.inf)
        arg = np.full((B, ng), -1, dtype=np.int64)
        pa, pb = layout.pairs[:, 0], layout.pairs[:, 1]
        LB = self.bounds(W, layout)
        for b in range(B):
            lb = LB[b]
            for p in np.argsort(lb):
                grp = layout.group[p]
                if lb[p] >= dmin[b, grp]:
                    continue
                d = self.pair_distance(W[b], int(pa[p]), int(pb[p]))[0]
                if d < dmin[b, grp]:
                    dmin[b, grp], arg[b, grp] = d, p
        return dmin, arg

    def all_distances(self, q: np.ndarray, held: dict | None = None) -> tuple[np.ndarray, Layout]:
        """Coal signed distance of every checked pair at one configuration q [12]: ([P], layout)."""
        q = as_array(q, "q", (12,))
        layout = self.layout(held)
        W = geometry_placements(self.fk.joints(q[None]), layout)[0]
        d = np.array([self.pair_distance(W, int(a), int(b))[0] for a, b in layout.pairs])
        return d, layout

    def colliding_pairs(self, q: np.ndarray, layout: Layout) -> list[tuple[int, float]]:
        """``[(pair index into layout.pairs, signed distance)]`` of the pairs with a negative
        signed distance at q [12] (Coal; bounding spheres prune the others)."""
        W = geometry_placements(self.fk.joints(np.asarray(q, float)[None]), layout)[0]
        pa, pb = layout.pairs[:, 0], layout.pairs[:, 1]
        out = []
        for p in self._candidates(W, layout, 0.0):
            d = self.pair_distance(W, int(pa[p]), int(pb[p]))[0]
            if d < 0.0:
                out.append((int(p), float(d)))
        return out

    def min_distances(self, Q: np.ndarray, held: dict | None = None, object_poses: dict | None = None,
                      groups: tuple[str, ...] | None = None, carried: dict | None = None) -> np.ndarray:
        """[N] exact minimum signed distance over all checked pairs (or the given groups) [m].

        ``held``/``object_poses``/``carried`` as in :meth:`layout`, the same for every row of Q [N, 12].
        """
        Q = as_array(np.atleast_2d(Q), "Q", (None, 12))
        dmin, _ = self.group_minima(Q, self.layout(held, object_poses, carried))
        cols = [GROUPS.index(g) for g in groups] if groups else slice(None)
        return dmin[:, cols].min(axis=1)

    def nearest_pairs(self, q: np.ndarray, held: dict | None = None, threshold: float = 0.05,
                      object_poses: dict | None = None, carried: dict | None = None,
                      approach: dict | None = None) -> list[PairProximity]:
        """Every checked pair closer than ``threshold`` [m] at q [12], nearest first
        (``carried``, ``approach`` as in :meth:`GeometrySet.layout`; a pair the collision
        check allows to touch carries that depth as ``allowance``: ``contact_tol`` for a held
        object's resting contact, ``grasp_approach_depth`` for a hand on what it will grasp)."""
        q = as_array(q, "q", (12,))
        layout = self.layout(held, object_poses, carried, approach)
        W = geometry_placements(self.fk.joints(q[None]), layout)
        return self._nearest(W[0], layout, threshold, self._candidate_rows(q[None], W, layout, threshold)[0])

    def nearest_pairs_batch(self, Q: np.ndarray, held=None, threshold: float = 0.05) -> list[list[PairProximity]]:
        """:meth:`nearest_pairs` for every row of Q [N, 12]; ``held``: one dict for all rows,
        or a list with one per row (the arms' holds, and optionally ``"carried"`` and
        ``"approach"`` as :func:`rotri_exec.projection.holds.held_per_step` writes them)."""
        Q = as_array(np.atleast_2d(Q), "Q", (None, 12))
        per_row = isinstance(held, (list, tuple))
        J = self.fk.joints(Q)
        out: list = [None] * len(Q)
        rows: dict = {}
        for n in range(len(Q)):
            h = held[n] if per_row else held
            rows.setdefault(_holding_key(h), (h, []))[1].append(n)
        for h, idx in rows.values():
            h = h or {}
            layout = self.layout(h, None, h.get("carried") or None, h.get("approach") or None)
            W = geometry_placements(J[idx], layout)
            cand = self._candidate_rows(Q[idx], W, layout, threshold)
            for k, n in enumerate(idx):
                out[n] = self._nearest(W[k], layout, threshold, cand[k])
        return out

    def _candidate_rows(self, Q: np.ndarray, W: np.ndarray, layout: Layout, threshold: float) -> list[np.ndarray]:
        """Per row of Q [N, 12] (placements W [N, G, 3, 4]) the pairs that may be closer than
        ``threshold``: the compiled kernel's close pairs (1 um of slack, Coal decides), else the
        pairs whose lower bounds are below it."""
        if self._kernel is None:
            return [np.flatnonzero(c) for c in self.bounds(W, layout) < threshold]
        rows, pairs, _ = self.close_pairs(Q, layout, threshold + 1e-6)
        cuts = np.searchsorted(rows, np.arange(len(Q) + 1))
        return [pairs[cuts[k]:cuts[k + 1]] for k in range(len(Q))]

    def _candidates(self, W: np.ndarray, layout: Layout, threshold: float) -> np.ndarray:
        """Pair indices whose lower bounds (:meth:`bounds`) at placements W are below ``threshold``."""
        return np.flatnonzero(self.bounds(W[None], layout)[0] < threshold)

    def _fixed_boxes(self, layout: Layout) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """(world-fixed box, the pairs it is in, the other geometry of each) of a layout: the
        table and free box objects, whose sphere bound is far too loose (a table's radius is ~1 m)."""
        key = (id(layout.pairs), layout.joint.tobytes())
        hit = self._boxes.get(key)
        if hit is None or hit[0] is not layout.pairs:
            g = self.geometry
            pa, pb = layout.pairs[:, 0], layout.pairs[:, 1]
            out = []
            for k in np.flatnonzero((layout.joint == 0) & (g.kind == BOX)):
                for col, oth in ((pa, pb), (pb, pa)):
                    sel = np.flatnonzero(col == k)
                    if len(sel):
                        out.append((int(k), sel, oth[sel]))
            hit = self._boxes[key] = (layout.pairs, out)
        return hit[1]

    def bounds(self, W: np.ndarray, layout: Layout) -> np.ndarray:
        """[N, P] lower bounds of every pair's signed distance at geometry placements W [N, G, 3, 4]:
        bounding spheres, and for a pair with a world-fixed box the signed distance of the other's
        bounding sphere to the box (a lower bound of the penetration depth too)."""
        r = self.geometry.radius
        pa, pb = layout.pairs[:, 0], layout.pairs[:, 1]
        c = W[..., 3]  # [N, G, 3]
        diff = c[:, pa] - c[:, pb]
        lb = np.sqrt(np.einsum("npk,npk->np", diff, diff)) - r[pa] - r[pb]
        for k, sel, other in self._fixed_boxes(layout):
            M = W[0, k]  # world-fixed: the same placement in every row
            loc = (c[:, other] - M[:, 3]) @ M[:, :3]  # [N, S, 3]
            e = np.abs(loc) - self.geometry.params[k]
            out = np.maximum(e, 0.0)
            # the centre's signed distance to the box (negative inside: a depth) less the radius
            inside = np.minimum(e.max(axis=-1), 0.0)
            lb[:, sel] = np.sqrt(np.einsum("nsk,nsk->ns", out, out)) + inside - r[other]
        return lb

    def lower_bounds(self, Q: np.ndarray, layout: Layout | None = None) -> np.ndarray:
        """[N, P] lower bounds (:meth:`bounds`) of the pairs of ``layout`` (default: nothing held)
        at configurations Q [N, 12]."""
        layout = layout or self.layout()
        return self.bounds(geometry_placements(self.fk.joints(np.atleast_2d(np.asarray(Q, float))), layout), layout)

    def pair_distances(self, q: np.ndarray, layout: Layout | None = None, threshold: float = np.inf) -> np.ndarray:
        """[P] signed distance of every pair of ``layout`` at q [12]: exact (Coal) where a lower
        bound is below ``threshold``, else that bound."""
        layout = layout or self.layout()
        W = geometry_placements(self.fk.joints(np.asarray(q, float).reshape(1, 12)), layout)
        d = self.bounds(W, layout)[0]
        for p in np.flatnonzero(d < threshold):
            a, b = layout.pairs[p]
            d[p] = self.pair_distance(W[0], int(a), int(b))[0]
        return d

    # ---- one configuration at a time: the planner's state validity --------------------
    def closer_than(self, q: np.ndarray, layout: Layout, margin: np.ndarray) -> bool:
        """True when some pair ``p`` of ``layout`` is closer than ``margin[p]`` [m] at q [12]
        (the compiled kernel stops at the first; Coal where it is not available)."""
        q = np.asarray(q, float).reshape(1, 12)
        if self._kernel is None:
            W = geometry_placements(self.fk.joints(q), layout)
            lb = self.bounds(W, layout)[0]
            return any(self.pair_distance(W[0], int(layout.pairs[p, 0]), int(layout.pairs[p, 1]))[0] < margin[p]
                       for p in np.flatnonzero(lb < margin))
        g = self.geometry
        start = 0
        while True:
            p, status = self._kernel.first_closer(q, self.fk.bases, self.fk.origins, layout.joint, layout.local,
                                                  g.kind, g.params, g.radius, layout.pairs, margin, start)
            if p < 0:
                return False
            if status == 0:
                return True
            # cores intersect or GJK did not converge: Coal (EPA) decides this pair, the scan goes on
            W = geometry_placements(self.fk.joints(q), layout)[0]
            if self.pair_distance(W, int(layout.pairs[p, 0]), int(layout.pairs[p, 1]))[0] < margin[p]:
                return True
            start = p + 1

    def distances_below(self, q: np.ndarray, layout: Layout, threshold: float) -> tuple[np.ndarray, np.ndarray]:
        """The pairs of ``layout`` closer than ``threshold`` [m] at q [12]: (pair index [K],
        signed distance [K]), exact (the kernel's, or Coal's)."""
        q = np.asarray(q, float).reshape(1, 12)
        if self._kernel is not None:
            _, pairs, dist = self.close_pairs(q, layout, threshold)
            return pairs, dist
        d = self.pair_distances(q[0], layout, threshold)
        pairs = np.flatnonzero(d < threshold)
        return pairs, d[pairs]

    # ---- motion bounds -----------------------------------------------------------------
    def segment_motion(self, Q: np.ndarray) -> np.ndarray:
        """[N-1] bound on the relative motion of any two points (robot, and what a TCP carries)
        along each straight joint segment Q[t] -> Q[t+1] [m].

        Every point of a robot body moves by at most ``|dc| + r * theta`` between the end points
        (centre motion, bounding radius, rotation angle); along the segment it leaves the chord
        by at most ``L (sum_j |dq_j|)^2 / 8`` (second derivative of a revolute chain with lever
        L = 1 m). Two points approach by at most the sum for both. A scene object may be held: its
        extent times the arm's joint motion is added.
        """
        Q = np.atleast_2d(np.asarray(Q, float))
        g = self.geometry
        n = g.n_robot
        F = self.fk.joints(Q)[:, g.joint0[:n]]  # [N, G, 3, 4] the robot geometries' joints
        R = F[..., :3]
        c = (R @ g.local0[None, :n, :, 3:4])[..., 0] + F[..., 3]
        tr = np.einsum("ngij,ngij->ng", R[:-1], R[1:])  # trace(R0^T R1)
        theta = np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))
        moving = g.joint0[:n] > 0
        body = np.linalg.norm(c[1:] - c[:-1], axis=-1) + np.where(moving, g.radius[:n], 0.0) * theta
        dq = np.abs(np.diff(Q, axis=0))
        arc = np.maximum(dq[:, :6].sum(1), dq[:, 6:].sum(1))
        extent = 2.0 * max((float(o.shape.bounding_radius) for o in g.scene.objects), default=0.0)
        return 2.0 * (body[:, moving].max(axis=1) + 1.0 * arc ** 2 / 8.0) + extent * arc

    def _nearest(self, W: np.ndarray, layout: Layout, threshold: float,
                 candidates: np.ndarray | None = None) -> list[PairProximity]:
        """The pairs closer than ``threshold`` at placements W [G, 3, 4] among ``candidates``
        (default: those whose lower bounds are below it), nearest first."""
        if candidates is None:
            candidates = self._candidates(W, layout, threshold)
        if not len(candidates):
            return []
        # what the collision check allows (resting contact, a touch before a grasp)
        allowed = {"held_support": self.cfg.contact_tol, "grasp_approach": self.cfg.grasp_approach_depth}
        pa, pb = layout.pairs[:, 0], layout.pairs[:, 1]
        out = []
        names = self.geometry.names
        for p in candidates:
            a, b = int(pa[p]), int(pb[p])
            d, xa, xb, n = self.pair_distance(W, a, b)
            if d < threshold:
                fa, fb = int(layout.frame[a]), int(layout.frame[b])
                group = GROUPS[int(layout.group[p])]
                out.append(PairProximity(names[a], names[b], None if fa < 0 else fa, None if fb < 0 else fb,
                                         d, xa, xb, n, group, allowed.get(group, 0.0)))
        out.sort(key=lambda x: x.distance)
        return out
