"""Compiled (numba) exact distance kernel: all pairs of a batch of configurations.

Per configuration and pair group it returns the exact minimum signed distance, by
branch and bound: a pair is skipped when the lower bound from bounding spheres
(``|c_a - c_b| - R_a - R_b``) is not below the group's best so far, which cannot change the
minimum. Exact distances: capsule-capsule (and sphere = zero-length capsule) by the
closed-form segment-segment distance (Ericson, Real-Time Collision Detection, 5.1.9),
signed for every overlap since the cores are segments; pairs with a box or a cylinder by
GJK on the cores (segment, box, cylinder) minus the radii, with Johnson's sub-algorithm
written as Ericson's Voronoi-region tests. A pair whose cores intersect (a penetrating
box) or whose GJK does not converge is handed back to the caller, which asks Coal
(EPA) for its penetration depth: the kernel never guesses a depth.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

CAPSULE, BOX, CYLINDER = 0, 1, 2
GJK_MAX_ITER = 64
GJK_REL_TOL = 1e-10  # stop when |v|^2 - v.w <= tol |v|^2: distance error <= tol |v|
MAX_FALLBACK = 1 << 16


@nb.njit(cache=True)
def _clamp01(x):
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


@nb.njit(cache=True)
def seg_seg_dist(p1x, p1y, p1z, q1x, q1y, q1z, p2x, p2y, p2z, q2x, q2y, q2z):
    """Distance between segments [p1, q1] and [p2, q2] (closed form, clamped)."""
    d1x, d1y, d1z = q1x - p1x, q1y - p1y, q1z - p1z
    d2x, d2y, d2z = q2x - p2x, q2y - p2y, q2z - p2z
    rx, ry, rz = p1x - p2x, p1y - p2y, p1z - p2z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-18
    if a <= eps and e <= eps:
        s = 0.0
        t = 0.0
    elif a <= eps:
        s = 0.0
        t = _clamp01(f / e)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= eps:
            t = 0.0
            s = _clamp01(-c / a)
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b
            if denom > 1e-14 * a * e:
                s = _clamp01((b * f - c * e) / denom)
            else:
                s = 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = _clamp01(-c / a)
            elif t > 1.0:
                t = 1.0
                s = _clamp01((b - c) / a)
    dx = rx + d1x * s - d2x * t
    dy = ry + d1y * s - d2y * t
    dz = rz + d1z * s - d2z * t
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@nb.njit(cache=True)
def _support(kind, prm, g, Rw, tw, dx, dy, dz):
    """World support point of the core of geometry g (placement Rw[g], tw[g]) along d."""
    lx = Rw[g, 0, 0] * dx + Rw[g, 1, 0] * dy + Rw[g, 2, 0] * dz
    ly = Rw[g, 0, 1] * dx + Rw[g, 1, 1] * dy + Rw[g, 2, 1] * dz
    lz = Rw[g, 0, 2] * dx + Rw[g, 1, 2] * dy + Rw[g, 2, 2] * dz
    k = kind[g]
    if k == BOX:
        sx = prm[g, 0] if lx >= 0.0 else -prm[g, 0]
        sy = prm[g, 1] if ly >= 0.0 else -prm[g, 1]
        sz = prm[g, 2] if lz >= 0.0 else -prm[g, 2]
    elif k == CYLINDER:
        n = math.sqrt(lx * lx + ly * ly)
        if n > 1e-300:
            sx = prm[g, 0] * lx / n
            sy = prm[g, 0] * ly / n
        else:
            sx = 0.0
            sy = 0.0
        sz = prm[g, 1] if lz >= 0.0 else -prm[g, 1]
    else:  # capsule core: the segment along z
        sx = 0.0
        sy = 0.0
        sz = prm[g, 1] if lz >= 0.0 else -prm[g, 1]
    return (Rw[g, 0, 0] * sx + Rw[g, 0, 1] * sy + Rw[g, 0, 2] * sz + tw[g, 0],
            Rw[g, 1, 0] * sx + Rw[g, 1, 1] * sy + Rw[g, 1, 2] * sz + tw[g, 1],
            Rw[g, 2, 0] * sx + Rw[g, 2, 1] * sy + Rw[g, 2, 2] * sz + tw[g, 2])


@nb.njit(cache=True)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@nb.njit(cache=True)
def _closest_triangle(a, b, c, out):
    """Closest point to the origin on triangle abc -> out; returns a vertex mask (bits a, b, c)."""
    abx, aby, abz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    acx, acy, acz = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    d1 = -(abx * a[0] + aby * a[1] + abz * a[2])
    d2 = -(acx * a[0] + acy * a[1] + acz * a[2])
    if d1 <= 0.0 and d2 <= 0.0:
        out[0], out[1], out[2] = a[0], a[1], a[2]
        return 1
    d3 = -(abx * b[0] + aby * b[1] + abz * b[2])
    d4 = -(acx * b[0] + acy * b[1] + acz * b[2])
    if d3 >= 0.0 and d4 <= d3:
        out[0], out[1], out[2] = b[0], b[1], b[2]
        return 2
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        out[0], out[1], out[2] = a[0] + v * abx, a[1] + v * aby, a[2] + v * abz
        return 3
    d5 = -(abx * c[0] + aby * c[1] + abz * c[2])
    d6 = -(acx * c[0] + acy * c[1] + acz * c[2])
    if d6 >= 0.0 and d5 <= d6:
        out[0], out[1], out[2] = c[0], c[1], c[2]
        return 4
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        out[0], out[1], out[2] = a[0] + w * acx, a[1] + w * acy, a[2] + w * acz
        return 5
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        out[0] = b[0] + w * (c[0] - b[0])
        out[1] = b[1] + w * (c[1] - b[1])
        out[2] = b[2] + w * (c[2] - b[2])
        return 6
    s = va + vb + vc
    if not s > 0.0:  # degenerate triangle: signal the caller
        return 0
    v = vb / s
    w = vc / s
    out[0] = a[0] + abx * v + acx * w
    out[1] = a[1] + aby * v + acy * w
    out[2] = a[2] + abz * v + acz * w
    return 7


@nb.njit(cache=True)
def _outside(a, b, c, d):
    """Origin strictly on the other side of plane abc than d."""
    nx = (b[1] - a[1]) * (c[2] - a[2]) - (b[2] - a[2]) * (c[1] - a[1])
    ny = (b[2] - a[2]) * (c[0] - a[0]) - (b[0] - a[0]) * (c[2] - a[2])
    nz = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    sp = -(a[0] * nx + a[1] * ny + a[2] * nz)
    sd = (d[0] - a[0]) * nx + (d[1] - a[1]) * ny + (d[2] - a[2]) * nz
    return sp * sd < 0.0


@nb.njit(cache=True)
def _face(f):
    """Face f of a tetrahedron (three vertices) and the opposite vertex."""
    if f == 0:
        return 0, 1, 2, 3
    if f == 1:
        return 0, 2, 3, 1
    if f == 2:
        return 0, 3, 1, 2
    return 1, 3, 2, 0


@nb.njit(cache=True)
def _reduce(S, n, v, tmp, tri):
    """Closest point v of simplex S[:n] to the origin; keeps its supporting vertices.

    Returns the new size, 0 when the origin is inside (or the simplex degenerate).
    """
    if n == 1:
        v[0], v[1], v[2] = S[0, 0], S[0, 1], S[0, 2]
        return 1
    if n == 2:
        a = S[0]
        b = S[1]
        abx, aby, abz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
        L = abx * abx + aby * aby + abz * abz
        t = 0.0 if L <= 0.0 else _clamp01(-(a[0] * abx + a[1] * aby + a[2] * abz) / L)
        v[0], v[1], v[2] = a[0] + t * abx, a[1] + t * aby, a[2] + t * abz
        if t <= 0.0:
            return 1
        if t >= 1.0:
            S[0, :] = S[1, :]
            return 1
        return 2
    if n == 3:
        m = _closest_triangle(S[0], S[1], S[2], v)
        if m == 0:
            return 0
        k = 0
        for i in range(3):
            if m & (1 << i):
                tri[k, :] = S[i, :]
                k += 1
        S[:k, :] = tri[:k, :]
        return k
    # tetrahedron
    best = np.inf
    bestm = -1
    bestf = -1
    for f in range(4):
        i0, i1, i2, i3 = _face(f)
        if _outside(S[i0], S[i1], S[i2], S[i3]):
            m = _closest_triangle(S[i0], S[i1], S[i2], tmp)
            if m == 0:
                return 0
            dd = _dot(tmp, tmp)
            if dd < best:
                best = dd
                bestm = m
                bestf = f
                v[0], v[1], v[2] = tmp[0], tmp[1], tmp[2]
    if bestm < 0:
        return 0
    i0, i1, i2, _ = _face(bestf)
    k = 0
    for i in range(3):
        if bestm & (1 << i):
            src = i0 if i == 0 else (i1 if i == 1 else i2)
            tri[k, :] = S[src, :]
            k += 1
    S[:k, :] = tri[:k, :]
    return k


@nb.njit(cache=True)
def gjk_core_distance(kind, prm, Rw, tw, i, j, S, v, tmp, tri):
    """Distance between the cores of geometries i and j; returns (distance, status).

    status 0: converged; 1: the cores intersect (or a degenerate simplex);
    2: no convergence (the distance is then an upper bound).
    """
    vx, vy, vz = tw[i, 0] - tw[j, 0], tw[i, 1] - tw[j, 1], tw[i, 2] - tw[j, 2]
    if vx == 0.0 and vy == 0.0 and vz == 0.0:
        vx = 1.0
    ax, ay, az = _support(kind, prm, i, Rw, tw, -vx, -vy, -vz)
    bx, by, bz = _support(kind, prm, j, Rw, tw, vx, vy, vz)
    S[0, 0], S[0, 1], S[0, 2] = ax - bx, ay - by, az - bz
    n = 1
    v[0], v[1], v[2] = S[0, 0], S[0, 1], S[0, 2]
    for _ in range(GJK_MAX_ITER):
        vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        if vv < 1e-24:
            return 0.0, 1
        ax, ay, az = _support(kind, prm, i, Rw, tw, -v[0], -v[1], -v[2])
        bx, by, bz = _support(kind, prm, j, Rw, tw, v[0], v[1], v[2])
        wx, wy, wz = ax - bx, ay - by, az - bz
        if vv - (v[0] * wx + v[1] * wy + v[2] * wz) <= GJK_REL_TOL * vv:
            return math.sqrt(vv), 0
        for k in range(n):  # a repeated vertex: no progress possible, v is optimal
            if S[k, 0] == wx and S[k, 1] == wy and S[k, 2] == wz:
                return math.sqrt(vv), 0
        S[n, 0], S[n, 1], S[n, 2] = wx, wy, wz
        n = _reduce(S, n + 1, v, tmp, tri)
        if n == 0:
            return 0.0, 1
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]), 2


@nb.njit(cache=True)
def _fk(q, b, base, origins, J, P):
    """Joint placements J [13, 3, 4] of configuration q[b] (bases [2, 3, 4], origins [6, 3, 4])."""
    for a in range(2):
        for r in range(3):  # parent frame of joint1 = the arm's base
            for c in range(4):
                P[r, c] = base[a, r, c]
        for i in range(6):
            ci = math.cos(q[b, 6 * a + i])
            si = math.sin(q[b, 6 * a + i])
            out = 1 + 6 * a + i
            for r in range(3):
                # M = P @ origin_i
                m0 = P[r, 0] * origins[i, 0, 0] + P[r, 1] * origins[i, 1, 0] + P[r, 2] * origins[i, 2, 0]
                m1 = P[r, 0] * origins[i, 0, 1] + P[r, 1] * origins[i, 1, 1] + P[r, 2] * origins[i, 2, 1]
                m2 = P[r, 0] * origins[i, 0, 2] + P[r, 1] * origins[i, 1, 2] + P[r, 2] * origins[i, 2, 2]
                m3 = P[r, 0] * origins[i, 0, 3] + P[r, 1] * origins[i, 1, 3] + P[r, 2] * origins[i, 2, 3] + P[r, 3]
                # then Rz(q_i)
                J[out, r, 0] = m0 * ci + m1 * si
                J[out, r, 1] = m1 * ci - m0 * si
                J[out, r, 2] = m2
                J[out, r, 3] = m3
            for r in range(3):
                for c in range(4):
                    P[r, c] = J[out, r, c]
    for r in range(3):
        for c in range(4):
            J[0, r, c] = 1.0 if r == c else 0.0


@nb.njit(cache=True)
def _exact(p, pairs, kind, prm, core_r, Rw, tw, S, v, tmp, tri):
    """Exact signed distance of pair p; status as gjk_core_distance (0 for capsule pairs)."""
    i = pairs[p, 0]
    j = pairs[p, 1]
    if kind[i] == CAPSULE and kind[j] == CAPSULE:
        hi = prm[i, 1]
        hj = prm[j, 1]
        zi0, zi1, zi2 = Rw[i, 0, 2] * hi, Rw[i, 1, 2] * hi, Rw[i, 2, 2] * hi
        zj0, zj1, zj2 = Rw[j, 0, 2] * hj, Rw[j, 1, 2] * hj, Rw[j, 2, 2] * hj
        d = seg_seg_dist(tw[i, 0] - zi0, tw[i, 1] - zi1, tw[i, 2] - zi2,
                         tw[i, 0] + zi0, tw[i, 1] + zi1, tw[i, 2] + zi2,
                         tw[j, 0] - zj0, tw[j, 1] - zj1, tw[j, 2] - zj2,
                         tw[j, 0] + zj0, tw[j, 1] + zj1, tw[j, 2] + zj2)
        return d - core_r[i] - core_r[j], 0
    dc, status = gjk_core_distance(kind, prm, Rw, tw, i, j, S, v, tmp, tri)
    return dc - core_r[i] - core_r[j], status


@nb.njit(cache=True)
def _group_minima(q, base, origins, joint, local, kind, prm, rad, pairs, group, dmin, arg, fb):
    B = q.shape[0]
    G = joint.shape[0]
    P = pairs.shape[0]
    ng = dmin.shape[1]
    J = np.empty((13, 3, 4))
    Pbuf = np.empty((3, 4))
    Rw = np.empty((G, 3, 3))
    tw = np.empty((G, 3))
    lb = np.empty(P)
    seed_lb = np.empty(ng)
    seed = np.empty(ng, dtype=np.int64)
    S = np.empty((4, 3))
    v = np.empty(3)
    tmp = np.empty(3)
    tri = np.empty((3, 3))
    core_r = np.empty(G)
    for g in range(G):
        core_r[g] = prm[g, 0] if kind[g] == CAPSULE else 0.0
    nfb = 0
    for b in range(B):
        _fk(q, b, base, origins, J, Pbuf)
        for g in range(G):
            jj = joint[g]
            for r in range(3):
                for c in range(3):
                    Rw[g, r, c] = (J[jj, r, 0] * local[g, 0, c] + J[jj, r, 1] * local[g, 1, c]
                                   + J[jj, r, 2] * local[g, 2, c])
                tw[g, r] = (J[jj, r, 0] * local[g, 0, 3] + J[jj, r, 1] * local[g, 1, 3]
                            + J[jj, r, 2] * local[g, 2, 3] + J[jj, r, 3])
        for k in range(ng):
            dmin[b, k] = np.inf
            arg[b, k] = -1
            seed_lb[k] = np.inf
            seed[k] = -1
        for p in range(P):
            i = pairs[p, 0]
            j = pairs[p, 1]
            dx = tw[i, 0] - tw[j, 0]
            dy = tw[i, 1] - tw[j, 1]
            dz = tw[i, 2] - tw[j, 2]
            lb[p] = math.sqrt(dx * dx + dy * dy + dz * dz) - rad[i] - rad[j]
            k = group[p]
            if lb[p] < seed_lb[k]:
                seed_lb[k] = lb[p]
                seed[k] = p
        # the pair with the lowest bound of each group first: a tight bound early
        for k in range(ng):
            p = seed[k]
            if p < 0:
                continue
            d, status = _exact(p, pairs, kind, prm, core_r, Rw, tw, S, v, tmp, tri)
            if status != 0:
                if nfb < fb.shape[0]:
                    fb[nfb, 0] = b
                    fb[nfb, 1] = p
                nfb += 1
            dmin[b, k] = d
            arg[b, k] = p
        for p in range(P):
            k = group[p]
            if lb[p] >= dmin[b, k] or p == seed[k]:
                continue
            d, status = _exact(p, pairs, kind, prm, core_r, Rw, tw, S, v, tmp, tri)
            if status != 0:
                # an upper bound of the true signed distance; the caller asks Coal
                if nfb < fb.shape[0]:
                    fb[nfb, 0] = b
                    fb[nfb, 1] = p
                nfb += 1
            if d < dmin[b, k]:
                dmin[b, k] = d
                arg[b, k] = p
    return nfb


def group_minima(q, base, origins, joint, local, kind, params, radius, pairs, group, n_groups):
    """Exact per-group minimum signed distance for configurations q [B, 12].

    Args:
        q: [B, 12] configurations; base [2, 3, 4]: arm base placements; origins [6, 3, 4]:
            joint origins of the xArm6 (pinocchio's joint placements, axis z).
        joint [G], local [G, 3, 4]: attachments; kind [G], params [G, 3], radius [G]
            (bounding radius around the local origin): geometry.
        pairs [P, 2], group [P]: checked pairs.
    Returns:
        dmin [B, n_groups], argmin [B, n_groups] (pair index, -1 where the group is empty)
        and the (configuration, pair) rows [K, 2] that need Coal's penetration depth.
    """
    B = q.shape[0]
    dmin = np.empty((B, n_groups))
    arg = np.empty((B, n_groups), dtype=np.int64)
    fb = np.empty((1024, 2), dtype=np.int64)
    args = (np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(base, dtype=float),
            np.ascontiguousarray(origins, dtype=float), np.ascontiguousarray(joint, dtype=np.int64),
            np.ascontiguousarray(local, dtype=float), kind, params, radius,
            np.ascontiguousarray(pairs, dtype=np.int64), np.ascontiguousarray(group, dtype=np.int64))
    n = _group_minima(*args, dmin, arg, fb)
    if n > fb.shape[0]:
        fb = np.empty((n, 2), dtype=np.int64)
        n = _group_minima(*args, dmin, arg, fb)
    return dmin, arg, fb[:n]
