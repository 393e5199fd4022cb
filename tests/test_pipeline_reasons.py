"""Every reason code of an infeasible plan, produced through ``Executor.plan`` by the stage it names,
from the stage's typed status by one table (rewording a message changes no code)."""

import copy
import dataclasses
import enum
from pathlib import Path

import numpy as np
import pytest

import rotri_exec.pipeline as pipeline_mod
from rotri_exec.config import ExecutorConfig
from rotri_exec.exceptions import InvalidInput
from rotri_exec.formats import load_file, proposal_from_dict
from rotri_exec.hostile import tiny_dt
from rotri_exec.ik import IKStatus
from rotri_exec.pipeline import Executor, Mode
from rotri_exec.plan import InfeasibleReason, PlanStatus
from rotri_exec.planning import PlannerConfig, PlanningStatus
from rotri_exec.planning.splice import SpliceStatus
from rotri_exec.projection import ProjectionConfig, ProjectionFailure, ProjectionStatus
from rotri_exec.projection.cases import hold_case
from rotri_exec.reasons import REASONS, CheckVerdict, Stage
from rotri_exec.timing import TimingConfig
from rotri_exec.timing.result import TimingStatus

ROOT = Path(__file__).resolve().parents[1]
TRAY = ROOT / "examples" / "proposal_tray_lift.json"
AROUND = ROOT / "examples" / "proposal_go_around.json"


def _unreachable(model):
    d = copy.deepcopy(load_file(TRAY))
    d["dense"]["left"]["pose"][40][:3] = [0.3, 0.3, 1.15]  # 0.88 m above the shoulder: out of reach
    d.pop("rotri")
    return ExecutorConfig(), proposal_from_dict(d), None


def _unsupported_release(model):
    """The tray lifted by both hands, both let go 18 cm above the table."""
    d = copy.deepcopy(load_file(TRAY))
    T = len(d["dense"]["left"]["gripper"])
    for arm in ("left", "right"):
        d["dense"][arm]["gripper"][T - 3:] = [1.0] * 3
    d.pop("keyposes")
    return ExecutorConfig(), proposal_from_dict(d), None


def _closure_impossible(model):
    """A bimanual hold of a bar whose IK path drifts 5 mm apart; a trust region of 0.1 mrad per SQP
    step cannot bring the closure back (without the closure the QP is solvable)."""
    case = hold_case(model, drift=0.005)
    return ExecutorConfig(projection=ProjectionConfig(max_step=1e-4)), case.proposal, case.scene


def _planner_timeout(model):
    """The go-around proposal with the planner's segments checked at their ends only (10 rad apart)
    and one RRT step reaching anywhere: its (shortcut) path is the straight one through the right
    gripper, which fails the swept re-check, attempt after attempt, long before the budget."""
    return (ExecutorConfig(planning=PlannerConfig(segment_resolution=10.0, range=100.0)),
            proposal_from_dict(load_file(AROUND)), None)


def _projection_failed(model):
    """dt 1 ms: the velocity rows ask more than the trust region allows (QP_INFEASIBLE)."""
    return ExecutorConfig(), proposal_from_dict(tiny_dt(1e-3)), None


def _timing_failed(model):
    """A path tolerance of 1 micro-radian: no spline through the path stays that close to it."""
    return ExecutorConfig(timing=TimingConfig(path_tolerance=1e-6)), proposal_from_dict(load_file(TRAY)), None


def _final_check_failed(model):
    """A captured drawer proposal whose timed spline presses a wall into the cabinet (no retime)."""
    p = proposal_from_dict(load_file(ROOT / "tests" / "hard_cases" / "drawer_pull_timed_off_path.json"))
    return ExecutorConfig(retime_tolerance=0.0), p, None


def _budget_exceeded(model):
    return ExecutorConfig(budget_s=1e-6), proposal_from_dict(load_file(TRAY)), None


CASES = {
    InfeasibleReason.UNREACHABLE: _unreachable,
    InfeasibleReason.UNSUPPORTED_RELEASE: _unsupported_release,
    InfeasibleReason.CLOSURE_IMPOSSIBLE: _closure_impossible,
    InfeasibleReason.PLANNER_TIMEOUT: _planner_timeout,
    InfeasibleReason.PROJECTION_FAILED: _projection_failed,
    InfeasibleReason.TIMING_FAILED: _timing_failed,
    InfeasibleReason.FINAL_CHECK_FAILED: _final_check_failed,
    InfeasibleReason.BUDGET_EXCEEDED: _budget_exceeded,
}


@pytest.fixture(scope="module")
def executors(dual_model):
    """One executor per configuration the cases use."""
    made = {}

    def get(cfg):
        key = repr(cfg)
        if key not in made:
            made[key] = Executor(dual_model, cfg)
        return made[key]

    return get


def test_every_reason_code_has_a_case_and_every_failure_a_row():
    assert set(CASES) == set(InfeasibleReason)  # START_IN_COLLISION is bad input, not a code
    assert set(REASONS.values()) == set(InfeasibleReason)
    failures: dict[Stage, list[enum.Enum]] = {
        Stage.IK: [IKStatus.UNREACHABLE],
        Stage.CHECKS: [CheckVerdict.RELEASE_UNSUPPORTED],
        Stage.PROJECTION: [*ProjectionFailure, ProjectionStatus.UNCHANGED],
        # PLANNER_FAILED's outcome is the planner's own status
        Stage.PLANNING: [s for s in SpliceStatus if s not in (SpliceStatus.SPLICED, SpliceStatus.PLANNER_FAILED)]
        + [s for s in PlanningStatus if s is not PlanningStatus.SOLVED],
        Stage.TIMING: [s for s in TimingStatus if s is not TimingStatus.OK],
        Stage.FINAL_CHECK: list(CheckVerdict),
    }
    assert {(st, o) for st, outs in failures.items() for o in outs} == set(REASONS)


@pytest.mark.parametrize("code", list(CASES), ids=lambda c: c.value)
def test_each_reason_code_is_produced_by_its_stage(dual_model, executors, code):
    cfg, proposal, scene = CASES[code](dual_model)
    plan = executors(cfg).plan(proposal, scene=scene)
    assert plan.status is PlanStatus.INFEASIBLE and plan.reason_code is code, plan.reason
    assert plan.timed is None and plan.reason
    if code is InfeasibleReason.CLOSURE_IMPOSSIBLE:
        assert "projection" in plan.timings_ms and "planning" not in plan.timings_ms
    if code is InfeasibleReason.PLANNER_TIMEOUT:
        assert "planning" in plan.timings_ms and not plan.details.get("budget")
    if code is InfeasibleReason.UNSUPPORTED_RELEASE:
        assert "projection" not in plan.timings_ms  # a gripper command: refused before any projection
    if code is InfeasibleReason.FINAL_CHECK_FAILED:
        assert not plan.report_after.feasible


def _say_x(monkeypatch, ex):
    """Every stage's message, and the pipeline's own sentences, replaced by "x"."""
    def reworded(fn):
        def call(*a, **k):
            out = fn(*a, **k)
            return dataclasses.replace(out, reason="x")
        return call

    monkeypatch.setattr(ex.projector, "project", reworded(ex.projector.project))
    monkeypatch.setattr(ex.planner, "plan", reworded(ex.planner.plan))
    for timer in (ex.timer, ex.retimer):
        if timer is not None:
            monkeypatch.setattr(timer, "parameterize", reworded(timer.parameterize))
    monkeypatch.setattr(pipeline_mod, "splice", reworded(pipeline_mod.splice))
    monkeypatch.setattr(pipeline_mod, "budget_reason", lambda *a: "x")
    monkeypatch.setattr(ex, "_release_reason", lambda report: "x")


@pytest.mark.parametrize("code", list(CASES), ids=lambda c: c.value)
def test_rewording_every_message_changes_no_reason_code(dual_model, executors, code, monkeypatch):
    cfg, proposal, scene = CASES[code](dual_model)
    ex = executors(cfg)
    _say_x(monkeypatch, ex)
    plan = ex.plan(proposal, scene=scene)
    assert plan.reason_code is code
    if code in (InfeasibleReason.CLOSURE_IMPOSSIBLE, InfeasibleReason.PLANNER_TIMEOUT,
                InfeasibleReason.PROJECTION_FAILED, InfeasibleReason.UNSUPPORTED_RELEASE,
                InfeasibleReason.BUDGET_EXCEEDED):
        assert plan.reason == "x"  # the stage's own message is the plan's reason: it was reworded


def test_a_start_in_collision_is_bad_input_not_a_reason_code(executors):
    assert "start_in_collision" not in {r.value for r in InfeasibleReason}
    d = copy.deepcopy(load_file(TRAY))
    q = np.array(d["state"]["q"])
    q[1], q[2] = 1.9, -0.2  # the left arm through the table
    d["state"]["q"] = q.tolist()
    with pytest.raises(InvalidInput, match="collision") as info:
        executors(ExecutorConfig()).plan(proposal_from_dict(d))
    assert info.value.field == "state.q"


# ---- the IK-only mode (the evaluation's baseline) ----------------------------------------

def test_ik_only_runs_no_projection_and_carries_what_it_timed(executors):
    """The tray proposal collides and drifts: the full pipeline projects it; IK-only times the IK
    path as it is, its verdict is the final check's, and it hands the timed trajectory on."""
    ex = executors(ExecutorConfig())
    p = proposal_from_dict(load_file(TRAY))
    full = ex.plan(p)
    raw = ex.plan(p, mode=Mode.IK_ONLY)
    assert full.status is PlanStatus.PROJECTED
    assert raw.status is PlanStatus.INFEASIBLE and raw.reason_code is InfeasibleReason.FINAL_CHECK_FAILED
    assert "projection" not in raw.timings_ms and "final_check" in raw.timings_ms
    assert raw.timed is not None and not raw.report_after.feasible
    assert not raw.report_before.feasible
    ik = ex.solve_ik(p, p.state)[2]
    np.testing.assert_allclose(raw.path, ik.q, atol=1e-12)  # nothing moved the IK path
    np.testing.assert_allclose(raw.timed.q[-1], ik.q[-1], atol=1e-9)


def test_ik_only_of_a_feasible_proposal_is_the_full_plan(executors):
    from rotri_exec.hostile import feasible

    ex = executors(ExecutorConfig())
    p = proposal_from_dict(feasible(T=40))
    full, raw = ex.plan(p), ex.plan(p, mode="ik_only")
    assert full.status is PlanStatus.UNCHANGED and raw.status is PlanStatus.UNCHANGED and raw.reason_code is None
    np.testing.assert_array_equal(full.timed.q, raw.timed.q)
    assert full.report_after.feasible and raw.report_after.feasible


def test_ik_only_says_the_first_refusal_and_goes_on(dual_model, executors):
    """A release in mid-air: the full pipeline refuses it; IK-only names it and times it anyway."""
    cfg, p, _ = _unsupported_release(dual_model)
    raw = executors(cfg).plan(p, mode=Mode.IK_ONLY)
    assert raw.reason_code is InfeasibleReason.UNSUPPORTED_RELEASE and raw.timed is not None
    assert raw.report_after is not None
