"""Stacks costs and constraints into one proxsuite dense QP; builds it once, then updates.

The assembler never looks at what a term is: it calls ``compute_qp_objective``,
``compute_qp_box``, ``compute_qp_inequalities`` and ``compute_qp_equalities`` on the
lists it is given and stacks the results (pink's ``build_ik`` / ``solve_ik`` split:
:meth:`QPAssembler.build` returns the exact problem, which can be dumped for an audit).

The proxsuite object is created for a given (n, n_eq, n_in capacity) with box
constraints and reused: later iterations call ``update`` and solve with
``WARM_START_WITH_PREVIOUS_RESULT``. Inequality rows are padded to a capacity (zero rows
with infinite bounds) so that a changing number of collision rows does not rebuild the
solver; the capacity doubles when it is exceeded.

Large problems (a long bimanual hold makes most of the trajectory a variable: hundreds of
variables, a thousand banded rows) go to proxsuite's *sparse* backend instead: the
Hessian, the closure equalities and the velocity / collision rows couple only
neighbouring steps, so the sparse factorisation is several times cheaper than the dense
one (measured on the demo's two SQP problems: 185 vs 1236 ms and 711 vs 1092 ms). The
box constraints become identity rows there (the sparse backend has no box form).
"""

from __future__ import annotations

import enum
import logging
import time
from dataclasses import dataclass

import numpy as np
import proxsuite

from rotri_exec.types import NQ

# proxsuite's inner-iteration cap per outer iteration (its default: 1500). A projection QP solves
# in ~13 iterations in all; one that does not converge (a closed-loop lift; reached on some runs
# only: proxsuite's solution of the same earlier QP differs in the last bits from run to run) ran
# up to 300 outer x 1500 inner iterations, 40 to 250 s in one solve, single-threaded, against a 5 s
# plan budget. With 25 the same QP gives up (MAX_ITER, as with 1500) in 0.5-2 s; the projection
# tests' results are unchanged.
MAX_ITER_IN = 25

# Under a deadline proxsuite runs in slices of outer iterations, continued from where the last
# one stopped (warm start with its result), with the deadline checked between slices: the
# first slice is longer than a projection QP needs to converge (so such a QP solves in one
# call, as without a deadline); later ones fit in half of the time left, measured.
FIRST_SLICE = 30

log = logging.getLogger(__name__)

_INF = 1e20


class QPStatus(enum.IntEnum):
    SOLVED = 0
    PRIMAL_INFEASIBLE = 1
    MAX_ITER = 2
    OTHER = 3


@dataclass(frozen=True)
class QPProblem:
    """``min 0.5 x^T H x + g^T x  s.t.  A x = b,  l <= C x <= u,  l_box <= x <= u_box``."""

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    l_box: np.ndarray
    u_box: np.ndarray

    @property
    def n(self) -> int:
        return len(self.g)

    def max_violation(self, x: np.ndarray) -> float:
        """Largest constraint violation at x (equality, inequality, box)."""
        v = [0.0]
        if len(self.b):
            v.append(float(np.max(np.abs(self.A @ x - self.b))))
        if len(self.u):
            y = self.C @ x
            v.append(float(np.max(np.maximum(y - self.u, self.l - y))))
        v.append(float(np.max(np.maximum(x - self.u_box, self.l_box - x))))
        return max(v)


@dataclass(frozen=True)
class QPSolution:
    x: np.ndarray
    status: QPStatus
    iterations: int
    solve_ms: float
    warm: bool


class QPAssembler:
    """Builds and solves the projection QP.

    Args:
        eps_abs: proxsuite absolute accuracy.
        max_iter: proxsuite iteration cap (a projection QP solves in tens of iterations;
            proving primal infeasibility can take thousands, so hitting the cap counts as
            infeasible).
        sparse_above: more variables than this use proxsuite's sparse backend.
        max_iter_in: proxsuite's inner-iteration cap per outer iteration (see ``MAX_ITER_IN``).
    """

    def __init__(self, eps_abs: float = 1e-7, max_iter: int = 300, sparse_above: int = 200,
                 max_iter_in: int = MAX_ITER_IN):
        self.max_iter_in = max_iter_in
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self.sparse_above = sparse_above
        self._qp = None
        self._key = None
        self._cold = True
        self.builds = 0

    @staticmethod
    def build(state, costs=(), boxes=(), inequalities=(), equalities=(), active=None) -> QPProblem:
        """Stack the terms over the variable steps of ``state`` (``state.active``; every
        term builds only their columns); ``active`` (variable indices, whole steps) sets
        ``state.active`` first. Rows without a variable are dropped."""
        if active is not None:
            mask = np.zeros(state.T, bool)
            mask[np.unique(np.asarray(active, int) // NQ)] = True
            state.active = mask
        n = state.n
        H = np.zeros((n, n))
        g = np.zeros(n)
        for c in costs:
            qc = c.compute_qp_objective(state)
            H += qc.H
            g += qc.g
        l_box, u_box = np.full(n, -_INF), np.full(n, _INF)
        for b in boxes:
            bb = b.compute_qp_box(state)
            l_box = np.maximum(l_box, bb.lower)
            u_box = np.minimum(u_box, bb.upper)
        ins = [c.compute_qp_inequalities(state) for c in inequalities]
        ins = [i for i in ins if i.rows]
        eqs = [c.compute_qp_equalities(state) for c in equalities]
        eqs = [e for e in eqs if e.rows]
        C = np.vstack([i.G for i in ins]) if ins else np.zeros((0, n))
        u = np.concatenate([i.h for i in ins]) if ins else np.zeros(0)
        lo = np.concatenate([i.lower() for i in ins]) if ins else np.zeros(0)
        A = np.vstack([e.A for e in eqs]) if eqs else np.zeros((0, n))
        b = np.concatenate([e.b for e in eqs]) if eqs else np.zeros(0)
        if active is not None:
            keep = np.any(C != 0.0, axis=1)
            C, u, lo = C[keep], u[keep], lo[keep]
            keep = np.any(A != 0.0, axis=1)
            A, b = A[keep], b[keep]
        return QPProblem(0.5 * (H + H.T), g, A, b, C, np.maximum(lo, -_INF), np.minimum(u, _INF), l_box, u_box)

    def _padded(self, p: QPProblem, cap: int):
        m = len(p.u)
        C = np.zeros((cap, p.n))
        C[:m] = p.C
        l = np.full(cap, -_INF)
        u = np.full(cap, _INF)
        l[:m], u[:m] = p.l, p.u
        return C, l, u

    def reset(self) -> None:
        """Forget the solver (the next solve builds a new one)."""
        self._qp = None
        self._key = None

    def new_problem(self) -> None:
        """The next solve starts cold (no warm start from another problem's result) but
        reuses the solver's memory when the dimensions match."""
        self._cold = True

    def _run(self, qp, deadline) -> int:
        """Solve ``qp`` (already initialised or updated, its initial guess set) within
        ``self.max_iter`` outer iterations; under a bounded ``deadline`` in slices (see
        :data:`FIRST_SLICE`). Returns the inner iterations of all slices. Raises
        :class:`~rotri_exec.exceptions.BudgetExceeded` when the deadline passes between two."""
        if deadline is None or not deadline.bounded:
            qp.settings.max_iter = self.max_iter
            qp.solve()
            return int(qp.results.info.iter)
        deadline.check("projection")
        done, inner, per_it = 0, 0, None
        S = proxsuite.proxqp.QPSolverOutput
        while True:
            left = self.max_iter - done
            n_it = min(left, FIRST_SLICE if per_it is None else max(1, int(0.5 * deadline.left() / per_it)))
            qp.settings.max_iter = n_it
            t0 = time.perf_counter()
            qp.solve()
            info = qp.results.info
            ran = max(1, int(info.iter_ext))
            done += ran
            inner += int(info.iter)
            per_it = (time.perf_counter() - t0) / ran
            if info.status != S.PROXQP_MAX_ITER_REACHED or done >= self.max_iter:
                return inner
            deadline.check("projection")
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT

    def _solve_sparse(self, p: QPProblem, t0: float, deadline=None) -> QPSolution:
        import scipy.sparse as sp

        n = p.n
        boxed = np.flatnonzero((p.l_box > -_INF) | (p.u_box < _INF))
        C = sp.vstack([sp.csc_matrix(p.C), sp.eye(n, format="csc")[boxed]], format="csc")
        l = np.concatenate([p.l, p.l_box[boxed]])
        u = np.concatenate([p.u, p.u_box[boxed]])
        qp = proxsuite.proxqp.sparse.QP(n, len(p.b), C.shape[0])
        # the sparse backend stops early on these small-objective problems at the dense
        # backend's accuracy (3 vs 12 iterations, 19% higher objective on the graze case)
        qp.settings.eps_abs = min(self.eps_abs, 1e-9)
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = self.max_iter
        qp.settings.max_iter_in = self.max_iter_in
        qp.init(sp.triu(sp.csc_matrix(p.H), format="csc"), p.g, sp.csc_matrix(p.A), p.b, C, l, u)
        self._key = None  # the dense solver (if any) is stale now
        inner = self._run(qp, deadline)
        return self._result(qp, t0, warm=False, iterations=inner)

    def _result(self, qp, t0: float, warm: bool, iterations: int | None = None) -> QPSolution:
        info = qp.results.info
        st = info.status
        S = proxsuite.proxqp.QPSolverOutput
        if st == S.PROXQP_SOLVED:
            status = QPStatus.SOLVED
        elif st == S.PROXQP_PRIMAL_INFEASIBLE:
            status = QPStatus.PRIMAL_INFEASIBLE
        elif st == S.PROXQP_MAX_ITER_REACHED:
            status = QPStatus.MAX_ITER
        else:
            status = QPStatus.OTHER
        x = np.array(qp.results.x)
        its = int(info.iter) if iterations is None else iterations
        return QPSolution(x, status, its, 1e3 * (time.perf_counter() - t0), warm)

    def solve(self, p: QPProblem, deadline=None) -> QPSolution:
        """Solve ``p`` (proxsuite, dense or sparse by size). ``deadline``: a
        :class:`~rotri_exec.budget.Deadline` checked between slices of iterations (it raises
        :class:`~rotri_exec.exceptions.BudgetExceeded`, stage ``projection``)."""
        t0 = time.perf_counter()
        if p.n > self.sparse_above:
            return self._solve_sparse(p, t0, deadline)
        m = len(p.u)
        key = None if self._key is None else self._key
        warm = key is not None and key[0] == p.n and key[1] == len(p.b) and key[2] >= m
        if warm:
            cap = key[2]
            C, l, u = self._padded(p, cap)
            self._qp.update(H=p.H, g=p.g, A=p.A, b=p.b, C=C, l=l, u=u, l_box=p.l_box, u_box=p.u_box)
            self._qp.settings.initial_guess = (proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS if self._cold else
                                               proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT)
            warm = not self._cold
        else:
            cap = max(16, 1 << int(np.ceil(np.log2(max(m, 1)))))
            if key is not None and key[0] == p.n and key[1] == len(p.b):
                cap = max(cap, 2 * key[2])
            C, l, u = self._padded(p, cap)
            qp = proxsuite.proxqp.dense.QP(p.n, len(p.b), cap, True)
            qp.settings.eps_abs = self.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = self.max_iter
            qp.settings.max_iter_in = self.max_iter_in
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
            qp.init(p.H, p.g, p.A, p.b, C, l, u, p.l_box, p.u_box)
            self._qp, self._key = qp, (p.n, len(p.b), cap)
            self.builds += 1
        self._cold = False
        inner = self._run(self._qp, deadline)
        return self._result(self._qp, t0, warm, iterations=inner)
