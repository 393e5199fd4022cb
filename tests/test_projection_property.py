"""Property: over random perturbations of a known-good trajectory, the projection's output
is either reported infeasible or passes an independent checker (never wrong and "ok")."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rotri_exec.checks import FeasibilityChecker
from rotri_exec.projection import ProjectionStatus, Projector
from rotri_exec.projection.cases import graze_case
from rotri_exec.types import JointTrajectory


@pytest.fixture(scope="module")
def base(dual_model):
    case = graze_case(dual_model, T=9, penetration=-0.02)  # feasible: 10 mm apart at the closest
    assert FeasibilityChecker(dual_model).evaluate(case.traj).feasible
    return case


@pytest.fixture(scope="module")
def projector(dual_model):
    return Projector(dual_model)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), amplitude=st.floats(0.0, 0.2), centre=st.integers(0, 8),
       width=st.floats(0.5, 3.0))
def test_output_is_feasible_or_reported_infeasible(dual_model, base, projector, seed, amplitude, centre, width):
    rng = np.random.default_rng(seed)
    T = len(base.traj)
    bump = np.exp(-0.5 * ((np.arange(T) - centre) / width) ** 2)[:, None]  # smooth in time
    q = base.traj.q + amplitude * bump * rng.normal(0.0, 1.0, 12)[None]
    q = np.clip(q, dual_model.lower, dual_model.upper)
    traj = JointTrajectory.create(q, base.traj.gripper, base.traj.dt)
    res = projector.project(traj)  # objective: the perturbed trajectory's own TCP path
    independent = FeasibilityChecker(dual_model)
    if res.status is ProjectionStatus.UNCHANGED:
        assert np.array_equal(res.traj.q, q)
        assert independent.evaluate(traj).feasible
    elif res.status is ProjectionStatus.PROJECTED:
        rep = independent.evaluate(res.traj)
        assert rep.feasible, rep.summary()
        assert np.all(res.traj.q >= dual_model.lower) and np.all(res.traj.q <= dual_model.upper)
    else:
        assert res.reason and res.failure is not None
