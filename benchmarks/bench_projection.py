"""QP projection of a 50-waypoint dual-arm proposal whose grippers graze, vs a placo baseline.

Cases: :func:`rotri_exec.projection.cases.graze_case` with T = 50 and penetrations of
2..8 mm (the gripper bodies overlap around the middle step). For each case:

* ours: ``Projector(model).project(traj, proposal)`` (windowed SQP, the default) and
  the same with every step a variable (``window=None``), then the feasibility checker;
* baseline (the naive chain): per-waypoint placo IK with both TCP frame tasks
  and placo's self-collision constraint (hard, margin 2 mm, trigger 3 cm), warm-started
  from the previous waypoint and iterated to convergence, then a full check.

Printed: median time, iterations, max EE deviation and the share of outputs that pass
the checker, side by side. Goals: projection <= 10 ms median when only a
graze must be fixed; 100 % of projected outputs pass the checker.
Timings on a shared 2-core machine are noisy: compare the rows of one run only.
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import placo

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import row

from rotri_exec.checks import FeasibilityChecker
from rotri_exec.ik import tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.projection import ProjectionConfig, ProjectionStatus, Projector
from rotri_exec.projection.cases import graze_case
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.types import JointTrajectory


class PlacoBaseline:
    """Per-waypoint placo IK with the self-collision constraint (the robot's own pairs)."""

    def __init__(self, model: DualArmModel):
        self.robot = placo.RobotWrapper(str(model.description.urdf_path), 0)
        pairs = sorted({tuple(model.pair_links(k)) for k in range(model.n_pairs) if "table" not in model.pair_links(k)})
        with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
            json.dump([list(p) for p in pairs], f)
        self.robot.load_collision_pairs(f.name)
        self.solver = placo.KinematicsSolver(self.robot)
        self.solver.mask_fbase(True)
        self.solver.dt = 0.05
        self.tasks = [self.solver.add_frame_task(f"{a}_tcp", np.eye(4)) for a in ("left", "right")]
        for t in self.tasks:
            t.configure("tcp", "soft", 1.0, 1.0)
        c = self.solver.add_avoid_self_collisions_constraint()
        c.self_collisions_margin = 0.002
        c.self_collisions_trigger = 0.03
        c.configure("collisions", "hard")
        self.names = model.description.joint_names

    def solve(self, targets: np.ndarray, q0: np.ndarray, max_iter: int = 100) -> tuple[np.ndarray, int]:
        for n, v in zip(self.names, q0):
            self.robot.set_joint(n, v)
        self.robot.update_kinematics()
        out = np.zeros((len(targets), 12))
        its = 0
        for t, tg in enumerate(targets):
            for task, T in zip(self.tasks, pose_to_matrix(tg)):
                task.T_world_frame = T
            for _ in range(max_iter):
                prev = np.array([self.robot.get_joint(n) for n in self.names])
                self.solver.solve(True)
                self.robot.update_kinematics()
                its += 1
                cur = np.array([self.robot.get_joint(n) for n in self.names])
                if np.abs(cur - prev).max() < 1e-7:
                    break
            out[t] = cur
        return out, its


def main(n_cases: int = 12, baseline_cases: int = 4):
    model = DualArmModel.load()
    checker = FeasibilityChecker(model)
    pens = np.linspace(0.002, 0.008, n_cases)
    cases = [graze_case(model, T=50, penetration=float(p)) for p in pens]
    for c in cases:
        assert not checker.evaluate(c.traj).feasible
    variants = {"ours: windowed SQP (default)": ProjectionConfig(),
                "ours: whole-trajectory SQP (window=None)": ProjectionConfig(window=None)}
    print(f"QP projection, 50 waypoints x 2 arms, {n_cases} graze cases (penetration 2..8 mm)")
    for name, cfg in variants.items():
        proj = Projector(model, cfg)
        proj.project(cases[0].traj, cases[0].proposal)  # warm-up (imports, JIT)
        ts, its, devs, ok = [], [], [], 0
        for c in cases:
            t0 = time.perf_counter()
            res = proj.project(c.traj, c.proposal)
            ts.append(1e3 * (time.perf_counter() - t0))
            its.append(res.iterations)
            devs.append(res.max_ee_deviation)
            ok += res.status is ProjectionStatus.PROJECTED and checker.evaluate(res.traj).feasible
        row(name, f"{statistics.median(ts):.1f} ms", f"iterations {statistics.median(its):.0f}, max EE dev "
            f"{1e3 * max(devs):.2f} mm (median {1e3 * statistics.median(devs):.2f}), pass {ok}/{n_cases}")
    # the checker alone (part of every projection: input and output)
    med_chk = statistics.median([_time(lambda: checker.evaluate(cases[0].traj)) for _ in range(10)])
    row("  of which: one checker call", f"{med_chk:.1f} ms", "")

    base = PlacoBaseline(model)
    ts, its, devs, ok = [], [], [], 0
    for c in cases[:baseline_cases]:
        t0 = time.perf_counter()
        q, k = base.solve(c.proposal.targets(), c.traj.q[0])
        rep = checker.evaluate(JointTrajectory.create(q, dt=c.traj.dt))
        ts.append(1e3 * (time.perf_counter() - t0))
        its.append(k)
        got = tcp_poses(model, q)
        devs.append(float(np.linalg.norm(got[..., :3] - c.proposal.targets()[..., :3], axis=-1).max()))
        ok += rep.feasible
    row("baseline: placo per-waypoint IK + self-collision, then check", f"{statistics.median(ts):.1f} ms",
        f"iterations {statistics.median(its):.0f}, max EE dev {1e3 * max(devs):.2f} mm, pass {ok}/{baseline_cases}")
    row("goal", "<= 10 ms", "median, graze only; 100 % pass")


def _time(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return 1e3 * (time.perf_counter() - t0)


if __name__ == "__main__":
    main()
