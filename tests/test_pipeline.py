"""The executor pipeline: stage order, statuses, final check, bad input, config."""

import copy
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rotri_exec.config import ExecutorConfig
from rotri_exec.exceptions import ConfigError, InvalidInput
from rotri_exec.formats import load_file, proposal_from_dict
from rotri_exec.ik import tcp_poses
from rotri_exec.pipeline import Executor
from rotri_exec.plan import PlanStatus
from rotri_exec.rotri import relative_pose

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "proposal_tray_lift.json"


def _demo_module():
    spec = importlib.util.spec_from_file_location("make_demo_proposal", ROOT / "examples" / "make_demo_proposal.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def executor(dual_model):
    return Executor(dual_model)


@pytest.fixture(scope="module")
def demo_plan(executor):
    p = proposal_from_dict(load_file(EXAMPLE))
    return p, executor.plan(p)


def test_bundled_example_is_the_generator_output():
    d = _demo_module().build()
    assert json.loads(json.dumps(d)) == load_file(EXAMPLE)
    assert load_file(ROOT / "rotri_exec" / "data" / "proposal_tray_lift.json") == load_file(EXAMPLE)


def test_feasible_proposal_passes_unchanged(executor, dual_model):
    d = _demo_module().build(bump=0.0, drift=0.0)
    p = proposal_from_dict(json.loads(json.dumps(d)))
    plan = executor.plan(p)
    assert plan.report_before.feasible
    assert plan.status is PlanStatus.UNCHANGED
    ik = executor.ik.solve(p.targets(), p.state.q)
    np.testing.assert_allclose(plan.path, ik.q, atol=1e-12)  # nothing changed the IK path
    assert plan.report_after.feasible
    # the timed trajectory starts and ends on the path, at rest
    np.testing.assert_allclose(plan.timed.q[0], ik.q[0], atol=1e-9)
    np.testing.assert_allclose(plan.timed.q[-1], ik.q[-1], atol=1e-9)
    assert np.abs(plan.timed.qd[[0, -1]]).max() < 1e-9


def test_demo_is_projected_collision_free_and_rigid(demo_plan, dual_model):
    p, plan = demo_plan
    failed = {c.name for c in plan.report_before.checks if not c.passed}
    assert {"collision", "rotri_closure"} <= failed
    assert plan.status is PlanStatus.PROJECTED
    assert plan.report_after.feasible
    col = plan.report_after.check("collision")
    assert col.passed and col.worst > 0
    # the closure is rigid over the hold (grippers closed from step 30): left -> right TCP fixed
    tcp = tcp_poses(dual_model, plan.path)
    hold = np.flatnonzero((p.grippers() < 0.5).all(axis=1))
    rel = relative_pose(tcp[hold, 0], tcp[hold, 1])
    assert np.linalg.norm(rel[:, :3] - rel[0, :3], axis=1).max() < 5e-4
    # sampled trajectory within the timing limits (2.14 rad/s, 10 rad/s^2) at every sample
    assert np.abs(plan.timed.qd).max() <= 2.14 * 1.005
    assert np.abs(plan.timed.qdd).max() <= 10.0 * 1.005
    # the plan deviates from the proposal only as much as needed: less than 3 cm
    assert 0 < plan.max_ee_deviation < 0.03


def test_plan_json_round_trip(demo_plan):
    _, plan = demo_plan
    d = json.loads(json.dumps(plan.to_dict()))
    assert d["format"] == "rotri-plan/1" and d["status"] == "projected"
    assert np.array(d["q"]).shape == (len(d["t"]), 12)
    assert d["report_before"]["format"] == "rotri-report/1" and d["report_before"]["feasible"] is False


def test_unreachable_target_is_an_infeasible_status(executor):
    d = load_file(EXAMPLE)
    d = copy.deepcopy(d)
    d["dense"]["left"]["pose"][40][:3] = [0.3, 0.3, 1.15]  # 0.88 m above the shoulder: out of reach
    d.pop("rotri")
    plan = executor.plan(proposal_from_dict(d))
    assert plan.status is PlanStatus.INFEASIBLE
    assert plan.reason_code.value == "unreachable" and "step 40" in plan.reason
    assert plan.timed is None


@pytest.mark.parametrize("mutate,field", [
    (lambda d: d["state"]["q"].__setitem__(2, 1.0), "state.q[2]"),  # joint3 upper limit 0.19
    (lambda d: d["dense"]["right"]["pose"][5].__setitem__(0, 2.5), "dense.right.pose[5]"),
    (lambda d: d["keyposes"]["left"]["pose"][1].__setitem__(2, 3.0), "keyposes.left.pose[1]"),
])
def test_bad_input_raises_naming_the_field(executor, mutate, field):
    d = copy.deepcopy(load_file(EXAMPLE))
    mutate(d)
    with pytest.raises(InvalidInput) as info:
        executor.plan(proposal_from_dict(d))
    assert info.value.field == field


def test_start_in_collision_is_bad_input(executor, dual_model):
    d = copy.deepcopy(load_file(EXAMPLE))
    q = np.array(d["state"]["q"])
    q[1] = 1.9  # left shoulder forward and down: the arm goes through the table
    q[2] = -0.2
    d["state"]["q"] = q.tolist()
    with pytest.raises(InvalidInput, match="collision"):
        executor.plan(proposal_from_dict(d))


def test_config_from_yaml(tmp_path):
    f = tmp_path / "cfg.yaml"
    f.write_text("checks: {near_miss_distance: 0.02}\ntiming: {rate_hz: 250}\nbudget_s: 2.0\n")
    cfg = ExecutorConfig.from_yaml(f)
    assert cfg.checks.near_miss_distance == 0.02 and cfg.timing.rate_hz == 250 and cfg.budget_s == 2.0
    with pytest.raises(ConfigError, match="unknown keys in `checks`"):
        ExecutorConfig.from_dict({"checks": {"margn": 0.1}})
    with pytest.raises(ConfigError, match="budget_s"):
        ExecutorConfig(budget_s=-1)


def test_cli_plan_exit_codes(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "rotri-proposal/1", "state": {}}')
    r = subprocess.run([sys.executable, "-m", "rotri_exec.cli", "plan", str(bad)], capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode == 2 and "state.q" in r.stderr
    r = subprocess.run([sys.executable, "-m", "rotri_exec.cli", "plan", str(tmp_path / "missing.json")],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2
    r = subprocess.run([sys.executable, "-m", "rotri_exec.cli", "plan", "--help"], capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode == 0 and "examples:" in r.stdout


def test_go_around_is_replanned_and_passes_every_check(executor):
    p = proposal_from_dict(load_file(ROOT / "examples" / "proposal_go_around.json"))
    plan = executor.plan(p)
    assert not plan.report_before.feasible
    assert plan.status is PlanStatus.REPLANNED
    assert plan.planner and "RRT" in plan.planner
    assert plan.report_after.feasible  # the sampled, timed trajectory at the controller rate
    np.testing.assert_allclose(plan.timed.q[-1], plan.path[-1], atol=1e-9)


def test_the_plan_budget_bounds_the_projection(dual_model, demo_plan):
    """The bundled proposal needs the projection; with a budget spent before it starts, the plan
    says so instead of running past it."""
    p, plan = demo_plan
    assert plan.status is PlanStatus.PROJECTED
    tight = Executor(dual_model, ExecutorConfig(budget_s=1e-6)).plan(p)
    assert tight.status is PlanStatus.INFEASIBLE and tight.reason_code.value == "budget_exceeded"
    assert "time budget" in tight.reason


def test_a_timed_path_that_leaves_the_checked_one_is_retimed_closer(dual_model):
    """A closed-loop proposal of put_item_in_drawer (tiny policy, validation seed 503, captured as
    it came): the right arm pushes the pulled drawer back, its walls sliding 0-1 mm from the
    cabinet's sides (held_support). The IK path passes every check; its TOPP-RA spline, 7.3 mrad
    off that path (within the 10 mrad path_tolerance), presses a wall > 1 mm into a side, and the
    final check refuses it. Timed again at 2.5 mrad, the plan passes: the one retry recovered 4 of
    the 6 final-check refusals of two validation episodes."""
    p = proposal_from_dict(load_file(ROOT / "tests" / "hard_cases" / "drawer_pull_timed_off_path.json"))
    off = Executor(dual_model, ExecutorConfig(retime_tolerance=0.0)).plan(p)
    assert off.report_before.feasible
    assert off.status is PlanStatus.INFEASIBLE and "final check (collision)" in off.reason
    col = off.report_after.check("collision")
    assert col.where["group"] == "held_support" and col.worst < -1e-3  # beyond contact_tol
    assert any(n.startswith("drawer") for n in col.where["pair"])
    plan = Executor(dual_model).plan(p)
    assert plan.status is PlanStatus.UNCHANGED and plan.report_after.feasible
    r = plan.details["retimed"]
    assert r["failed"] == "collision" and r["path_tolerance"] == 0.0025 and r["passed"]
    assert plan.to_dict()["retimed"] == r
    assert r["path_deviation"] > 0.0025 >= r["retimed_deviation"]
    assert plan.report_after.check("collision").worst >= -1e-3
    # the retimed trajectory keeps the limits at every sample, and ends where the path ends
    assert np.abs(plan.timed.qd).max() <= 2.14 * 1.005 and np.abs(plan.timed.qdd).max() <= 10.0 * 1.005
    np.testing.assert_allclose(plan.timed.q[-1], plan.path[-1], atol=1e-9)
    # the retry counts against the plan's budget: none once it is spent (the plan stops where it is)
    spent = Executor(dual_model, ExecutorConfig(budget_s=1e-6)).plan(p)
    assert spent.status is PlanStatus.INFEASIBLE and spent.reason_code.value == "budget_exceeded"
    assert "retimed" not in spent.details and "retime" not in spent.timings_ms
    with pytest.raises(ConfigError, match="retime_tolerance"):
        ExecutorConfig(retime_tolerance=-1.0)


def test_a_retime_that_does_not_help_is_reported_with_the_refusal(dual_model):
    """Another captured drawer proposal (validation seed 500; its raw path has a wall 7 mm in the
    cabinet's side, the projection moves it out): its timed path presses the wall in by 1 mm, and
    timed again at 2.5 mrad still does; the plan stays infeasible and says it was timed twice."""
    p = proposal_from_dict(load_file(ROOT / "tests" / "hard_cases" / "drawer_retime_still_fails.json"))
    plan = Executor(dual_model).plan(p)
    assert plan.status is PlanStatus.INFEASIBLE and "also when timed again" in plan.reason
    r = plan.details["retimed"]
    assert r == plan.to_dict()["retimed"] and r["failed"] == "collision" and not r["passed"]
    assert r["path_deviation"] > 0.0025 >= r["retimed_deviation"]
    assert not plan.report_after.check("collision").passed
