"""Compiled inner loop of the batched IK (numba): FK, Jacobian and damped Newton per problem.

The same iteration as :meth:`rotri_exec.ik.BatchIK.iterate_numpy` (the tests check that both
give the same solutions), written as one compiled loop over the problems so that no numpy
call is paid per joint and iteration. Compiled on first use and cached on disk.
"""

from __future__ import annotations

import math

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; keep the numpy path usable
    numba = None


def _iterate(q0, Rt, pt, lower, upper, oR, ot, tool_z, max_iter, tight_p, tight_r, damping, max_step):
    B = q0.shape[0]
    q_out = q0.copy()
    ep_out = np.empty(B)
    er_out = np.empty(B)
    its_out = 0
    R = np.empty((3, 3))
    Rn = np.empty((3, 3))
    E = np.empty((3, 3))
    zs = np.empty((6, 3))
    ps = np.empty((6, 3))
    J = np.empty((6, 6))
    A = np.empty((6, 6))
    L = np.empty((6, 6))
    e = np.empty(6)
    y = np.empty(6)
    dq = np.empty(6)
    for b in range(B):
        q = q_out[b]
        for it in range(max_iter + 1):
            # forward kinematics from the joint table
            for r in range(3):
                for c in range(3):
                    R[r, c] = 1.0 if r == c else 0.0
            px = 0.0
            py = 0.0
            pz = 0.0
            for i in range(6):
                px += R[0, 0] * ot[i, 0] + R[0, 1] * ot[i, 1] + R[0, 2] * ot[i, 2]
                py += R[1, 0] * ot[i, 0] + R[1, 1] * ot[i, 1] + R[1, 2] * ot[i, 2]
                pz += R[2, 0] * ot[i, 0] + R[2, 1] * ot[i, 1] + R[2, 2] * ot[i, 2]
                for r in range(3):
                    for c in range(3):
                        Rn[r, c] = R[r, 0] * oR[i, 0, c] + R[r, 1] * oR[i, 1, c] + R[r, 2] * oR[i, 2, c]
                cq = math.cos(q[i])
                sq = math.sin(q[i])
                for r in range(3):
                    x = Rn[r, 0]
                    yy = Rn[r, 1]
                    R[r, 0] = x * cq + yy * sq
                    R[r, 1] = yy * cq - x * sq
                    R[r, 2] = Rn[r, 2]
                    zs[i, r] = R[r, 2]
                ps[i, 0] = px
                ps[i, 1] = py
                ps[i, 2] = pz
            tx = px + R[0, 2] * tool_z
            ty = py + R[1, 2] * tool_z
            tz = pz + R[2, 2] * tool_z
            # error: position, and the rotation vector of Rt R^T
            e[0] = pt[b, 0] - tx
            e[1] = pt[b, 1] - ty
            e[2] = pt[b, 2] - tz
            for r in range(3):
                for c in range(3):
                    E[r, c] = Rt[b, r, 0] * R[c, 0] + Rt[b, r, 1] * R[c, 1] + Rt[b, r, 2] * R[c, 2]
            vx = 0.5 * (E[2, 1] - E[1, 2])
            vy = 0.5 * (E[0, 2] - E[2, 0])
            vz = 0.5 * (E[1, 0] - E[0, 1])
            s = math.sqrt(vx * vx + vy * vy + vz * vz)
            cth = 0.5 * (E[0, 0] + E[1, 1] + E[2, 2] - 1.0)
            th = math.atan2(s, cth)
            if cth < -0.99 and s < 1e-6:  # near pi: push along the axis of largest diagonal
                k = 0
                if E[1, 1] > E[k, k]:
                    k = 1
                if E[2, 2] > E[k, k]:
                    k = 2
                vx = 1.0 if k == 0 else 0.0
                vy = 1.0 if k == 1 else 0.0
                vz = 1.0 if k == 2 else 0.0
                f = math.pi
            else:
                f = th / s if s > 1e-9 else 1.0
            e[3] = vx * f
            e[4] = vy * f
            e[5] = vz * f
            epn = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            ern = math.sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5])
            ep_out[b] = epn
            er_out[b] = ern
            if it > its_out:
                its_out = it
            if it == max_iter or (epn < tight_p and ern < tight_r):
                break
            # Jacobian (world-aligned at the TCP), rows v then w
            for i in range(6):
                dx = tx - ps[i, 0]
                dy = ty - ps[i, 1]
                dz = tz - ps[i, 2]
                J[0, i] = zs[i, 1] * dz - zs[i, 2] * dy
                J[1, i] = zs[i, 2] * dx - zs[i, 0] * dz
                J[2, i] = zs[i, 0] * dy - zs[i, 1] * dx
                J[3, i] = zs[i, 0]
                J[4, i] = zs[i, 1]
                J[5, i] = zs[i, 2]
            en2 = 0.0
            for r in range(6):
                en2 += e[r] * e[r]
            lam = damping + 1e-3 * en2
            for r in range(6):
                for c in range(r + 1):
                    acc = 0.0
                    for k in range(6):
                        acc += J[r, k] * J[c, k]
                    A[r, c] = acc
                A[r, r] += lam
            # Cholesky A = L L^T, then solve A y = e
            for r in range(6):
                for c in range(r + 1):
                    acc = A[r, c]
                    for k in range(c):
                        acc -= L[r, k] * L[c, k]
                    if r == c:
                        L[r, r] = math.sqrt(max(acc, 1e-300))
                    else:
                        L[r, c] = acc / L[c, c]
            for r in range(6):
                acc = e[r]
                for k in range(r):
                    acc -= L[r, k] * y[k]
                y[r] = acc / L[r, r]
            for r in range(5, -1, -1):
                acc = y[r]
                for k in range(r + 1, 6):
                    acc -= L[k, r] * y[k]
                y[r] = acc / L[r, r]
            n2 = 0.0
            for i in range(6):
                acc = 0.0
                for r in range(6):
                    acc += J[r, i] * y[r]
                dq[i] = acc
                n2 += acc * acc
            n = math.sqrt(n2)
            scale = max_step / n if n > max_step else 1.0
            for i in range(6):
                v = q[i] + scale * dq[i]
                q[i] = min(max(v, lower[i]), upper[i])
    return q_out, its_out, ep_out, er_out


iterate = numba.njit(cache=True, fastmath=False)(_iterate) if numba is not None else None
