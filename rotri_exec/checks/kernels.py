"""Compiled (numba) exact distance kernel: all pairs of a batch of configurations.

Per configuration and pair group it returns the exact minimum signed distance, by
branch and bound: a pair is skipped when a lower bound of its distance is not below the
group's best so far, which cannot change the minimum. Lower bounds: bounding spheres
(``|c_a - c_b| - R_a - R_b``) and, along a path, the pair's previous distance minus the
most its two bodies can have moved (joint displacement times lever arm).

Exact distances: capsule-capsule (and sphere = zero-length capsule) by the closed-form
segment-segment distance (Ericson, Real-Time Collision Detection, 5.1.9), signed for
every overlap since the cores are segments; a shape against a box whose face is the
closest feature by a support-point test (exact, see ``box_face_distance``); otherwise
GJK on the cores (segment, box, cylinder) minus the radii, with Johnson's sub-algorithm
written as Ericson's Voronoi-region tests, warm-started with the previous closest vector.
A pair whose cores intersect (a penetrating box) or whose GJK does not converge is handed
back to the caller, which asks Coal (EPA) for its penetration depth: the kernel never
guesses a depth."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

CAPSULE, BOX, CYLINDER = 0, 1, 2
GJK_MAX_ITER = 64
GJK_REL_TOL = 1e-10  # stop when |v|^2 - v.w <= tol |v|^2: distance error <= tol |v|
LAST_STATS = [0]  # exact pair evaluations of the last group_minima call (for benchmarks)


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


@nb.njit(cache=True, inline="always")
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
def _closest_triangle(S, ia, ib, ic, out):
    """Closest point to the origin on triangle S[ia] S[ib] S[ic] -> out[0:3].

    Returns a vertex mask (bit 0: ia, bit 1: ib, bit 2: ic), 0 for a degenerate triangle.
    Ericson's Voronoi-region tests (Real-Time Collision Detection, 5.1.5).
    """
    ax, ay, az = S[ia, 0], S[ia, 1], S[ia, 2]
    bx, by, bz = S[ib, 0], S[ib, 1], S[ib, 2]
    cx, cy, cz = S[ic, 0], S[ic, 1], S[ic, 2]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    d1 = -(abx * ax + aby * ay + abz * az)
    d2 = -(acx * ax + acy * ay + acz * az)
    if d1 <= 0.0 and d2 <= 0.0:
        out[0], out[1], out[2] = ax, ay, az
        return 1
    d3 = -(abx * bx + aby * by + abz * bz)
    d4 = -(acx * bx + acy * by + acz * bz)
    if d3 >= 0.0 and d4 <= d3:
        out[0], out[1], out[2] = bx, by, bz
        return 2
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        out[0], out[1], out[2] = ax + v * abx, ay + v * aby, az + v * abz
        return 3
    d5 = -(abx * cx + aby * cy + abz * cz)
    d6 = -(acx * cx + acy * cy + acz * cz)
    if d6 >= 0.0 and d5 <= d6:
        out[0], out[1], out[2] = cx, cy, cz
        return 4
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        out[0], out[1], out[2] = ax + w * acx, ay + w * acy, az + w * acz
        return 5
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        out[0], out[1], out[2] = bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
        return 6
    s = va + vb + vc
    if not s > 0.0:  # degenerate triangle: signal the caller
        return 0
    v = vb / s
    w = vc / s
    out[0] = ax + abx * v + acx * w
    out[1] = ay + aby * v + acy * w
    out[2] = az + abz * v + acz * w
    return 7


@nb.njit(cache=True)
def _outside(S, ia, ib, ic, idd):
    """Origin strictly on the other side of plane (S[ia], S[ib], S[ic]) than S[idd]."""
    ax, ay, az = S[ia, 0], S[ia, 1], S[ia, 2]
    ux, uy, uz = S[ib, 0] - ax, S[ib, 1] - ay, S[ib, 2] - az
    wx, wy, wz = S[ic, 0] - ax, S[ic, 1] - ay, S[ic, 2] - az
    nx = uy * wz - uz * wy
    ny = uz * wx - ux * wz
    nz = ux * wy - uy * wx
    sp = -(ax * nx + ay * ny + az * nz)
    sd = (S[idd, 0] - ax) * nx + (S[idd, 1] - ay) * ny + (S[idd, 2] - az) * nz
    return sp * sd < 0.0


@nb.njit(cache=True)
def _keep(S, mask, ia, ib, ic):
    """Compact S to the vertices of ia, ib, ic selected by mask; returns the new size."""
    k = 0
    for bit in range(3):
        if mask & (1 << bit):
            src = ia if bit == 0 else (ib if bit == 1 else ic)
            if src != k:
                S[k, 0], S[k, 1], S[k, 2] = S[src, 0], S[src, 1], S[src, 2]
            k += 1
    return k


@nb.njit(cache=True)
def _reduce(S, n, v, tmp):
    """Closest point v of simplex S[:n] to the origin; keeps its supporting vertices.

    Returns the new size, 0 when the origin is inside (or the simplex degenerate).
    """
    if n == 1:
        v[0], v[1], v[2] = S[0, 0], S[0, 1], S[0, 2]
        return 1
    if n == 2:
        ax, ay, az = S[0, 0], S[0, 1], S[0, 2]
        abx, aby, abz = S[1, 0] - ax, S[1, 1] - ay, S[1, 2] - az
        L = abx * abx + aby * aby + abz * abz
        t = 0.0 if L <= 0.0 else _clamp01(-(ax * abx + ay * aby + az * abz) / L)
        v[0], v[1], v[2] = ax + t * abx, ay + t * aby, az + t * abz
        if t <= 0.0:
            return 1
        if t >= 1.0:
            S[0, 0], S[0, 1], S[0, 2] = S[1, 0], S[1, 1], S[1, 2]
            return 1
        return 2
    if n == 3:
        m = _closest_triangle(S, 0, 1, 2, v)
        if m == 0:
            return 0
        return _keep(S, m, 0, 1, 2)
    # tetrahedron: the closest of the faces that the origin lies outside of
    best = np.inf
    bestm = -1
    b0 = b1 = b2 = 0
    for f in range(4):
        if f == 0:
            i0, i1, i2, i3 = 0, 1, 2, 3
        elif f == 1:
            i0, i1, i2, i3 = 0, 2, 3, 1
        elif f == 2:
            i0, i1, i2, i3 = 0, 3, 1, 2
        else:
            i0, i1, i2, i3 = 1, 3, 2, 0
        if _outside(S, i0, i1, i2, i3):
            m = _closest_triangle(S, i0, i1, i2, tmp)
            if m == 0:
                return 0
            dd = tmp[0] * tmp[0] + tmp[1] * tmp[1] + tmp[2] * tmp[2]
            if dd < best:
                best = dd
                bestm = m
                b0, b1, b2 = i0, i1, i2
                v[0], v[1], v[2] = tmp[0], tmp[1], tmp[2]
    if bestm < 0:
        return 0
    # copy the kept vertices out first: compaction in place could overwrite a source
    k = 0
    for bit in range(3):
        if bestm & (1 << bit):
            src = b0 if bit == 0 else (b1 if bit == 1 else b2)
            tmp[0], tmp[1], tmp[2] = S[src, 0], S[src, 1], S[src, 2]
            S[4 + k, 0], S[4 + k, 1], S[4 + k, 2] = tmp[0], tmp[1], tmp[2]
            k += 1
    for r in range(k):
        S[r, 0], S[r, 1], S[r, 2] = S[4 + r, 0], S[4 + r, 1], S[4 + r, 2]
    return k


@nb.njit(cache=True)
def gjk_core_distance(kind, prm, Rw, tw, i, j, S, v, tmp, v0x, v0y, v0z):
    """Distance between the cores of geometries i and j; returns (distance, status).

    (v0x, v0y, v0z): initial direction (the previous closest vector warm-starts a densely
    sampled path; zero: the centres' difference). On return ``v`` holds the closest vector.
    status 0: converged; 1: the cores intersect (or a degenerate simplex);
    2: no convergence (the distance is then an upper bound).
    """
    vx, vy, vz = v0x, v0y, v0z
    if vx == 0.0 and vy == 0.0 and vz == 0.0:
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
        n = _reduce(S, n + 1, v, tmp)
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
def box_face_distance(kind, prm, Rw, tw, gb, ga):
    """Exact core distance of shape ga to box gb when a face of the box is the closest feature.

    In the box frame, take the face whose plane the centre of ga is farthest outside of, and the
    support point p of ga's core towards that face. Every point of ga lies at least
    ``s p_k - h_k`` beyond the face plane and every point of the box lies behind it, so that is
    a lower bound; when p projects inside the face, p and its projection attain it: exact.
    Returns (distance, ok); ok False when the test does not apply (GJK decides then).
    """
    cx, cy, cz = tw[ga, 0] - tw[gb, 0], tw[ga, 1] - tw[gb, 1], tw[ga, 2] - tw[gb, 2]
    best = -np.inf
    k = 0
    sgn = 1.0
    for a in range(3):
        ca = Rw[gb, 0, a] * cx + Rw[gb, 1, a] * cy + Rw[gb, 2, a] * cz
        m = abs(ca) - prm[gb, a]
        if m > best:
            best = m
            k = a
            sgn = 1.0 if ca >= 0.0 else -1.0
    if best <= 0.0:
        return 0.0, False
    nx, ny, nz = sgn * Rw[gb, 0, k], sgn * Rw[gb, 1, k], sgn * Rw[gb, 2, k]
    px, py, pz = _support(kind, prm, ga, Rw, tw, -nx, -ny, -nz)
    px, py, pz = px - tw[gb, 0], py - tw[gb, 1], pz - tw[gb, 2]
    dist = px * nx + py * ny + pz * nz - prm[gb, k]
    if dist < 0.0:  # touching (0) is still exact: a resting contact
        return 0.0, False
    for a in range(3):
        if a != k:
            pa = Rw[gb, 0, a] * px + Rw[gb, 1, a] * py + Rw[gb, 2, a] * pz
            if abs(pa) > prm[gb, a]:
                return 0.0, False
    return dist, True


@nb.njit(cache=True)
def _exact(p, pairs, kind, prm, core_r, Rw, tw, S, v, tmp, vc):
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
    if kind[j] == BOX:
        dc, ok = box_face_distance(kind, prm, Rw, tw, j, i)
        if ok:
            return dc - core_r[i] - core_r[j], 0
    if kind[i] == BOX:
        dc, ok = box_face_distance(kind, prm, Rw, tw, i, j)
        if ok:
            return dc - core_r[i] - core_r[j], 0
    dc, status = gjk_core_distance(kind, prm, Rw, tw, i, j, S, v, tmp, vc[p, 0], vc[p, 1], vc[p, 2])
    if status == 0:
        vc[p, 0], vc[p, 1], vc[p, 2] = v[0], v[1], v[2]
    else:
        vc[p, 0], vc[p, 1], vc[p, 2] = 0.0, 0.0, 0.0
    return dc - core_r[i] - core_r[j], status


@nb.njit(cache=True)
def _record(fb, nfb, b, p):
    if nfb < fb.shape[0]:
        fb[nfb, 0] = b
        fb[nfb, 1] = p
    return nfb + 1


@nb.njit(cache=True)
def _group_minima(q, base, origins, lever, joint, local, kind, prm, rad, pairs, group, dmin, arg, fb, stats):
    B = q.shape[0]
    G = joint.shape[0]
    P = pairs.shape[0]
    ng = dmin.shape[1]
    J = np.empty((13, 3, 4))
    Pbuf = np.empty((3, 4))
    Rw = np.empty((G, 3, 3))
    tw = np.empty((G, 3))
    vc = np.zeros((P, 3))  # GJK warm start: the previous closest vector of each pair
    cache = np.empty(P)  # a lower bound of each pair's distance at the previous configuration
    seed = np.full(ng, -1, dtype=np.int64)
    seed_lb = np.empty(ng)
    motion = np.zeros(3)  # per side (left arm, right arm, world-fixed): bound of any point's motion
    S = np.empty((7, 3))  # simplex (4) + scratch (3)
    v = np.empty(3)
    tmp = np.empty(3)
    core_r = np.empty(G)
    side = np.empty(G, dtype=np.int64)
    for g in range(G):
        core_r[g] = prm[g, 0] if kind[g] == CAPSULE else 0.0
        side[g] = 2 if joint[g] == 0 else (0 if joint[g] <= 6 else 1)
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
        if b == 0:
            # bounding-sphere bounds; the lowest of each group is evaluated first
            for k in range(ng):
                seed[k] = -1
                seed_lb[k] = np.inf
            for p in range(P):
                i = pairs[p, 0]
                j = pairs[p, 1]
                dx = tw[i, 0] - tw[j, 0]
                dy = tw[i, 1] - tw[j, 1]
                dz = tw[i, 2] - tw[j, 2]
                cache[p] = math.sqrt(dx * dx + dy * dy + dz * dz) - rad[i] - rad[j]
                k = group[p]
                if cache[p] < seed_lb[k]:
                    seed_lb[k] = cache[p]
                    seed[k] = p
        else:
            # a point moves at most sum_j |dq_j| lever_j: distances change at most that much
            m0 = 0.0
            m1 = 0.0
            for jq in range(6):
                m0 += abs(q[b, jq] - q[b - 1, jq]) * lever[jq]
                m1 += abs(q[b, 6 + jq] - q[b - 1, 6 + jq]) * lever[6 + jq]
            motion[0] = m0
            motion[1] = m1
            for p in range(P):
                cache[p] -= motion[side[pairs[p, 0]]] + motion[side[pairs[p, 1]]]
            for k in range(ng):  # the previous nearest pair of each group first
                seed[k] = arg[b - 1, k]
        for k in range(ng):
            dmin[b, k] = np.inf
            arg[b, k] = -1
            p = seed[k]
            if p < 0:
                continue
            d, status = _exact(p, pairs, kind, prm, core_r, Rw, tw, S, v, tmp, vc)
            stats[0] += 1
            if status != 0:
                nfb = _record(fb, nfb, b, p)
                cache[p] = -np.inf
            else:
                cache[p] = d - 1e-9
            dmin[b, k] = d
            arg[b, k] = p
        for p in range(P):
            k = group[p]
            if cache[p] >= dmin[b, k] or p == seed[k]:
                continue
            i = pairs[p, 0]
            j = pairs[p, 1]
            dx = tw[i, 0] - tw[j, 0]
            dy = tw[i, 1] - tw[j, 1]
            dz = tw[i, 2] - tw[j, 2]
            lb = math.sqrt(dx * dx + dy * dy + dz * dz) - rad[i] - rad[j]
            if lb > cache[p]:
                cache[p] = lb
            if lb >= dmin[b, k]:
                continue
            d, status = _exact(p, pairs, kind, prm, core_r, Rw, tw, S, v, tmp, vc)
            stats[0] += 1
            if status != 0:
                # an upper bound of the true signed distance; the caller asks Coal
                nfb = _record(fb, nfb, b, p)
                cache[p] = -np.inf
            else:
                cache[p] = d - 1e-9
            if d < dmin[b, k]:
                dmin[b, k] = d
                arg[b, k] = p
    return nfb


def group_minima(q, base, origins, lever, joint, local, kind, params, radius, pairs, group, n_groups):
    """Exact per-group minimum signed distance for configurations q [B, 12].

    Consecutive configurations share work: a pair's distance changes by at most the motion
    bound of its two bodies (``lever``), so the previous distance minus that bound is a
    lower bound that skips most pairs of a densely sampled path (a bound, never a guess).

    Args:
        q: [B, 12] configurations; base [2, 3, 4]: arm base placements; origins [6, 3, 4]:
            joint origins of the xArm6 (pinocchio's joint placements, axis z);
            lever [12]: lever-arm bounds of the joints [m] (GeometrySet.lever_arms).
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
            np.ascontiguousarray(origins, dtype=float), np.ascontiguousarray(lever, dtype=float),
            np.ascontiguousarray(joint, dtype=np.int64),
            np.ascontiguousarray(local, dtype=float), kind, params, radius,
            np.ascontiguousarray(pairs, dtype=np.int64), np.ascontiguousarray(group, dtype=np.int64))
    stats = np.zeros(2, dtype=np.int64)
    n = _group_minima(*args, dmin, arg, fb, stats)
    if n > fb.shape[0]:
        fb = np.empty((n, 2), dtype=np.int64)
        stats[:] = 0
        n = _group_minima(*args, dmin, arg, fb, stats)
    LAST_STATS[0] = int(stats[0])
    return dmin, arg, fb[:n]
