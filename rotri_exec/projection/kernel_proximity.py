"""Close pairs from the collision world's compiled distance kernel, with batched distance gradients.

:class:`KernelProximity` answers ``nearest_pairs_batch(Q, held, threshold)`` like
:class:`~rotri_exec.projection.proximity.WorldProximity` (the same pairs: the
``CollisionWorld`` layout of each holding state, its groups and allowed touches), but from
one compiled pass over all configurations (:func:`rotri_exec.geometry.kernels.close_pairs`:
exact distances, bounding spheres cull the far pairs) instead of a Coal call per pair.
Witness points and normals, which only the pairs that become QP rows need, are computed
on demand (Coal, with the world's tight tolerances), and their gradients in one batch
(:meth:`KernelProximity.pair_gradients`) from the joint placements:

    d d / d q_j = n . (z_j x (p_b - o_j)) [j moves b] - n . (z_j x (p_a - o_j)) [j moves a]

with ``z_j``, ``o_j`` the axis and origin of revolute joint j: the point Jacobian of a
point rigidly attached to a joint of a serial chain, as Pinocchio's frame Jacobian gives it.
"""

from __future__ import annotations

import numpy as np

from rotri_exec.geometry.sets import BOX, CAPSULE, GROUPS
from rotri_exec.geometry.world import CollisionWorld, _holding_key, coal_witness
from rotri_exec.types import NQ

_ALLOWED_GROUPS = ("held_support", "grasp_approach")


class KernelPair:
    """One close pair (the fields of :class:`~rotri_exec.geometry.world.PairProximity`);
    ``point_a``, ``point_b`` and ``normal`` are computed on first use."""

    __slots__ = (
        "_owner",
        "_witness",
        "allowance",
        "distance",
        "frame_a",
        "frame_b",
        "geom_a",
        "geom_b",
        "group",
        "layout",
        "name_a",
        "name_b",
        "q",
    )

    def __init__(self, owner, q, layout, p: int, distance: float):
        a, b = int(layout.pairs[p, 0]), int(layout.pairs[p, 1])
        names = owner.world.geometry.names
        fa, fb = int(layout.frame[a]), int(layout.frame[b])
        self.name_a, self.name_b = names[a], names[b]
        self.frame_a, self.frame_b = (None if fa < 0 else fa), (None if fb < 0 else fb)
        self.distance = float(distance)
        self.group = GROUPS[int(layout.group[p])]
        self.allowance = owner.allowed.get(self.group, 0.0)
        self.geom_a, self.geom_b = a, b
        self.layout = layout
        self.q = q
        self._owner = owner
        self._witness = None

    def _points(self):
        if self._witness is None:
            self._owner.witnesses([self])
        return self._witness

    @property
    def point_a(self) -> np.ndarray:
        return self._points()[0]

    @property
    def point_b(self) -> np.ndarray:
        return self._points()[1]

    @property
    def normal(self) -> np.ndarray:
        return self._points()[2]


class PairSet:
    """The close pairs of one configuration as arrays (a sequence of :class:`KernelPair`,
    each made on first access): ``distance`` [k] plus ``allowance`` [k], ``names`` k (a, b)."""

    __slots__ = ("_items", "_names", "allowance", "distance", "index", "keys", "layout", "owner", "q")

    def __init__(self, owner, q, layout, index: np.ndarray, distance: np.ndarray):
        info = owner._info(layout)
        self.owner, self.q, self.layout = owner, q, layout
        self.index, self.distance = index, distance
        self.allowance = info[1][index]
        self._names = None
        self.keys = info[2][index]  # [k] one integer per geometry pair, the same in every layout
        self._items = None

    def __len__(self) -> int:
        return len(self.index)

    @property
    def names(self) -> tuple:
        if self._names is None:
            names = self.owner._info(self.layout)[0]
            self._names = tuple(names[p] for p in self.index.tolist())
        return self._names

    def _all(self) -> list[KernelPair]:
        if self._items is None:
            self._items = [KernelPair(self.owner, self.q, self.layout, int(p), float(d))
                           for p, d in zip(self.index, self.distance)]
        return self._items

    def __getitem__(self, k):
        return self._all()[k]

    def __iter__(self):
        return iter(self._all())


class _NoPairs(tuple):
    """The pairs of a configuration with none under the threshold (one shared instance)."""

    distance = allowance = np.zeros(0)
    keys = np.zeros(0, np.int64)
    names = ()


EMPTY = _NoPairs()


class KernelProximity:
    """Close pairs of the collision world, batched (see the module docstring).

    Args:
        robot: the :class:`~rotri_exec.projection.proximity.RobotProximity` of the model (its
            segment-motion bound and arm kinematics).
        world: the :class:`~rotri_exec.geometry.world.CollisionWorld` of the scene (its kernel
            must be available: ``world.fast``).
    """

    def __init__(self, robot, world: CollisionWorld):
        if not world.fast:
            raise ValueError("KernelProximity needs the compiled distance kernel (numba)")
        self.robot = robot
        self.world = world
        self.arm_kinematics = robot.arm_kinematics
        self.allowed = {"held_support": world.cfg.contact_tol, "grasp_approach": world.cfg.grasp_approach_depth}
        objs = world.geometry.scene.objects
        # held objects move with a TCP: their extent is added to the robot's motion bound
        self._extent = 2.0 * max((float(o.shape.bounding_radius) for o in objs), default=0.0)
        self._layouts: dict = {}
        self._pair_info: dict = {}

    def segment_motion(self, Q: np.ndarray) -> np.ndarray:
        """[N-1] bound on the relative motion of any two points along each segment [m]
        (the robot's bound plus the extent of what a TCP may carry)."""
        m = self.robot.segment_motion(Q)
        if self._extent > 0.0:
            dq = np.abs(np.diff(np.atleast_2d(Q), axis=0))
            m = m + self._extent * np.maximum(dq[:, :6].sum(1), dq[:, 6:].sum(1))
        return m

    def _layout(self, h: dict | None, key):
        lay = self._layouts.get(key)
        if lay is None:
            h = h or {}
            lay = self.world.layout({a: h.get(a) for a in ("left", "right")}, None, h.get("carried") or None,
                                    h.get("approach") or None)
            self._layouts[key] = lay
        return lay

    def _info(self, layout):
        """(pair names [P] as (a, b), allowed depth [P], pair keys [P]) of a layout."""
        key = id(layout)
        hit = self._pair_info.get(key)
        if hit is None or hit[0] is not layout:
            names = self.world.geometry.names
            pn = [(names[int(a)], names[int(b)]) for a, b in layout.pairs]
            allow = np.array([self.allowed.get(GROUPS[int(g)], 0.0) for g in layout.group])
            keys = layout.pairs[:, 0].astype(np.int64) * len(names) + layout.pairs[:, 1]
            hit = (layout, pn, allow, keys)
            self._pair_info[key] = hit
        return hit[1:]

    def nearest_pairs_batch(self, Q: np.ndarray, held=None, threshold: float = np.inf) -> list[PairSet]:
        """Pairs closer than ``threshold`` at every row of Q [N, 12]; ``held``: None or one
        held dict per row (``held_per_step``'s entries)."""
        Q = np.atleast_2d(np.asarray(Q, float))
        groups: dict = {}
        keys: dict = {}  # id(held dict) -> its key (the rows of one step share the dict)
        for n in range(len(Q)):
            h = None if held is None else held[n]
            hit = keys.get(id(h))
            if hit is None or hit[0] is not h:
                hit = keys[id(h)] = (h, _holding_key(h))
            groups.setdefault(hit[1], (h, []))[1].append(n)
        thr = float(min(threshold, 1e6))
        out: list = [None] * len(Q)
        for key, (h, idx) in groups.items():
            lay = self._layout(h, key)
            idx = np.asarray(idx)
            rows, pairs, dist = self.world.close_pairs(Q[idx], lay, thr)
            # rows come out in configuration order: split them per configuration
            cuts = np.searchsorted(rows, np.arange(len(idx) + 1))
            for r in np.flatnonzero(np.diff(cuts)).tolist():
                n = int(idx[r])
                a, b = cuts[r], cuts[r + 1]
                out[n] = PairSet(self, Q[n], lay, pairs[a:b], dist[a:b])
        return [EMPTY if o is None else o for o in out]

    def nearest_pairs(self, q: np.ndarray, held=None, threshold: float = np.inf) -> list[KernelPair]:
        return list(self.nearest_pairs_batch(np.asarray(q, float)[None], None if held is None else [held],
                                             threshold)[0])

    def min_distances_batch(self, Q: np.ndarray, held=None, threshold: float = np.inf) -> np.ndarray:
        return np.array([min(float(ps.distance.min()) if len(ps) else np.inf, float(threshold))
                         for ps in self.nearest_pairs_batch(Q, held, threshold)])

    # ---- witness points and gradients of the pairs that become rows ------------------
    def _placements(self, pairs: list[KernelPair]):
        """Joint placements [R, 13, 3, 4] of the pairs' configurations, each pair's two joints
        [R, 2] and geometry placements [R, 2, 3, 4]."""
        J = self.world.fk.joints(np.stack([p.q for p in pairs]))
        R = len(pairs)
        ja = np.empty((R, 2), np.int64)
        loc = np.empty((R, 2, 3, 4))
        by: dict = {}
        for r, p in enumerate(pairs):
            by.setdefault(id(p.layout), (p.layout, []))[1].append(r)
        for lay, rs in by.values():
            ga = np.array([(pairs[r].geom_a, pairs[r].geom_b) for r in rs])
            ja[rs] = lay.joint[ga]
            loc[rs] = lay.local[ga]
        Jg = J[np.arange(R)[:, None], ja]  # [R, 2, 3, 4]
        rot = Jg[..., :3] @ loc[..., :3]
        t = Jg[..., :3] @ loc[..., 3:4] + Jg[..., 3:4]
        return J, ja, np.concatenate([rot, t], axis=-1)

    def witnesses(self, pairs: list[KernelPair], W: np.ndarray | None = None) -> None:
        """Set the witness points and normal of each pair: closed form for two capsules
        apart (closest points of their segments), Coal for the others (``W``: the pairs'
        geometry placements [R, 2, 3, 4], as :meth:`_placements` gives them)."""
        if W is None:
            todo = [p for p in pairs if p._witness is None]
            if not todo:
                return
            pairs, W = todo, self._placements(todo)[2]
        g = self.world.geometry
        ia = np.array([p.geom_a for p in pairs])
        ib = np.array([p.geom_b for p in pairs])
        caps = (g.kind[ia] == CAPSULE) & (g.kind[ib] == CAPSULE)
        done = np.zeros(len(pairs), bool)
        if caps.any():
            c = np.flatnonzero(caps)
            pa, pb, n, ok = _capsule_witnesses(W[c, 0], g.params[ia[c]], W[c, 1], g.params[ib[c]])
            for k, r in enumerate(c.tolist()):
                if ok[k]:
                    pairs[r]._witness = (pa[k], pb[k], n[k])
                    done[r] = True
        geoms = g.geoms
        req = self.world._req
        for r in np.flatnonzero(~done).tolist():
            p = pairs[r]
            d, pa, pb, n = coal_witness(geoms[p.geom_a], W[r, 0], geoms[p.geom_b], W[r, 1], req)
            if d < 0.0 and g.kind[p.geom_a] == BOX and g.kind[p.geom_b] == BOX:
                # penetrating parallel faces overlap in a patch: EPA returns one point of it,
                # which one depends on its iterations (and a corner's gradient can make the
                # linearised push-out row unsatisfiable); the patch's centroid is the witness of
                # the mean depth over the patch, the same whatever the history
                c = _face_patch_centroid(W[r, 0], g.params[p.geom_a], W[r, 1], g.params[p.geom_b], pa, n)
                if c is not None:
                    pa, pb = c, c + d * n
            p._witness = (pa, pb, n)

    def pair_gradients(self, pairs: list[KernelPair]) -> np.ndarray:
        """[R, 12] gradient of each pair's signed distance with respect to its configuration."""
        if not pairs:
            return np.zeros((0, NQ))
        J, ja, W = self._placements(pairs)
        todo = [r for r, p in enumerate(pairs) if p._witness is None]
        if todo:
            self.witnesses([pairs[r] for r in todo], W[todo])
        pa = np.stack([p._witness[0] for p in pairs])
        pb = np.stack([p._witness[1] for p in pairs])
        n = np.stack([p._witness[2] for p in pairs])
        z = J[:, 1:, :, 2]  # [R, 12, 3] joint axes (world)
        o = J[:, 1:, :, 3]  # [R, 12, 3] joint origins
        jq = np.arange(1, 13)
        arm = (jq - 1) // 6  # [12]

        def moves(j):  # [R, 12]: joint k moves geometry attached to joint j (0: world)
            ja_arm = (j - 1) // 6
            return (j[:, None] > 0) & (arm[None] == ja_arm[:, None]) & (jq[None] <= j[:, None])

        # n . (z x (p - o)) = (p - o) . (n x z)
        nz = np.cross(n[:, None, :], z)  # [R, 12, 3]
        gb = np.einsum("rjk,rjk->rj", pb[:, None, :] - o, nz) * moves(ja[:, 1])
        ga = np.einsum("rjk,rjk->rj", pa[:, None, :] - o, nz) * moves(ja[:, 0])
        return gb - ga


def _capsule_witnesses(Wa: np.ndarray, pa_: np.ndarray, Wb: np.ndarray, pb_: np.ndarray):
    """Witness points of capsule pairs (placements [R, 3, 4], params [R, 3]: radius, half
    length): the closest points of the two segments (Ericson, Real-Time Collision Detection
    5.1.9), moved out by the radii along their normal. ``ok`` is False where the segments
    (nearly) meet: no unique normal, the caller asks Coal."""
    ha, hb = pa_[:, 1], pb_[:, 1]
    p1 = Wa[:, :, 3] - ha[:, None] * Wa[:, :, 2]
    p2 = Wb[:, :, 3] - hb[:, None] * Wb[:, :, 2]
    d1 = 2.0 * ha[:, None] * Wa[:, :, 2]
    d2 = 2.0 * hb[:, None] * Wb[:, :, 2]
    r = p1 - p2
    a = np.einsum("rk,rk->r", d1, d1)
    e = np.einsum("rk,rk->r", d2, d2)
    f = np.einsum("rk,rk->r", d2, r)
    c = np.einsum("rk,rk->r", d1, r)
    b = np.einsum("rk,rk->r", d1, d2)
    eps = 1e-18
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-14 * a * e, np.clip((b * f - c * e) / np.where(denom > 0, denom, 1.0), 0, 1), 0.0)
        t = np.where(e > eps, (b * s + f) / np.where(e > eps, e, 1.0), 0.0)
        low, high = t < 0.0, t > 1.0
        s = np.where(low, np.clip(-c / np.where(a > eps, a, 1.0), 0, 1), np.where(high, np.clip((b - c) / np.where(
            a > eps, a, 1.0), 0, 1), s))
        t = np.clip(t, 0.0, 1.0)
        # degenerate segments (spheres)
        s = np.where(a <= eps, 0.0, s)
        t = np.where((a <= eps) & (e > eps), np.clip(f / np.where(e > eps, e, 1.0), 0, 1), t)
        s = np.where((e <= eps) & (a > eps), np.clip(-c / np.where(a > eps, a, 1.0), 0, 1), s)
        t = np.where(e <= eps, 0.0, t)
    c1 = p1 + s[:, None] * d1
    c2 = p2 + t[:, None] * d2
    v = c2 - c1
    dc = np.linalg.norm(v, axis=1)
    ok = dc > 1e-9
    n = v / np.where(ok, dc, 1.0)[:, None]
    return c1 + pa_[:, :1] * n, c2 - pb_[:, :1] * n, n, ok



def _face_patch_centroid(Wa: np.ndarray, half_a: np.ndarray, Wb: np.ndarray, half_b: np.ndarray,
                         pa: np.ndarray, n: np.ndarray, tol: float = 1e-9) -> np.ndarray | None:
    """The centroid of the contact patch of two boxes whose closest features are parallel
    faces (normal ``n`` from a to b, placements [3, 4], half sides [3]), on a's face plane
    through the witness ``pa``; None when the closest features are not two parallel faces
    or their projections do not overlap in an area (an edge or a corner is closest)."""
    faces = []
    for W, half, sign in ((Wa, half_a, 1.0), (Wb, half_b, -1.0)):
        R, t = W[:, :3], W[:, 3]
        dots = R.T @ n * sign
        k = int(np.argmax(np.abs(dots)))
        if abs(dots[k]) < 1.0 - tol:
            return None
        u, v = [i for i in range(3) if i != k]
        centre = t + np.sign(dots[k]) * half[k] * R[:, k]
        faces.append([centre + su * half[u] * R[:, u] + sv * half[v] * R[:, v]
                      for su, sv in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
    e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    A = [np.array([x @ e1, x @ e2]) for x in faces[0]]
    B = [np.array([x @ e1, x @ e2]) for x in faces[1]]
    poly = _clip(A, B)
    if len(poly) < 3:
        return None
    P = np.array(poly)
    x, y = P[:, 0], P[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    if abs(area) < 1e-12:
        return None
    cx = ((x + xn) * cross).sum() / (6.0 * area)
    cy = ((y + yn) * cross).sum() / (6.0 * area)
    return pa + (cx - pa @ e1) * e1 + (cy - pa @ e2) * e2


def _clip(subject: list, clip: list) -> list:
    """Sutherland-Hodgman: the convex polygon ``subject`` clipped by the convex ``clip`` (2-D)."""
    def orient(poly):
        P = np.array(poly)
        a = np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])
        return poly if a >= 0 else poly[::-1]

    out = orient(list(subject))
    clip = orient(list(clip))
    for i in range(len(clip)):
        a, b = clip[i], clip[(i + 1) % len(clip)]
        e = b - a
        inp, out = out, []
        if not inp:
            break

        def inside(p, a=a, e=e):
            return e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0]) >= -1e-12

        for j in range(len(inp)):
            cur, prev = inp[j], inp[j - 1]
            if inside(cur):
                if not inside(prev):
                    out.append(_cross_point(prev, cur, a, b))
                out.append(cur)
            elif inside(prev):
                out.append(_cross_point(prev, cur, a, b))
    return out


def _cross_point(p, q, a, b):
    """Intersection of segment p-q with the line a-b (2-D)."""
    r, s = q - p, b - a
    den = r[0] * s[1] - r[1] * s[0]
    if abs(den) < 1e-300:
        return q
    t = ((a[0] - p[0]) * s[1] - (a[1] - p[1]) * s[0]) / den
    return p + t * r
