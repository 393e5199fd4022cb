"""The hard-case suite (tests/hard_cases/cases.yaml): cases the checker must get right."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from hard_cases.helpers import DOWN, DOWN_X, pose, solve

from rotri_exec.checks import CheckConfig, FeasibilityChecker
from rotri_exec.types import JointTrajectory, Scene

CASES = yaml.safe_load((Path(__file__).parent / "hard_cases" / "cases.yaml").read_text())
QUATS = {"down": DOWN, "down_x": DOWN_X}


def _q(model, e):
    q = model.home.copy() if e["q"] == "home" else np.array(e["q"], float)
    names = list(model.model.names[1:])
    for k, v in (e.get("set") or {}).items():
        q[names.index(k)] = v
    for k, v in (e.get("add") or {}).items():
        q[names.index(k)] += v
    return q


def _expand(entries, value_of):
    """Entries -> ([T, ...] values, [T, 2] gripper), interpolating `steps` waypoints from the previous."""
    vals, grip = [], []
    for e in entries:
        v = value_of(e)
        g = e.get("gripper", [1.0, 1.0])
        n = int(e.get("steps", 1))
        if n > 1 or (vals and "steps" in e):
            prev = vals[-1]
            for s in np.linspace(0, 1, n + 1)[1:]:
                vals.append(prev + s * (v - prev))
                grip.append(g)
        else:
            vals.append(v)
            grip.append(g)
    return np.array(vals), np.array(grip, float)


def build(model, case):
    if "joints" in case:
        q, g = _expand(case["joints"], lambda e: _q(model, e))
    else:
        def tcp(e):
            return np.concatenate([e["tcp"]["left"], e["tcp"]["right"]])

        P, g = _expand(case["tcp"], tcp)
        quat = QUATS[case["tcp"][0].get("quat", "down")]
        targets = np.stack([np.stack([pose(p[:3], quat), pose(p[3:], quat)]) for p in P])
        q = solve(model, targets)
    traj = JointTrajectory.create(q, g, case.get("dt"))
    scene = Scene.from_dict(case.get("scene"))
    return traj, scene


@pytest.mark.parametrize("case", CASES, ids=[c["name"] for c in CASES])
def test_hard_case(dual_model, case):
    traj, scene = build(dual_model, case)
    checker = FeasibilityChecker(dual_model, CheckConfig(**case.get("config", {})))
    rep = checker.evaluate(traj, scene)
    exp = case["expect"]
    msg = f"{case['name']}: {case['why']}\n{rep.summary()}"
    if "feasible" in exp:
        assert rep.feasible == exp["feasible"], msg
    if "failed" in exp:
        assert {c.name for c in rep.failed} == set(exp["failed"]), msg
    if "events" in exp:
        ev = [[e["step"], e["arm"], e["event"], e["object"]] for e in checker.schedule(traj, scene).events]
        assert ev == exp["events"], msg
    for name, e in exp.items():
        if name in ("feasible", "failed", "events"):
            continue
        c = rep.check(name)
        if "worst" in e:
            assert c.worst == pytest.approx(e["worst"], abs=e.get("tol", 1e-6)), msg
        if "worst_below" in e:
            assert c.worst < e["worst_below"], msg
        if "worst_above" in e:
            assert c.worst > e["worst_above"], msg
        for key in ("group", "step"):
            if key in e:
                assert c.where[key] == e[key], msg
        if e.get("substep_positive"):
            assert c.where["substep"] > 0, msg
        if "pair_contains" in e:
            assert e["pair_contains"] in c.where["pair"], msg
        for key, (lo, hi) in (e.get("details") or {}).items():
            assert lo <= c.details[key] <= hi, msg
