"""Swept collision checking of a 50-waypoint dual-arm trajectory, vs Pinocchio in the same run.

Figures:
* the swept check of a 50-waypoint trajectory at 5 mm resolution (subdivision + exact
  per-group minimum distance of every checked configuration), and the whole
  ``FeasibilityChecker.evaluate`` (all seven checks);
* exact dual-arm configurations per second of the compiled kernel, along dense paths
  (consecutive configurations share bounds) and on independent random configurations;
* baselines on the same configurations: ``pinocchio.computeCollisions`` over all 304 pairs
  (boolean, stops at nothing) and ``pinocchio.computeDistances`` (exact distances, what the
  kernel computes), each a Python loop over configurations.

Goal: >= 200,000 exact configurations/s on one core, <= 1 ms for the swept trajectory.
This machine is shared: wall times are noisy; CPU times (process_time) are printed beside them.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import pinocchio as pin
from _common import median_ms, row

from rotri_exec.checks import CheckConfig, CheckContext, CollisionCheck, FeasibilityChecker
from rotri_exec.geometry import kernels
from rotri_exec.geometry.sweep import subdivide, substep_counts
from rotri_exec.geometry.world import CollisionWorld
from rotri_exec.ik import TrajectoryIK, tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.types import JointTrajectory


def trajectory(model, T=50):
    """Both TCPs from home towards the shared region in front (0.15 m each in y, 0.1 m down)."""
    s = np.linspace(0.0, 1.0, T)
    home = tcp_poses(model, model.home[None])[0]
    tg = np.repeat(home[None], T, 0)
    tg[:, 0, 1] -= 0.15 * s
    tg[:, 1, 1] += 0.15 * s
    tg[:, :, 2] -= 0.1 * s[:, None]
    tg[:, 0, 0] += 0.1 * s
    return TrajectoryIK(model).solve(tg, model.home).q


def cpu_ms(fn, runs):
    t = time.process_time()
    for _ in range(runs):
        fn()
    return 1e3 * (time.process_time() - t) / runs


def main():
    model = DualArmModel.load()
    cfg = CheckConfig()
    world = CollisionWorld(model, None, cfg)
    lay = world.layout()
    q = trajectory(model)
    traj = JointTrajectory.create(q, None, 0.05)
    Q, _, _ = subdivide(q, substep_counts(q, lay.lever, cfg.swept_resolution, cfg.max_substeps))
    world.group_minima(Q[:2], lay)  # compile / load the kernel
    check, ctx = CollisionCheck(cfg), CheckContext(traj=traj, world=world)
    checker = FeasibilityChecker(model, cfg)
    checker.world(None)

    print(f"Swept collision checking, dual xArm6, {model.n_pairs} robot pairs "
          f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores: timings are noisy)")
    print(f"  trajectory: 50 waypoints, resolution {cfg.swept_resolution * 1e3:.0f} mm -> {len(Q)} checked configurations")
    med, p95 = median_ms(lambda: world.group_minima(Q, lay), runs=200)
    row("kernel: exact group minima of the swept trajectory", f"{med:.3f} ms", f"p95 {p95:.3f}, "
        f"cpu {cpu_ms(lambda: world.group_minima(Q, lay), 200):.3f} ms, {kernels.LAST_STATS[0] / len(Q):.1f} exact pairs/config")
    med, p95 = median_ms(lambda: (check.forget(), check.evaluate(ctx)), runs=100)  # not its kept report
    row("CollisionCheck.evaluate (subdivide + kernel + report)", f"{med:.3f} ms", f"p95 {p95:.3f} ms")
    med, p95 = median_ms(lambda: checker.evaluate(traj), runs=50)
    row("FeasibilityChecker.evaluate (all seven checks)", f"{med:.3f} ms", f"p95 {p95:.3f} ms")

    # throughput: dense paths (random smooth joint paths, ~5 mm apart) and independent configurations
    rng = np.random.default_rng(0)
    paths = []
    for _ in range(40):
        a = np.clip(model.home + rng.uniform(-0.8, 0.8, 12), model.lower, model.upper)
        b = np.clip(model.home + rng.uniform(-0.8, 0.8, 12), model.lower, model.upper)
        n = substep_counts(np.stack([a, b]), lay.lever, cfg.swept_resolution, 10**6)[0]
        paths.append(a + np.linspace(0, 1, n + 1)[:, None] * (b - a))
    dense = np.concatenate(paths)
    indep = np.clip(model.home + rng.uniform(-0.8, 0.8, (20000, 12)), model.lower, model.upper)
    print(f"  throughput ({len(dense)} configurations on 40 dense paths; {len(indep)} independent ones); "
          "CPU time, median of 5 interleaved rounds")
    data = model.model.createData()
    gd = pin.GeometryData(model.geom_model)
    sub = dense[:2000]

    def pin_collisions():
        for x in sub:
            pin.computeCollisions(model.model, data, model.geom_model, gd, x, False)

    def pin_distances():
        for x in sub:
            pin.computeDistances(model.model, data, model.geom_model, gd, x)

    runs = {"kernel, dense paths": (lambda: world.group_minima(dense, lay), len(dense)),
            "kernel, independent configurations": (lambda: world.group_minima(indep, lay), len(indep)),
            "baseline: pin.computeCollisions, all pairs": (pin_collisions, len(sub)),
            "baseline: pin.computeDistances, all pairs": (pin_distances, len(sub))}
    rate = {k: [] for k in runs}
    for _ in range(5):  # interleaved, so that the shared machine's load hits all alike
        for k, (fn, n) in runs.items():
            rate[k].append(n / (cpu_ms(fn, 1) * 1e-3))
    world.group_minima(dense, lay)
    per_dense = kernels.LAST_STATS[0] / len(dense)
    world.group_minima(indep, lay)
    per_indep = kernels.LAST_STATS[0] / len(indep)
    base = float(np.median(rate["baseline: pin.computeCollisions, all pairs"]))
    notes = {"kernel, dense paths": f"exact; {per_dense:.1f} exact pairs/config",
             "kernel, independent configurations": f"exact; {per_indep:.1f} exact pairs/config",
             "baseline: pin.computeCollisions, all pairs": "boolean, Python loop over configurations",
             "baseline: pin.computeDistances, all pairs": "exact distances, Python loop over configurations"}
    for k, v in rate.items():
        med = float(np.median(v))
        row(k, f"{med:,.0f} /s", f"{med / base:4.1f}x computeCollisions; {notes[k]}")
    # exactness on the same configurations
    dk, _ = world.group_minima(sub[::10], lay)
    err = 0.0
    for b, x in enumerate(sub[::10]):
        pin.computeDistances(model.model, data, model.geom_model, gd, x)
        d = np.array([r.min_distance for r in gd.distanceResults])
        for g, name in enumerate(("self_left", "self_right", "inter_arm", "table")):
            err = max(err, abs(dk[b, g] - d[model.groups[name].pairs].min()))
    row("max |kernel - computeDistances| per group", f"{err:.1e} m", f"{len(sub[::10])} configurations")
    row("goal", ">= 200,000 /s", "exact; <= 1 ms for the swept 50-waypoint trajectory")


if __name__ == "__main__":
    main()
