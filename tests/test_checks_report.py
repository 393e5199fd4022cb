"""Report format, configs, limits, bad input and the ``rotri-exec check`` command."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hard_cases.helpers import traj

from rotri_exec.checks import (
    CHECK_NAMES,
    CheckConfig,
    CheckReport,
    FeasibilityChecker,
    FeasibilityReport,
)
from rotri_exec.exceptions import (
    ConfigError,
    FormatVersionError,
    InvalidInput,
    NonFiniteError,
    NotFound,
    ShapeError,
)
from rotri_exec.formats import loads
from rotri_exec.types import JointTrajectory


@pytest.fixture(scope="module")
def checker(dual_model):
    return FeasibilityChecker(dual_model)


def test_config_validation_messages():
    with pytest.raises(ConfigError, match=r"`swept_resolution` must be > 0. Got -0.1"):
        CheckConfig(swept_resolution=-0.1)
    with pytest.raises(ConfigError, match="`near_miss_distance` must be >= 0"):
        CheckConfig(near_miss_distance=float("nan"))
    with pytest.raises(ConfigError, match="`velocity`"):
        CheckConfig(velocity=(1.0, 2.0))
    with pytest.raises(ConfigError, match="unknown check names"):
        CheckConfig(advisory=("collisions",))
    assert CheckConfig(velocity=2.0).velocity_limits.tolist() == [2.0] * 12
    import dataclasses

    with pytest.raises(dataclasses.FrozenInstanceError):
        CheckConfig().near_miss_distance = 0.5


def test_joint_limits_margin_and_location(dual_model, checker):
    q = np.tile(dual_model.home, (5, 1))
    q[3, 8] = dual_model.upper[8] + 0.01  # right joint3 10 mrad beyond its upper limit at step 3
    c = checker.evaluate(traj(q)).check("joint_limits")
    assert not c.passed
    assert c.worst == pytest.approx(-0.01, abs=1e-12)
    assert c.where == {"step": 3, "arm": "right", "joint": "right_joint3"}
    assert c.values[3] == pytest.approx(-0.01) and np.all(c.values[[0, 1, 2, 4]] > 0)


def test_joint_velocity_against_nominal_dt(dual_model, checker):
    q = np.tile(dual_model.home, (4, 1))
    q[2:, 1] += 0.2  # left joint2 jumps 0.2 rad in one step of 0.05 s: 4 rad/s > pi
    rep = checker.evaluate(traj(q, dt=0.05))
    c = rep.check("joint_velocity")
    assert not c.passed and c.where["step"] == 2 and c.where["joint"] == "left_joint2"
    assert c.worst == pytest.approx(math.pi - 4.0, abs=1e-9)
    assert c.details["max_velocity"] == pytest.approx(4.0)
    # the same path at 0.1 s per step is 2 rad/s: fine; without dt the check does not apply
    assert checker.evaluate(traj(q, dt=0.1)).check("joint_velocity").passed
    none = checker.evaluate(traj(q)).check("joint_velocity")
    assert none.passed and none.worst is None and none.details["skipped"] == "no nominal dt"


def test_report_round_trip_and_strict_json(dual_model, checker):
    q = np.tile(dual_model.home, (3, 1))
    q[1, 0] = 10.0  # out of limits
    rep = checker.evaluate(traj(q, dt=0.1))
    d = rep.to_dict()
    assert d["format"] == "rotri-report/1" and d["feasible"] is False
    assert [c["name"] for c in d["checks"]] == list(CHECK_NAMES)
    text = json.dumps(d, allow_nan=False)  # NaN / inf never reach the JSON
    back = FeasibilityReport.from_dict(loads(text))
    assert back.feasible == rep.feasible and back.names == rep.names
    for a, b in zip(rep.checks, back.checks):
        assert (a.name, a.passed, a.worst, a.unit, a.where) == (b.name, b.passed, b.worst, b.unit, b.where)
    assert back.to_dict() == d
    with pytest.raises(FormatVersionError):
        FeasibilityReport.from_dict({**d, "format": "rotri-report/0"})
    with pytest.raises(InvalidInput, match="feasible"):
        FeasibilityReport.from_dict({**d, "feasible": True})
    with pytest.raises(NotFound, match="unknown check 'collisions'"):
        rep.check("collisions")


def test_summary_table(dual_model, checker):
    rep = checker.evaluate(traj(np.tile(dual_model.home, (2, 1))))
    s = rep.summary()
    assert s.splitlines()[0].startswith("feasibility: FEASIBLE")
    for name in CHECK_NAMES:
        assert any(line.startswith(name) for line in s.splitlines())
    assert "inter_arm" in s and "self_left" in s


def test_check_report_near_miss_sign():
    """Positive = safe everywhere: a pass closer than its margin is a near miss, a negative worst fails."""
    assert CheckReport("collision", True, 0.004, "m", margin=0.01).near_miss
    assert not CheckReport("collision", True, 0.02, "m", margin=0.01).near_miss
    assert not CheckReport("collision", False, -0.001, "m", margin=0.01).near_miss


@pytest.mark.parametrize("bad, exc, match", [
    (lambda q: q.__setitem__((2, 3), np.nan), NonFiniteError, "trajectory.q"),
    (lambda q: q.__setitem__((0, 0), np.inf), NonFiniteError, "trajectory.q"),
])
def test_bad_joint_values_raise(dual_model, checker, bad, exc, match):
    q = np.tile(dual_model.home, (4, 1))
    bad(q)
    with pytest.raises(exc, match=match):
        checker.evaluate(JointTrajectory(q, np.ones((4, 2)), None))  # built without create(): still checked


def test_bad_shapes_and_types_raise(dual_model, checker):
    with pytest.raises(ShapeError, match=r"expected shape \[N, 12\]"):
        checker.evaluate(JointTrajectory(np.zeros((4, 11)), np.ones((4, 2))))
    with pytest.raises(ShapeError, match="trajectory.gripper"):
        checker.evaluate(JointTrajectory(np.tile(dual_model.home, (4, 1)), np.ones((3, 2))))
    with pytest.raises(InvalidInput, match=r"openness must be in \[0, 1\]"):
        checker.evaluate(JointTrajectory(np.tile(dual_model.home, (2, 1)), np.full((2, 2), 1.5)))
    with pytest.raises(InvalidInput, match="dt"):
        checker.evaluate(JointTrajectory(np.tile(dual_model.home, (2, 1)), np.ones((2, 2)), -0.1))
    with pytest.raises(InvalidInput, match="JointTrajectory"):
        checker.evaluate(np.zeros((4, 12)))
    with pytest.raises(InvalidInput, match="a jump, not a trajectory"):
        q = np.tile(dual_model.home, (2, 1))
        q[1, 0] += 1e4  # a point would move hundreds of metres
        FeasibilityChecker(dual_model, CheckConfig(max_substeps=1000)).evaluate(traj(q))


def _run_cli(*args, stdin=None):
    return subprocess.run([sys.executable, "-m", "rotri_exec.cli", *args], capture_output=True, text=True, check=False,
                          input=stdin, timeout=600)


def test_cli_check_example_and_bad_input(tmp_path):
    """The bundled example has two planted mistakes (arms graze, 5 mm closure drift): exit 1."""
    out = tmp_path / "report.json"
    r = _run_cli("check", "examples/proposal_tray_lift.json", "-o", str(out))
    assert r.returncode == 1, r.stderr
    assert "INFEASIBLE" in r.stdout and "collision" in r.stdout
    rep = FeasibilityReport.from_dict(json.loads(out.read_text()))
    assert not rep.check("collision").passed and rep.check("collision").where["group"] == "inter_arm"
    assert not rep.check("rotri_closure").passed
    assert rep.check("rotri_closure").details["max_drift_mm"] == pytest.approx(5.0, abs=0.2)
    assert rep.check("reachability").passed and rep.check("joint_limits").passed
    # bad input: exit 2 with a message naming the field
    bad = json.loads(Path("examples/proposal_tray_lift.json").read_text())
    bad["dense"]["left"]["pose"][3] = bad["dense"]["left"]["pose"][3][:6]
    r = _run_cli("check", "-", stdin=json.dumps(bad))
    assert r.returncode == 2 and "dense.left.pose" in r.stderr
    r = _run_cli("check", str(tmp_path / "missing.json"))
    assert r.returncode == 2 and "cannot read" in r.stderr


def test_report_matches_the_json_schema(dual_model, checker):
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((Path(__file__).resolve().parents[1] / "rotri_exec" / "schemas" / "rotri-report-1.schema.json")
                        .read_text())
    q = np.tile(dual_model.home, (3, 1))
    q[1, 0] = 10.0
    jsonschema.validate(json.loads(json.dumps(checker.evaluate(traj(q, dt=0.1)).to_dict())), schema)
    jsonschema.validate(json.loads(json.dumps(checker.evaluate(traj(q)).to_dict(with_values=False))), schema)
