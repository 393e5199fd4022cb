"""The plan's budget bounds the work: each stage meets the deadline, stops, and says so."""

import json
from pathlib import Path

import numpy as np
import pytest

from rotri_exec.budget import NEVER, Deadline
from rotri_exec.exceptions import BudgetExceeded, ConfigError
from rotri_exec.formats import load_file, proposal_from_dict
from rotri_exec.hostile import feasible, tiny_dt, zigzag
from rotri_exec.pipeline import Executor
from rotri_exec.plan import InfeasibleReason, PlanStatus
from rotri_exec.planning import FallbackPlanner
from rotri_exec.projection import ProjectionConfig, ProjectionFailure, ProjectionStatus, Projector
from rotri_exec.projection.cases import graze_case
from rotri_exec.timing import TimeParameterizer
from rotri_exec.types import JointTrajectory, Proposal

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "proposal_tray_lift.json"


def expire(deadline: Deadline) -> None:
    """Make a deadline spent from now on."""
    deadline.t_end = deadline.t_start


@pytest.fixture(scope="module")
def executor(dual_model):
    return Executor(dual_model)


@pytest.fixture(scope="module")
def example():
    return proposal_from_dict(load_file(EXAMPLE))


def test_deadline_counts_down_and_names_the_stage():
    d = Deadline(100.0)
    assert d.bounded and not d.expired() and 99.0 < d.left() <= 100.0
    d.check("projection")  # not spent: nothing happens
    expire(d)
    assert d.expired() and d.left() == 0.0
    with pytest.raises(BudgetExceeded) as exc:
        d.check("timing")
    assert exc.value.stage == "timing" and exc.value.budget_s == 100.0
    assert "timing" in str(exc.value) and "100 s budget" in str(exc.value)
    assert not NEVER.bounded and not NEVER.expired() and NEVER.left() == np.inf
    assert Deadline.coerce(None).left() == np.inf and Deadline.coerce(d) is d
    for bad in (-1.0, float("nan"), "5"):
        with pytest.raises(ConfigError, match="budget_s"):
            Deadline(bad)


def test_the_checker_stops_at_the_deadline(dual_model, example, executor):
    p, _, ik = executor.solve_ik(example, example.state)
    path = JointTrajectory(ik.q, p.grippers(), p.dt)
    assert executor.checker.evaluate(path, None, p, deadline=Deadline(60.0)).n_steps == len(path)
    with pytest.raises(BudgetExceeded) as exc:
        executor.checker.evaluate(path, None, p, deadline=Deadline(0.0))
    assert exc.value.stage == "checks"


def test_the_projection_stops_at_the_deadline_with_fewer_iterations(dual_model):
    case = graze_case(dual_model, T=9, penetration=0.005)
    slow = ProjectionConfig(max_push=0.001)  # 1 mm out per SQP step: several iterations
    free = Projector(dual_model, slow).project(case.traj, case.proposal)
    assert free.status is ProjectionStatus.PROJECTED and free.iterations >= 2
    spent = Projector(dual_model, slow).project(case.traj, case.proposal, deadline=Deadline(0.0))
    assert spent.status is ProjectionStatus.INFEASIBLE and spent.failure is ProjectionFailure.BUDGET_EXHAUSTED
    assert spent.iterations == 0 and "time budget" in spent.reason
    # a deadline that passes after the first QP: the SQP stops there
    proj = Projector(dual_model, slow)
    d = Deadline(60.0)
    solve = proj.qp.solve

    def solve_then_expire(problem, deadline=None):
        out = solve(problem, deadline)
        expire(d)
        return out

    proj.qp.solve = solve_then_expire
    cut = proj.project(case.traj, case.proposal, deadline=d)
    assert cut.failure is ProjectionFailure.BUDGET_EXHAUSTED and 1 <= cut.iterations < free.iterations


def test_the_timing_stops_at_the_deadline(dual_model, example, executor):
    p, _, ik = executor.solve_ik(example, example.state)
    path = JointTrajectory(ik.q, p.grippers(), p.dt)
    timer = TimeParameterizer(dual_model)
    assert timer.parameterize(path, deadline=Deadline(60.0)).status.name == "OK"
    spent = timer.parameterize(path, deadline=Deadline(0.0))
    assert spent.status.name == "BUDGET_EXCEEDED" and "timing" in spent.reason


def test_the_planner_stops_at_the_deadline(dual_model):
    from rotri_exec.projection.cases import go_around_case

    around = go_around_case(dual_model)
    planner = FallbackPlanner(dual_model)
    res = planner.plan(around.traj.q[0], around.traj.q[-1], time_budget_s=30.0, deadline=Deadline(0.0))
    assert res.status.name == "TIMEOUT"


@pytest.mark.parametrize("stage, method, after", [
    ("ik", "ik.solve", False),
    ("checks", "checker.evaluate", False),
    ("projection", "projector.project", False),
    ("timing", "timer.parameterize", False),
    ("final_check", "timer.parameterize", True),
])
def test_each_stage_of_a_plan_stops_with_its_own_reason(dual_model, example, stage, method, after, monkeypatch):
    """The deadline passes when a stage starts (or, for the final check, when timing ends): the
    plan is infeasible, ``budget_exceeded``, and its reason names that stage."""
    ex = Executor(dual_model)
    d = Deadline(60.0)
    owner_name, fn_name = method.split(".")
    owner = getattr(ex, owner_name)
    real = getattr(owner, fn_name)

    def wrapped(*a, **k):
        mine = owner_name != "checker" or k.get("deadline") is not None  # (not the start's validation)
        if mine and not after:
            expire(d)
        out = real(*a, **k)
        if mine and after:
            expire(d)
        return out

    monkeypatch.setattr(owner, fn_name, wrapped)
    plan = ex.plan(example, deadline=d)
    assert plan.status is PlanStatus.INFEASIBLE and plan.reason_code is InfeasibleReason.BUDGET_EXCEEDED
    assert f"spent in {stage} after" in plan.reason and "time budget (60 s)" in plan.reason
    assert plan.details["budget"]["stage"] == stage
    assert plan.timed is None


def test_planning_stops_with_its_own_reason(dual_model, monkeypatch):
    """The go-around proposal needs the OMPL fallback: a deadline passing as the planner starts."""
    p = proposal_from_dict(load_file(ROOT / "examples" / "proposal_go_around.json"))
    ex = Executor(dual_model)
    assert ex.plan(p).status is PlanStatus.REPLANNED
    d = Deadline(60.0)
    real = ex.planner.plan

    def wrapped(*a, **k):
        expire(d)
        return real(*a, **k)

    monkeypatch.setattr(ex.planner, "plan", wrapped)
    plan = ex.plan(p, deadline=d)
    assert plan.reason_code is InfeasibleReason.BUDGET_EXCEEDED and "spent in planning" in plan.reason


def test_check_raises_its_budget(executor, example):
    assert executor.check(example).feasible is not None
    with pytest.raises(BudgetExceeded):
        executor.check(example, deadline=Deadline(0.0))


def test_a_tiny_dt_is_refused_without_solving_the_infeasible_qp(executor):
    """dt at the boundary's minimum (1 ms): the velocity rows ask more than the trust region
    allows; the projection says so before proxsuite spends seconds proving it."""
    plan = executor.plan(proposal_from_dict(tiny_dt(1e-3)))
    assert plan.status is PlanStatus.INFEASIBLE and plan.reason_code is InfeasibleReason.PROJECTION_FAILED
    assert "velocity limit" in plan.reason and "trust region" in plan.reason
    assert plan.timings_ms["projection"] < 1e3 * executor.config.budget_s


def test_a_long_zigzag_is_refused_as_too_large_before_linearising(executor):
    """Every step of a 1990-step zigzag needs the projection: more QP variables than one QP may
    have. Said before any collision sample is computed (no SQP iteration)."""
    plan = executor.plan(proposal_from_dict(zigzag(1990)))
    assert plan.status is PlanStatus.INFEASIBLE
    assert "steps need projecting at once" in plan.reason and "send shorter chunks" in plan.reason


def test_the_generators_are_well_formed():
    for d in (zigzag(40), feasible(40), tiny_dt(0.01)):
        p = proposal_from_dict(json.loads(json.dumps(d)))
        assert isinstance(p, Proposal) and p.T >= 40
    z = zigzag(10, amplitude=0.08)
    left = np.asarray(z["dense"]["left"]["pose"])
    assert np.allclose(np.abs(np.diff(left[:, 0])), 0.08)


def test_ik_restarts_stop_at_the_deadline(dual_model):
    """1990 targets out of reach (inside the workspace bound, beyond the arms): the IK's random
    restarts would run all 40 rounds over every waypoint; a 0.5 s budget stops them in ik."""
    from rotri_exec.config import ExecutorConfig

    d = zigzag(1990, amplitude=0.0)
    for arm in ("left", "right"):
        pose = np.asarray(d["dense"][arm]["pose"])
        pose[:, 0] += 0.55
        pose[:, 2] += 0.2
        d["dense"][arm]["pose"] = pose.tolist()
    p = proposal_from_dict(d)
    ex = Executor(dual_model, ExecutorConfig(budget_s=0.5))
    plan = ex.plan(p)
    assert plan.reason_code is InfeasibleReason.BUDGET_EXCEEDED and "spent in ik after" in plan.reason
    with pytest.raises(BudgetExceeded) as exc:
        ex.check(p)
    assert exc.value.stage == "ik"
