"""OMPL fallback on the go-around case, every path re-checked at the swept resolution.

Case: :func:`rotri_exec.projection.cases.go_around_case`: the left gripper must pass the
right one (the straight joint segment overlaps the grippers by 7 cm).

* ours: ``FallbackPlanner(model).plan(q_from, q_to)``: RRTConnect with a 0.04 rad
  longest valid segment and a 1 cm clearance margin, greedy shortcutting with
  midpoint-first segment checks, interpolation to 0.05 rad, swept re-check;
* baseline A (the anchors' measurement): RRTConnect with 0.01 rad checks, no margin,
  OMPL's ``simplifySolution`` (default settings);
* baseline B: the same with OMPL's default check spacing (1 % of the space extent).

Every path of every variant is then checked by the feasibility checker at its 5 mm swept
resolution. Goal: <= 50 ms median for ours, every path re-checked.
Timings on a shared 2-core machine are noisy: compare rows of one run only.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import row

from rotri_exec.checks import FeasibilityChecker
from rotri_exec.model import DualArmModel
from rotri_exec.planning import (
    FallbackPlanner,
    PlannerConfig,
    PlanningStatus,
    StateValidity,
    interpolate,
)
from rotri_exec.projection.cases import go_around_case
from rotri_exec.types import JointTrajectory


def ompl_baseline(model, q0, q1, resolution_rad: float | None, budget_s: float = 5.0):
    """Plain OMPL: RRTConnect + simplifySolution; returns (path or None, solve ms, simplify ms)."""
    ou.setLogLevel(ou.LogLevel.LOG_ERROR)
    validity = StateValidity(model, 0.0)
    space = ob.RealVectorStateSpace(12)
    b = ob.RealVectorBounds(12)
    lo = np.maximum(np.minimum(q0, q1) - 1.2, model.lower)
    hi = np.minimum(np.maximum(q0, q1) + 1.2, model.upper)
    for i in range(12):
        b.setLow(i, float(lo[i]))
        b.setHigh(i, float(hi[i]))
    space.setBounds(b)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: bool(validity(np.array([s[i] for i in range(12)]))))
    if resolution_rad is not None:
        ss.getSpaceInformation().setStateValidityCheckingResolution(resolution_rad / space.getMaximumExtent())
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
    s, g = space.allocState(), space.allocState()
    for i in range(12):
        s[i], g[i] = float(q0[i]), float(q1[i])
    ss.setStartAndGoalStates(s, g)
    t0 = time.perf_counter()
    ss.solve(budget_s)
    t1 = time.perf_counter()
    if not ss.haveExactSolutionPath():
        return None, 1e3 * (t1 - t0), 0.0
    ss.simplifySolution()
    t2 = time.perf_counter()
    p = ss.getSolutionPath()
    path = np.array([[p.getState(k)[i] for i in range(12)] for k in range(p.getStateCount())])
    return path, 1e3 * (t1 - t0), 1e3 * (t2 - t1)


def main(runs: int = 20):
    model = DualArmModel.load()
    checker = FeasibilityChecker(model)
    case = go_around_case(model)
    q0, q1 = case.traj.q[0], case.traj.q[-1]
    checker.evaluate(JointTrajectory.create(interpolate(np.stack([q0, q1]), 0.05)))  # JIT warm-up
    print(f"Fallback planning, go-around case, {runs} runs (median; the checker re-checks every path at 5 mm)")
    for name, cfg in (("ours: RRTConnect 0.04 rad + shortcut + re-check", PlannerConfig()),
                      ("ours with 0.01 rad segments", PlannerConfig(segment_resolution=0.01))):
        planner = FallbackPlanner(model, cfg)
        planner.plan(q0, q1, time_budget_s=2.0)  # warm-up
        ts, solved, passed, parts, att = [], 0, 0, [], []
        for _ in range(runs):
            t0 = time.perf_counter()
            res = planner.plan(q0, q1, time_budget_s=2.0)
            ts.append(1e3 * (time.perf_counter() - t0))
            if res.status is PlanningStatus.SOLVED:
                solved += 1
                passed += checker.evaluate(JointTrajectory.create(res.path)).feasible
                parts.append((res.solve_ms, res.simplify_ms, res.recheck_ms))
                att.append(res.attempts)
        p = np.median(np.array(parts), axis=0) if parts else [np.nan] * 3
        row(name, f"{statistics.median(ts):.1f} ms",
            f"solve {p[0]:.1f} + shortcut {p[1]:.1f} + re-check {p[2]:.1f} ms; solved {solved}/{runs} "
            f"(max {max(att, default=0)} attempts), checker passes {passed}/{solved}")
    for name, res_rad in (("baseline A: RRTConnect 0.01 rad + OMPL simplify", 0.01),
                          ("baseline B: RRTConnect, OMPL default spacing", None)):
        ts, ok, coll, sv, sm = [], 0, 0, [], []
        for _ in range(runs):
            t0 = time.perf_counter()
            path, solve_ms, simp_ms = ompl_baseline(model, q0, q1, res_rad)
            ts.append(1e3 * (time.perf_counter() - t0))
            if path is None:
                continue
            ok += 1
            sv.append(solve_ms)
            sm.append(simp_ms)
            rep = checker.evaluate(JointTrajectory.create(interpolate(path, 0.05)))
            coll += not rep.feasible
        row(name, f"{statistics.median(ts):.1f} ms", f"solve {statistics.median(sv):.1f} + simplify "
            f"{statistics.median(sm):.1f} ms; solved {ok}/{runs}, collide on re-check {coll}/{ok}")
    row("goal", "<= 50 ms", "median, every path re-checked at the swept resolution")


if __name__ == "__main__":
    main()
