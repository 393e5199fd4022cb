"""Compiled (numba) narrow phase: exact distances between convex cores.

* ``seg_seg_dist``: closed-form segment-segment distance (Ericson, Real-Time Collision
  Detection, 5.1.9): capsules and spheres (zero-length capsules), signed for every overlap
  once the radii are subtracted, since the cores are segments.
* ``box_face_distance``: a shape against a box whose face is the closest feature, by a
  support-point test (exact when it applies, else it says so).
* ``gjk_core_distance``: GJK on the cores (segment, box, cylinder) with Johnson's
  sub-algorithm written as Ericson's Voronoi-region tests, warm-started with the previous
  closest vector; intersecting cores are reported, never given a guessed depth.

Shapes are rows of flat arrays: ``kind[g]``, ``prm[g]`` (capsule: radius, half length;
box: half sides; cylinder: radius, half length), world placement ``Rw[g]`` [3, 3], ``tw[g]`` [3].
No array views in the hot loops (each would cost reference counting).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

CAPSULE, BOX, CYLINDER = 0, 1, 2
GJK_MAX_ITER = 64
GJK_REL_TOL = 1e-10  # stop when |v|^2 - v.w <= tol |v|^2: distance error <= tol |v|


@nb.njit(cache=True)
def _clamp01(x):
    return 0.0 if x < 0.0 else (min(x, 1.0))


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
