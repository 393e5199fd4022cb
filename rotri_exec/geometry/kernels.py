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
guesses a depth.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .gjk import BOX, CAPSULE, CYLINDER, box_face_distance, gjk_core_distance, seg_seg_dist  # noqa: F401

COHERENT = 0.05  # [m] above this motion bound between consecutive configurations, bounds restart
LAST_STATS = [0]  # exact pair evaluations of the last group_minima call (for benchmarks)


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
def _place(J, joint, local, g, Rw, tw):
    """World placement of geometry g: Rw[g], tw[g] = J[joint[g]] @ local[g]."""
    jj = joint[g]
    for r in range(3):
        for c in range(3):
            Rw[g, r, c] = J[jj, r, 0] * local[g, 0, c] + J[jj, r, 1] * local[g, 1, c] + J[jj, r, 2] * local[g, 2, c]
        tw[g, r] = (J[jj, r, 0] * local[g, 0, 3] + J[jj, r, 1] * local[g, 1, 3]
                    + J[jj, r, 2] * local[g, 2, 3] + J[jj, r, 3])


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


@nb.njit(cache=True, inline="always")
def _bound(p, b, pairs, J, joint, local, rad, placed, Rw, tw):
    """Lower bound of pair p's distance at configuration b: the distance of its geometries'
    bounding-sphere centres less both radii (each geometry placed once per configuration)."""
    i = pairs[p, 0]
    j = pairs[p, 1]
    if placed[i] != b:
        _place(J, joint, local, i, Rw, tw)
        placed[i] = b
    if placed[j] != b:
        _place(J, joint, local, j, Rw, tw)
        placed[j] = b
    dx = tw[i, 0] - tw[j, 0]
    dy = tw[i, 1] - tw[j, 1]
    dz = tw[i, 2] - tw[j, 2]
    return math.sqrt(dx * dx + dy * dy + dz * dz) - rad[i] - rad[j]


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
    placed = np.full(G, -1, dtype=np.int64)  # the configuration each geometry was last placed for
    for g in range(G):
        core_r[g] = prm[g, 0] if kind[g] == CAPSULE else 0.0
        side[g] = 2 if joint[g] == 0 else (0 if joint[g] <= 6 else 1)
    ps0 = np.empty(P, dtype=np.int64)  # the sides (left arm, right arm, world) of each pair's bodies
    ps1 = np.empty(P, dtype=np.int64)
    for p in range(P):
        ps0[p] = side[pairs[p, 0]]
        ps1[p] = side[pairs[p, 1]]
    nfb = 0
    for b in range(B):
        _fk(q, b, base, origins, J, Pbuf)
        m0 = np.inf
        m1 = np.inf
        if b > 0:
            # a point moves at most sum_j |dq_j| lever_j: distances change at most that much
            m0 = 0.0
            m1 = 0.0
            for jq in range(6):
                m0 += abs(q[b, jq] - q[b - 1, jq]) * lever[jq]
                m1 += abs(q[b, 6 + jq] - q[b - 1, 6 + jq]) * lever[6 + jq]
        if m0 + m1 > COHERENT:
            # not a path (or its start): bounding-sphere bounds; the lowest of each group first
            motion[0] = 0.0
            motion[1] = 0.0
            for g in range(G):
                _place(J, joint, local, g, Rw, tw)
                placed[g] = b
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
            motion[0] = m0  # the bounds are lowered by the motion in the pair loop below
            motion[1] = m1
            for k in range(ng):  # the previous nearest pair of each group first
                seed[k] = arg[b - 1, k]
        for k in range(ng):
            dmin[b, k] = np.inf
            arg[b, k] = -1
            p = seed[k]
            if p < 0:
                continue
            for g in (pairs[p, 0], pairs[p, 1]):  # geometry placed lazily: most pairs need none
                if placed[g] != b:
                    _place(J, joint, local, g, Rw, tw)
                    placed[g] = b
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
            if p == seed[k]:
                continue
            c = cache[p] - (motion[ps0[p]] + motion[ps1[p]])
            cache[p] = c
            if c >= dmin[b, k]:
                continue
            lb = _bound(p, b, pairs, J, joint, local, rad, placed, Rw, tw)
            cache[p] = max(cache[p], lb)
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


@nb.njit(cache=True)
def _close_pairs(q, base, origins, lever, joint, local, kind, prm, rad, pairs, threshold, out_b, out_p, out_d,
                 out_s):
    B = q.shape[0]
    G = joint.shape[0]
    P = pairs.shape[0]
    J = np.empty((13, 3, 4))
    Pbuf = np.empty((3, 4))
    Rw = np.empty((G, 3, 3))
    tw = np.empty((G, 3))
    vc = np.zeros((P, 3))
    S = np.empty((7, 3))
    v = np.empty(3)
    tmp = np.empty(3)
    core_r = np.empty(G)
    side = np.empty(G, dtype=np.int64)
    placed = np.full(G, -1, dtype=np.int64)
    for g in range(G):
        core_r[g] = prm[g, 0] if kind[g] == CAPSULE else 0.0
        side[g] = 2 if joint[g] == 0 else (0 if joint[g] <= 6 else 1)
    cache = np.full(P, -np.inf)  # a lower bound of each pair's distance at the previous configuration
    motion = np.zeros(3)  # per side (left arm, right arm, world-fixed): bound of any point's motion
    n = 0
    cap = out_b.shape[0]
    for b in range(B):
        _fk(q, b, base, origins, J, Pbuf)
        motion[0] = np.inf
        motion[1] = np.inf
        if b > 0:
            # a point moves at most sum_j |dq_j| lever_j: a distance drops at most that much
            motion[0] = 0.0
            motion[1] = 0.0
            for jq in range(6):
                motion[0] += abs(q[b, jq] - q[b - 1, jq]) * lever[jq]
                motion[1] += abs(q[b, 6 + jq] - q[b - 1, 6 + jq]) * lever[6 + jq]
        for p in range(P):
            i = pairs[p, 0]
            j = pairs[p, 1]
            c = cache[p] - (motion[side[i]] + motion[side[j]])
            if c >= threshold:
                cache[p] = c
                continue
            lb = _bound(p, b, pairs, J, joint, local, rad, placed, Rw, tw)
            if lb >= threshold:
                cache[p] = max(c, lb)
                continue
            d, status = _exact(p, pairs, kind, prm, core_r, Rw, tw, S, v, tmp, vc)
            cache[p] = -np.inf if status != 0 else d - 1e-9
            if status != 0 or d < threshold:
                if n < cap:
                    out_b[n] = b
                    out_p[n] = p
                    out_d[n] = d
                    out_s[n] = status
                n += 1
    return n


def close_pairs(q, base, origins, lever, joint, local, kind, params, radius, pairs, threshold):
    """Every checked pair closer than ``threshold`` at each configuration of q [B, 12].

    The same exact distances as :func:`group_minima`, without its per-group pruning: every
    close pair is returned. A pair is skipped where a lower bound of its distance is not
    below the threshold: bounding spheres, or along a path the pair's previous distance less
    the most its two bodies can have moved (joint displacement times ``lever`` [12]).

    Returns:
        (config index [K], pair index [K], signed distance [K], status [K]): status != 0 marks
        a pair whose cores intersect or whose GJK did not converge (its distance is an upper
        bound): the caller asks Coal for it.
    """
    args = (np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(base, dtype=float),
            np.ascontiguousarray(origins, dtype=float), np.ascontiguousarray(lever, dtype=float),
            np.ascontiguousarray(joint, dtype=np.int64),
            np.ascontiguousarray(local, dtype=float), kind, params, radius,
            np.ascontiguousarray(pairs, dtype=np.int64), float(threshold))
    cap = max(256, 16 * q.shape[0])
    while True:
        ob = np.empty(cap, np.int64)
        op = np.empty(cap, np.int64)
        od = np.empty(cap)
        os_ = np.empty(cap, np.int64)
        n = _close_pairs(*args, ob, op, od, os_)
        if n <= cap:
            return ob[:n], op[:n], od[:n], os_[:n]
        cap = n


@nb.njit(cache=True, inline="always")
def _box_bound(prm, rad, Rw, tw, k, o):
    """Lower bound of the signed distance of geometry o to the box k (both placed): the signed
    distance of o's bounding-sphere centre to the box (negative inside) less its radius."""
    out2 = 0.0
    inside = -np.inf
    for c in range(3):
        x = ((tw[o, 0] - tw[k, 0]) * Rw[k, 0, c] + (tw[o, 1] - tw[k, 1]) * Rw[k, 1, c]
             + (tw[o, 2] - tw[k, 2]) * Rw[k, 2, c])
        e = abs(x) - prm[k, c]
        if e > 0.0:
            out2 += e * e
        inside = max(inside, e)
    return math.sqrt(out2) + min(inside, 0.0) - rad[o]


@nb.njit(cache=True)
def _first_closer(q, base, origins, joint, local, kind, prm, rad, pairs, margin, start):
    G = joint.shape[0]
    P = pairs.shape[0]
    J = np.empty((13, 3, 4))
    Pbuf = np.empty((3, 4))
    Rw = np.empty((G, 3, 3))
    tw = np.empty((G, 3))
    vc = np.zeros((P, 3))
    S = np.empty((7, 3))
    v = np.empty(3)
    tmp = np.empty(3)
    core_r = np.empty(G)
    _fk(q, 0, base, origins, J, Pbuf)
    for g in range(G):  # one configuration: every geometry is placed (cheaper than lazily)
        core_r[g] = prm[g, 0] if kind[g] == CAPSULE else 0.0
        _place(J, joint, local, g, Rw, tw)
    for p in range(start, P):
        i = pairs[p, 0]
        j = pairs[p, 1]
        dx = tw[i, 0] - tw[j, 0]
        dy = tw[i, 1] - tw[j, 1]
        dz = tw[i, 2] - tw[j, 2]
        if math.sqrt(dx * dx + dy * dy + dz * dz) - rad[i] - rad[j] >= margin[p]:
            continue
        # a world-fixed box (the table): the point-box bound
        if kind[j] == BOX and joint[j] == 0 and _box_bound(prm, rad, Rw, tw, j, i) >= margin[p]:
            continue
        if kind[i] == BOX and joint[i] == 0 and _box_bound(prm, rad, Rw, tw, i, j) >= margin[p]:
            continue
        d, status = _exact(p, pairs, kind, prm, core_r, Rw, tw, S, v, tmp, vc)
        if d < margin[p]:  # (a failed pair's distance is an upper bound: below the margin, a verdict)
            return p, 0
        if status != 0:
            return p, status
    return -1, 0


def first_closer(q, base, origins, joint, local, kind, params, radius, pairs, margin, start: int = 0):
    """The first pair ``p >= start`` closer than ``margin[p]`` at the configuration q [1, 12]:
    (p, 0), or (p, status != 0) for a pair whose cores intersect or whose GJK did not converge
    with an upper bound not below its margin (the caller asks Coal, then goes on from p + 1), or
    (-1, 0) when none is. Arguments as :func:`group_minima` (C-contiguous float64 and int64
    arrays, as a layout holds them: the planner calls this per state, no copies), ``margin`` [P] [m]."""
    p, status = _first_closer(q, base, origins, joint, local, kind, params, radius, pairs, margin, start)
    return int(p), int(status)
