"""Stacks costs and constraints into one proxsuite QP (sparse assembly; dense or sparse solve).

The assembler never looks at what a term is: it calls ``compute_qp_objective``,
``compute_qp_box``, ``compute_qp_inequalities`` and ``compute_qp_equalities`` on the
lists it is given (their sparse form) and stacks the results (pink's ``build_ik`` /
``solve_ik`` split: :meth:`QPAssembler.build` returns the exact problem, which can be
dumped for an audit). Every term couples a step only with its neighbours, so the matrices
are assembled sparse whatever the size.

Small problems (at most ``sparse_above`` variables: a graze fixed in a window) go to
proxsuite's dense backend, created for a given (n, n_eq, n_in capacity) with box
constraints and reused: later iterations call ``update`` and solve with
``WARM_START_WITH_PREVIOUS_RESULT``. Inequality rows are padded to a capacity (zero rows
with infinite bounds) so that a changing number of collision rows does not rebuild the
solver; the capacity doubles when it is exceeded.

Larger ones (a long bimanual hold makes most of the trajectory a variable) go to the sparse
backend through :class:`ReducedQP`: the closure of a hold eliminated step by step, the rows
in a verified working set, the full problem deciding whatever that does not settle, and a
failure of a problem of at most ``DENSE_CONFIRM`` variables confirmed by the dense backend
(see :meth:`QPAssembler._solve_sparse`). The box becomes rows there (the sparse backend has
no box form).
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
# in ~13 iterations in all; one that does not converge can otherwise run 300 outer x 1500 inner
# iterations (tens of seconds in one solve) against a 5 s plan budget; with 25 it gives up
# (MAX_ITER) within a few seconds, and the QPs that converge converge the same.
MAX_ITER_IN = 25

# Under a deadline proxsuite runs in slices of outer iterations, continued from where the last
# one stopped (warm start with its result), with the deadline checked between slices: the
# first slice is longer than a projection QP needs to converge (so such a QP solves in one
# call, as without a deadline); later ones fit in half of the time left, measured.
FIRST_SLICE = 30

# The sparse solve's working set: the rows within this slack of their bound at the reduced
# problem's origin, then the rows each solution violates, for at most this many rounds.
WORKING_SET_SLACK = 1e-3
WORKING_SET_ROUNDS = 4
# A sparse solve that fails on a problem of at most this many variables is confirmed by the
# dense backend (a few milliseconds at this size).
DENSE_CONFIRM = 400

log = logging.getLogger(__name__)

_INF = 1e20


class QPStatus(enum.IntEnum):
    SOLVED = 0
    PRIMAL_INFEASIBLE = 1
    MAX_ITER = 2
    OTHER = 3


@dataclass(frozen=True)
class QPProblem:
    """``min 0.5 x^T H x + g^T x  s.t.  A x = b,  l <= C x <= u,  l_box <= x <= u_box``
    (H, A, C dense arrays or scipy sparse matrices)."""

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

    def dense(self) -> QPProblem:
        """The same problem with dense matrices (those that are scipy sparse converted)."""
        def arr(M):
            return M.toarray() if hasattr(M, "toarray") else np.asarray(M)

        return QPProblem(arr(self.H), self.g, arr(self.A), self.b, arr(self.C), self.l, self.u, self.l_box, self.u_box)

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
        ``state.active`` first. Rows without a variable are dropped. The matrices are
        assembled sparse (every step couples only with its neighbours) and returned as
        scipy CSR matrices; :meth:`QPProblem.dense` gives the dense form."""
        import scipy.sparse as sp

        if active is not None:
            mask = np.zeros(state.T, bool)
            mask[np.unique(np.asarray(active, int) // NQ)] = True
            state.active = mask
        n = state.n
        H = sp.csr_matrix((n, n))
        g = np.zeros(n)
        for c in costs:
            qc = _call(c.compute_qp_objective, state)
            H = H + sp.csr_matrix(qc.H)
            g += qc.g
        l_box, u_box = np.full(n, -_INF), np.full(n, _INF)
        for b in boxes:
            bb = b.compute_qp_box(state)
            l_box = np.maximum(l_box, bb.lower)
            u_box = np.minimum(u_box, bb.upper)
        ins = [_call(c.compute_qp_inequalities, state) for c in inequalities]
        ins = [i for i in ins if i.rows]
        eqs = [_call(c.compute_qp_equalities, state) for c in equalities]
        eqs = [e for e in eqs if e.rows]
        C = sp.vstack([sp.csr_matrix(i.G) for i in ins], format="csr") if ins else sp.csr_matrix((0, n))
        u = np.concatenate([i.h for i in ins]) if ins else np.zeros(0)
        lo = np.concatenate([i.lower() for i in ins]) if ins else np.zeros(0)
        A = sp.vstack([sp.csr_matrix(e.A) for e in eqs], format="csr") if eqs else sp.csr_matrix((0, n))
        b = np.concatenate([e.b for e in eqs]) if eqs else np.zeros(0)
        if active is not None:
            C.eliminate_zeros()
            keep = np.diff(C.indptr) > 0
            C, u, lo = C[keep], u[keep], lo[keep]
            A.eliminate_zeros()
            keep = np.diff(A.indptr) > 0
            A, b = A[keep], b[keep]
        return QPProblem((0.5 * (H + H.T)).tocsr(), g, A, b, C, np.maximum(lo, -_INF), np.minimum(u, _INF),
                         l_box, u_box)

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

    def _sparse_qp(self, n: int, n_eq: int, n_in: int):
        qp = proxsuite.proxqp.sparse.QP(n, n_eq, n_in)
        # the sparse backend stops early on these small-objective problems at the dense
        # backend's accuracy (3 vs 12 iterations, 19% higher objective on the graze case)
        qp.settings.eps_abs = min(self.eps_abs, 1e-9)
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = self.max_iter
        qp.settings.max_iter_in = self.max_iter_in
        return qp

    def _solve_sparse(self, p: QPProblem, t0: float, deadline=None) -> QPSolution:
        """The sparse backend, first on the reduced problem (:class:`ReducedQP`: the equalities
        that act on one step each, a hold's closure, eliminated) with the inequality rows (box
        rows included) in a working set that grows by the rows the last solution violates. A
        working-set solution that meets every row is the full problem's solution: it is
        optimal for a relaxation of it and feasible for it. Any other outcome (a round that
        does not solve, or ``WORKING_SET_ROUNDS`` rounds) is decided by the full problem, as
        proxsuite states it (its answer, solved or not, is the one returned)."""
        self._key = None  # the dense solver (if any) is stale now
        red = ReducedQP.of(p)
        tol = min(self.eps_abs, 1e-9)
        rows = red.near_active(WORKING_SET_SLACK)
        inner = 0
        for _ in range(WORKING_SET_ROUNDS):
            qp = self._sparse_qp(red.n, len(red.b), len(rows))
            red.init(qp, rows)
            inner += self._run(qp, deadline)
            if qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
                break
            y = np.array(qp.results.x)
            new = np.setdiff1d(red.violated(y, tol), rows)
            if len(new) == 0:
                x = red.expand(y)
                if len(p.b) == 0 or float(np.max(np.abs(p.A @ x - p.b))) <= tol:
                    return self._result(qp, t0, warm=False, iterations=inner, x=x)
                break
            rows = np.union1d(rows, new)
        n = p.n
        boxed = np.flatnonzero((p.l_box > -_INF) | (p.u_box < _INF))
        import scipy.sparse as sp

        C = sp.vstack([sp.csc_matrix(p.C), sp.identity(n, format="csc")[boxed]], format="csc")
        qp = self._sparse_qp(n, len(p.b), C.shape[0])
        qp.init(sp.triu(sp.csc_matrix(p.H), format="csc"), p.g, sp.csc_matrix(p.A), p.b, C,
                np.concatenate([p.l, p.l_box[boxed]]), np.concatenate([p.u, p.u_box[boxed]]))
        inner += self._run(qp, deadline)
        if (qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
                and n <= DENSE_CONFIRM):
            # the sparse backend can declare a feasible problem infeasible (seen on a graze with
            # face-to-face gripper boxes, which the dense backend solves with no violation): a
            # failure of a problem of this size is confirmed by the dense backend
            pd = p.dense()
            dq = proxsuite.proxqp.dense.QP(n, len(pd.b), len(pd.u), True)
            dq.settings.eps_abs = self.eps_abs
            dq.settings.eps_rel = 0.0
            dq.settings.max_iter = self.max_iter
            dq.settings.max_iter_in = self.max_iter_in
            dq.init(pd.H, pd.g, pd.A, pd.b, pd.C, pd.l, pd.u, pd.l_box, pd.u_box)
            inner += self._run(dq, deadline)
            if dq.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
                return self._result(dq, t0, warm=False, iterations=inner)
        return self._result(qp, t0, warm=False, iterations=inner)

    def _result(self, qp, t0: float, warm: bool, iterations: int | None = None,
                x: np.ndarray | None = None) -> QPSolution:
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
        x = np.array(qp.results.x) if x is None else x
        its = int(info.iter) if iterations is None else iterations
        return QPSolution(x, status, its, 1e3 * (time.perf_counter() - t0), warm)

    def solve(self, p: QPProblem, deadline=None) -> QPSolution:
        """Solve ``p`` (proxsuite, dense or sparse by size). ``deadline``: a
        :class:`~rotri_exec.budget.Deadline` checked between slices of iterations (it raises
        :class:`~rotri_exec.exceptions.BudgetExceeded`, stage ``projection``)."""
        t0 = time.perf_counter()
        if p.n > self.sparse_above:
            return self._solve_sparse(p, t0, deadline)
        p = p.dense()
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


class ReducedQP:
    """A :class:`QPProblem` in sparse form with its per-step equalities eliminated.

    Equality rows that act on the 12 columns of one step only (the closure of a hold:
    6 rows per held step) are solved for: that step's variables become ``x_t = x0_t + Z_t y_t``
    with ``A_t x0_t = b_t`` and ``Z_t`` a basis of the null space of ``A_t`` (SVD), so the
    equalities hold exactly and the step keeps ``12 - rank`` variables. Other equalities
    (or rank-deficient blocks) stay as equality rows. The box becomes rows of ``C``
    (proxsuite's sparse backend has no box form), only where it is finite.

    Attributes: ``H`` (csc, upper triangle is passed), ``g``, ``A``, ``b`` (kept equalities),
    ``C`` (csr), ``l``, ``u``; ``T`` [n, n_reduced] and ``x0`` [n]: ``x = T y + x0``.
    """

    def __init__(self, H, g, A, b, C, l, u, T, x0):
        self.H, self.g, self.A, self.b, self.C, self.l, self.u, self.T, self.x0 = H, g, A, b, C, l, u, T, x0

    @property
    def n(self) -> int:
        return len(self.g)

    @property
    def m(self) -> int:
        return len(self.u)

    @classmethod
    def of(cls, p: QPProblem) -> ReducedQP:
        import scipy.sparse as sp

        n = p.n
        boxed = np.flatnonzero((p.l_box > -_INF) | (p.u_box < _INF))
        Cfull = sp.vstack([sp.csr_matrix(p.C), sp.identity(n, format="csr")[boxed]], format="csr")
        l = np.concatenate([p.l, p.l_box[boxed]])
        u = np.concatenate([p.u, p.u_box[boxed]])
        H = sp.csr_matrix(p.H)
        A = sp.csr_matrix(p.A)
        blocks = _step_blocks(A, n)
        if not blocks:
            return cls(H.tocsc(), p.g, A.tocsc(), p.b, Cfull, l, u, None, np.zeros(n))
        x0 = np.zeros(n)
        kept = np.ones(A.shape[0], bool)
        basis: dict[int, np.ndarray] = {}
        by_size: dict[int, list[int]] = {}
        for t, rows in blocks.items():
            by_size.setdefault(len(rows), []).append(t)
        for m_t, steps in by_size.items():  # one batched SVD per block height
            R = np.stack([blocks[t] for t in steps])  # [S, m_t]
            At = _blocks(A, R, np.asarray(steps))  # [S, m_t, 12]
            U, S, Vt = np.linalg.svd(At)  # [S, m, m], [S, m], [S, 12, 12]
            ok = S[:, -1] > 1e-9 * np.maximum(S[:, 0], 1e-300)  # rank-deficient: kept as equality rows
            coef = np.einsum("sji,sj->si", U, p.b[R]) / np.where(ok[:, None], S, 1.0)
            xs = np.einsum("sji,sj->si", Vt[:, :m_t], coef)  # [S, 12]
            for k, t in enumerate(steps):
                if ok[k]:
                    x0[NQ * t:NQ * t + NQ] = xs[k]
                    basis[t] = Vt[k, m_t:].T  # [12, 12 - m_t]
                    kept[R[k]] = False
        steps = n // NQ
        ri, ci, vals, c = [], [], [], 0
        for t in range(steps):
            Z = basis.get(t)
            if Z is None:
                ri.append(NQ * t + np.arange(NQ))
                ci.append(c + np.arange(NQ))
                vals.append(np.ones(NQ))
                c += NQ
            else:
                k = Z.shape[1]
                rr, cc = np.meshgrid(np.arange(NQ), np.arange(k), indexing="ij")
                ri.append(NQ * t + rr.ravel())
                ci.append(c + cc.ravel())
                vals.append(Z.ravel())
                c += k
        T = sp.csc_matrix((np.concatenate(vals), (np.concatenate(ri), np.concatenate(ci))), shape=(n, c))
        Tt = T.T.tocsr()
        H2 = (Tt @ H @ T).tocsc()
        g2 = Tt @ (H @ x0 + p.g)
        Ak = A[kept]
        C2 = (Cfull @ T).tocsr()
        off = Cfull @ x0
        return cls(H2, g2, (Ak @ T).tocsc(), p.b[kept] - Ak @ x0, C2, l - off, u - off, T, x0)

    def near_active(self, slack: float) -> np.ndarray:
        """Rows within ``slack`` of a bound at y = 0."""
        return np.flatnonzero((self.u < slack) | (self.l > -slack))

    def violated(self, y: np.ndarray, tol: float) -> np.ndarray:
        """Rows that y violates by more than ``tol``."""
        z = self.C @ y
        return np.flatnonzero((z > self.u + tol) | (z < self.l - tol))

    def init(self, qp, rows: np.ndarray) -> None:
        import scipy.sparse as sp

        C = self.C[rows].tocsc()
        qp.init(sp.triu(self.H, format="csc"), self.g, self.A if len(self.b) else None,
                self.b if len(self.b) else None, C, self.l[rows], self.u[rows])

    def expand(self, y: np.ndarray) -> np.ndarray:
        """The full problem's x of a reduced solution y."""
        return y if self.T is None else self.T @ y + self.x0


def _blocks(A, R: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """[S, m, 12] dense blocks of the CSR rows R [S, m] at each step's columns."""
    D = A[R.ravel()].toarray().reshape(R.shape[0], R.shape[1], -1)
    cols = NQ * steps[:, None] + np.arange(NQ)[None]  # [S, 12]
    return np.take_along_axis(D, np.broadcast_to(cols[:, None, :], (R.shape[0], R.shape[1], NQ)), axis=2)


def _step_blocks(A, n: int) -> dict[int, np.ndarray]:
    """Equality rows whose nonzeros all lie in one step's columns, grouped by step (at
    most 11 rows per step, so that the step keeps a variable)."""
    out: dict[int, list[int]] = {}
    indptr, indices = A.indptr, A.indices
    for r in range(A.shape[0]):
        cols = indices[indptr[r]:indptr[r + 1]]
        if len(cols) == 0:
            continue
        t = int(cols.min()) // NQ
        if int(cols.max()) // NQ == t:
            out.setdefault(t, []).append(r)
    return {t: np.asarray(rows) for t, rows in out.items() if len(rows) < NQ}


def _call(method, state):
    """A term's ``compute_qp_*`` in its sparse form where it has one."""
    import inspect

    try:
        if "sparse" in inspect.signature(method).parameters:
            return method(state, sparse=True)
    except (TypeError, ValueError):
        pass
    return method(state)
