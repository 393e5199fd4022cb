"""A compiled TOPP-RA for box constraints: the same discretized problem as toppra's.

toppra's reachability analysis spends ~15-30 us of Python per stage and pass (measured
here: 3.5 ms for 98 stages, 30 ms for 980), which is what keeps a 50-waypoint path above
a few milliseconds. This module solves exactly the problem that ``toppra_solve`` hands
to toppra (per stage: |a_ij u + b_ij x| <= 1 in the interpolation scheme, x <= xmax_i,
rest or a given speed at the start, rest at the end), with the same two passes:

1. backward: controllable sets K_i = [lo_i, hi_i], the x from which stage i+1's set is
   reachable within the constraints. In the (u, x) plane a stage is a 2-D polytope; its
   projection on x is computed exactly by Fourier-Motzkin elimination of u (every pair
   of a lower and an upper bound on u gives one bound on x; the rows come in parallel
   pairs, which halves the work);
2. forward: from x_0, the greatest u that keeps x_{i+1} = x_i + 2 D_i u in K_{i+1}.

Return codes are toppra's ``ParameterizationReturnCode`` values, so that callers see one
set of codes whichever solver ran. The tests check that both solvers agree.
"""

from __future__ import annotations

import numba as nb
import numpy as np

OK, FAIL_UNCONTROLLABLE, ERR_UNKNOWN = 0, 1, 2
TINY_A = 1e-12


@nb.njit(cache=True)
def reachability(A, B, xmax, deltas, x_start, x_end):
    """Time-optimal x = sdot^2 at the gridpoints.

    Each row |a u + b x| <= 1 (a != 0) bounds u between two parallel lines,
    -w + d x <= u <= w + d x with w = 1 / |a|, d = -b / a; rows with a = 0 bound x alone.
    Eliminating u: a pair of rows j, k gives x <= (w_j + w_k) / |d_j - d_k| (independent of
    the next stage: the acceleration-limited maximum), and each row against the next
    stage's set [lo', hi'] (lo' <= x + 2 D u <= hi') gives the bounds below.

    Args:
        A, B: [N+1, m] rows |A u + B x| <= 1 per stage (limits divided out).
        xmax: [N+1] upper bounds on x (velocity limits).
        deltas: [N] gridpoint spacing.
        x_start, x_end: squared path speed at the ends.
    Returns:
        (code, xs [N+1], K [N+1, 2]).
    """
    N = deltas.shape[0]
    m = A.shape[1]
    K = np.empty((N + 1, 2))
    xs = np.full(N + 1, np.nan)
    W = np.empty((N + 1, m))
    D = np.empty((N + 1, m))
    n_rows = np.zeros(N + 1, dtype=np.int64)
    x_rows = np.empty(N + 1)  # bounds on x from rows without u
    for i in range(N + 1):
        hi = xmax[i]
        n = 0
        for j in range(m):
            a = A[i, j]
            b = B[i, j]
            if abs(a) < TINY_A:
                if b != 0.0:
                    hi = min(hi, 1.0 / abs(b))
                continue
            W[i, n] = 1.0 / abs(a)
            D[i, n] = -b / a
            n += 1
        n_rows[i] = n
        x_rows[i] = hi
    K[N, 0] = x_end
    K[N, 1] = x_end
    for i in range(N - 1, -1, -1):
        n = n_rows[i]
        hi = x_rows[i]
        lo = 0.0
        for j in range(n):  # row against row
            wj = W[i, j]
            dj = D[i, j]
            for k in range(j + 1, n):
                dd = abs(dj - D[i, k])
                if dd > 0.0:
                    v = (wj + W[i, k]) / dd
                    hi = min(hi, v)
        c = 0.5 / deltas[i]
        klo = K[i + 1, 0] * c
        khi = K[i + 1, 1] * c
        for j in range(n):  # rows against the next stage's set
            wj = W[i, j]
            dj = D[i, j]
            den = dj + c  # -w_j + d_j x <= (hi' - x) c
            if den > 0.0:
                v = (khi + wj) / den
                hi = min(hi, v)
            den = -c - dj  # (lo' - x) c <= w_j + d_j x
            num = wj - klo
            if den > 0.0:
                v = num / den
                hi = min(hi, v)
            elif den < 0.0:
                v = num / den
                lo = max(lo, v)
            elif num < 0.0:
                return FAIL_UNCONTROLLABLE, xs, K
        if not hi >= lo:
            return FAIL_UNCONTROLLABLE, xs, K
        K[i, 0] = lo
        K[i, 1] = hi
    if x_start > K[0, 1] * (1.0 + 1e-9) + 1e-12 or x_start < K[0, 0] - 1e-12:
        return FAIL_UNCONTROLLABLE, xs, K
    xs[0] = x_start
    for i in range(N):
        x = xs[i]
        u = (K[i + 1, 1] - x) / (2.0 * deltas[i])
        for j in range(n_rows[i]):
            v = W[i, j] + D[i, j] * x
            u = min(u, v)
        x_next = x + 2.0 * deltas[i] * u
        xs[i + 1] = min(K[i + 1, 1], max(K[i + 1, 0], x_next))
    for i in range(N + 1):
        if not np.isfinite(xs[i]):
            return ERR_UNKNOWN, xs, K
    return OK, xs, K


def interpolation_rows(ps: np.ndarray, pss: np.ndarray, gridpoints: np.ndarray, alim: np.ndarray,
                       scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows |A u + B x_i| <= 1 of the joint acceleration limits, interpolation scheme.

    Stage i constrains the acceleration at s_i (q'_i u + q''_i x_i) and at s_{i+1} with the
    stage's u (q'_{i+1} u + q''_{i+1} (x_i + 2 D_i u)), as toppra's
    ``canlinear_colloc_to_interpolate``; the last gridpoint repeats its own row.

    Args:
        ps, pss: [N+1, d] path derivatives at the gridpoints.
        alim: [d] limits; scale: [N+1] tightening factors (>= 1).
    """
    deltas = np.diff(gridpoints)
    w = scale[:, None] / alim[None]
    a0, b0 = ps * w, pss * w
    a1, b1 = np.empty_like(a0), np.empty_like(b0)
    a1[:-1] = (ps[1:] + 2.0 * deltas[:, None] * pss[1:]) * w[1:]
    b1[:-1] = pss[1:] * w[1:]
    a1[-1], b1[-1] = a0[-1], b0[-1]
    return np.ascontiguousarray(np.hstack([a0, a1])), np.ascontiguousarray(np.hstack([b0, b1]))


@nb.njit(cache=True)
def stage_ratios(coef, knots, interval, ss, sd, us, vel, acc, n_sub):
    """Worst |qd| / vel and |qdd| / acc in every stage, on n_sub points per stage.

    Args:
        coef: [4, n-1, d] cubic spline coefficients (scipy PPoly: c0 t^3 + c1 t^2 + c2 t + c3).
        knots: [n] breakpoints; interval: [N] the spline interval of each stage.
        ss, sd: [N+1] gridpoints and path speeds; us: [N] path accelerations.
        vel, acc: [d] limits.
    Returns:
        (rv [N], ra [N]).
    """
    N = us.shape[0]
    d = coef.shape[2]
    rv = np.zeros(N)
    ra = np.zeros(N)
    for i in range(N):
        j = interval[i]
        ds = ss[i + 1] - ss[i]
        x0 = sd[i] * sd[i]
        u = us[i]
        for k in range(n_sub):
            th = k / (n_sub - 1)
            s = ss[i] + th * ds
            x = x0 + 2.0 * u * th * ds
            x = max(x, 0.0)
            sdot = np.sqrt(x)
            t = s - knots[j]
            for q in range(d):
                c0 = coef[0, j, q]
                c1 = coef[1, j, q]
                d1 = (3.0 * c0 * t + 2.0 * c1) * t + coef[2, j, q]
                d2 = 6.0 * c0 * t + 2.0 * c1
                v = abs(d1) * sdot / vel[q]
                a = abs(d1 * u + d2 * x) / acc[q]
                rv[i] = max(rv[i], v)
                ra[i] = max(ra[i], a)
    return rv, ra


@nb.njit(cache=True)
def spline_eval(coef, knots, s, order):
    """[M, d] value (order 0), first or second derivative of a cubic PPoly at s [M]."""
    n_int = coef.shape[1]
    d = coef.shape[2]
    out = np.empty((s.shape[0], d))
    for p in range(s.shape[0]):
        j = np.searchsorted(knots, s[p], side="right") - 1
        if j < 0:
            j = 0
        elif j > n_int - 1:
            j = n_int - 1
        t = s[p] - knots[j]
        for q in range(d):
            c0 = coef[0, j, q]
            c1 = coef[1, j, q]
            c2 = coef[2, j, q]
            if order == 0:
                out[p, q] = ((c0 * t + c1) * t + c2) * t + coef[3, j, q]
            elif order == 1:
                out[p, q] = (3.0 * c0 * t + 2.0 * c1) * t + c2
            else:
                out[p, q] = 6.0 * c0 * t + 2.0 * c1
    return out
