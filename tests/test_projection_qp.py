"""The projection QP: sparse assembly equals the dense terms, and the reduced sparse solve
(per-step equalities eliminated, working set of rows) has the full problem's solution."""

import numpy as np
import proxsuite
import pytest
import scipy.sparse as sp

from rotri_exec.formats import load_file, proposal_from_dict
from rotri_exec.pipeline import Executor
from rotri_exec.projection.assembler import QPAssembler, QPProblem, QPStatus, ReducedQP
from rotri_exec.types import JointTrajectory

_INF = 1e20


def _full_solve(p: QPProblem, eps: float = 1e-9, max_iter: int = 3000):
    """proxsuite's sparse backend on the whole problem, nothing eliminated (the reference)."""
    n = p.n
    boxed = np.flatnonzero((p.l_box > -_INF) | (p.u_box < _INF))
    C = sp.vstack([sp.csc_matrix(p.C), sp.identity(n, format="csc")[boxed]], format="csc")
    qp = proxsuite.proxqp.sparse.QP(n, len(p.b), C.shape[0])
    qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.max_iter = eps, 0.0, max_iter
    qp.init(sp.triu(sp.csc_matrix(p.H), format="csc"), p.g, sp.csc_matrix(p.A), p.b, C,
            np.concatenate([p.l, p.l_box[boxed]]), np.concatenate([p.u, p.u_box[boxed]]))
    qp.solve()
    return np.array(qp.results.x), qp.results.info.status


def _objective(p, x):
    return float(0.5 * x @ (p.H @ x) + p.g @ x)


@pytest.fixture(scope="module")
def demo_problem(dual_model):
    """The demo's first SQP problem (graze + closure drift over a bimanual hold), as the
    projector builds it, with its terms and state."""
    ex = Executor(dual_model)
    prop = proposal_from_dict(load_file("examples/proposal_tray_lift.json"))
    p, _, ik = ex.solve_ik(prop, prop.state)
    path = JointTrajectory(ik.q, p.grippers(), p.dt)
    captured = {}
    build = QPAssembler.build

    def spy(state, costs=(), boxes=(), inequalities=(), equalities=(), active=None):
        problem = build(state, costs, boxes, inequalities, equalities, active)
        captured.setdefault("first", (problem, state, costs, boxes, inequalities, equalities))
        return problem

    QPAssembler.build = staticmethod(spy)
    try:
        res = ex.projector.project(path, proposal=p, scene=p.scene, q_ik=ik.q)
    finally:
        QPAssembler.build = staticmethod(build)
    assert res.status.name == "PROJECTED"
    return captured["first"]


def test_sparse_terms_equal_the_dense_terms(demo_problem):
    _, state, costs, _, inequalities, equalities = demo_problem
    assert state.n > 200 and equalities  # the case the sparse path is for
    for c in costs:
        d, s = c.compute_qp_objective(state), c.compute_qp_objective(state, sparse=True)
        assert sp.issparse(s.H)
        np.testing.assert_array_equal(s.H.toarray(), d.H)
        np.testing.assert_array_equal(s.g, d.g)
    for c in inequalities:
        d, s = c.compute_qp_inequalities(state), c.compute_qp_inequalities(state, sparse=True)
        np.testing.assert_array_equal(s.G.toarray(), d.G)
        np.testing.assert_array_equal(s.h, d.h)
    for c in equalities:
        d, s = c.compute_qp_equalities(state), c.compute_qp_equalities(state, sparse=True)
        np.testing.assert_array_equal(s.A.toarray(), d.A)
        np.testing.assert_array_equal(s.b, d.b)


def test_the_reduced_solve_has_the_full_problems_solution(demo_problem):
    p = demo_problem[0]
    red = ReducedQP.of(p)
    assert red.n < p.n and len(red.b) < len(p.b)  # the hold's closure was eliminated
    sol = QPAssembler(1e-7).solve(p)
    ref, status = _full_solve(p)
    assert sol.status == QPStatus.SOLVED and status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    assert p.max_violation(sol.x) < 1e-8
    f, f_ref = _objective(p, sol.x), _objective(p, ref)
    assert abs(f - f_ref) <= 1e-6 * abs(f_ref)
    np.testing.assert_allclose(sol.x, ref, atol=1e-6)


def _random_problem(rng, steps=25, held=range(5, 18), rows=150, box=0.05):
    """A banded QP like the projection's: block-tridiagonal H, 6 equalities on each held
    step's own 12 columns, inequality rows on two neighbouring steps, a trust-region box."""
    n = 12 * steps
    B = sp.random(n, n, density=0.02, random_state=rng.integers(1 << 30)).toarray()
    band = np.abs(np.subtract.outer(np.arange(n) // 12, np.arange(n) // 12)) <= 1
    B = B * band
    H = B @ B.T + 0.1 * np.eye(n)
    g = rng.normal(0, 1, n)
    A = np.zeros((6 * len(held), n))
    for k, t in enumerate(held):
        A[6 * k:6 * k + 6, 12 * t:12 * t + 12] = rng.normal(0, 1, (6, 12))
    b = rng.normal(0, 0.01, len(A))
    C = np.zeros((rows, n))
    for r in range(rows):
        t = rng.integers(0, steps - 1)
        C[r, 12 * t:12 * t + 24] = rng.normal(0, 1, 24)
    u = rng.normal(0.02, 0.05, rows)
    lo = np.where(rng.random(rows) < 0.3, u - 0.1, -_INF)
    return QPProblem(H, g, A, b, C, lo, u, np.full(n, -box), np.full(n, box))


@pytest.mark.parametrize("seed", range(4))
def test_random_banded_problems_match_the_full_solve(seed):
    rng = np.random.default_rng(seed)
    p = _random_problem(rng)
    sol = QPAssembler(1e-7, max_iter=3000).solve(p)
    ref, status = _full_solve(p)
    solved = status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    assert (sol.status == QPStatus.SOLVED) == solved
    if solved:
        assert p.max_violation(sol.x) < 1e-7
        f, f_ref = _objective(p, sol.x), _objective(p, ref)
        assert abs(f - f_ref) <= 1e-6 * max(1.0, abs(f_ref))


def test_an_infeasible_problem_stays_infeasible():
    """Equalities that the box cannot meet: the reduced solve reports what the full one does."""
    rng = np.random.default_rng(7)
    p = _random_problem(rng)
    p = QPProblem(p.H, p.g, p.A, p.b * 1e3, p.C, p.l, p.u, p.l_box, p.u_box)
    sol = QPAssembler(1e-7).solve(p)
    _, status = _full_solve(p, max_iter=300)
    assert status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    assert sol.status in (QPStatus.PRIMAL_INFEASIBLE, QPStatus.MAX_ITER)


def test_a_sparse_false_infeasibility_is_overruled_by_the_dense_backend(dual_model):
    """A grazing 50-step proposal in the default scene (264 variables: the sparse path): proxsuite's
    sparse backend declares its first QP primally infeasible, the dense backend solves it with no
    violation; the plan is projected, not sent to the fallback planner."""
    from rotri_exec.formats import proposal_to_dict
    from rotri_exec.projection.cases import graze_case

    ex = Executor(dual_model)
    p = proposal_from_dict(proposal_to_dict(graze_case(dual_model, T=50, penetration=0.005).proposal))
    plan = ex.plan(p)
    assert plan.status.value == "projected", plan.reason
    assert plan.report_after.feasible
