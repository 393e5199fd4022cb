"""TOPPRA timing of a 12-DOF, 50-waypoint path: our wrapper vs references, same run.

Rows:
* rotri_exec TimeParameterizer with solver='compiled': TOPP-RA (compiled solver) + constant path
  acceleration, 6 gridpoints per waypoint interval, measured overshoot corrected, sampled
  at 100 Hz and every sample re-checked (the figure includes all of it); and the same
  with toppra's own TOPPRA (seidel solver wrapper) on the same discretized problem;
* the same with 10x gridpoints (the accuracy reference for the duration);
* plain TOPPRA (toppra's own constraints, seidel, ParametrizeConstAccel) at the same and
  at 10x gridpoints: its time, duration and sampled overshoot (what is being corrected);
* trapezoidal per-segment timing: rest-to-rest in every waypoint interval, the slowest
  joint's trapezoid sets each interval's time.

Goals: <= 4 ms per 50-waypoint path with the sampled limits verified within
0.5%; duration within 1% of the fine-grid reference and >= 20% shorter than the
trapezoidal baseline. The machine is shared (2 cores, several engineers): timings are
noisy; compare rows of the same run only.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import toppra.algorithm as talgo
import toppra.constraint as tcon
from _common import cpu_ms, median_ms, row

from rotri_exec.ik import TrajectoryIK, tcp_poses
from rotri_exec.model import DualArmModel
from rotri_exec.timing import TimeParameterizer, TimingConfig
from rotri_exec.timing.path import SegmentPath
from rotri_exec.types import JointTrajectory

logging.getLogger("toppra").setLevel(logging.ERROR)
V, A = 2.14, 10.0


def wiggly_path(home, T=50, amplitude=0.3, seed=0):
    """The tests' wiggly 12-DOF path (tests/timing_paths.py)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, T)
    q = np.empty((T, 12))
    for j in range(12):
        phase = rng.uniform(0, 2 * np.pi)
        q[:, j] = amplitude * (np.sin(2 * np.pi * (1 + j % 3) * s + phase) - np.sin(phase)) + 0.15 * s * rng.normal()
    return home + q


def ik_path(model, T=50):
    """Both TCPs along arcs in front of the robot, solved by the trajectory IK."""
    s = np.linspace(0.0, 1.0, T)
    start = tcp_poses(model, model.home[None])[0]
    tg = np.repeat(start[None], T, 0)
    tg[:, 0, 0] += 0.15 * np.sin(np.pi * s)
    tg[:, 0, 1] -= 0.2 * s
    tg[:, 1, 0] += 0.1 * s
    tg[:, 1, 2] -= 0.15 * np.sin(np.pi * s)
    res = TrajectoryIK(model).solve(tg, model.home)
    assert res.ok
    return res.q


def trapezoid_time(d, v, a):
    """Rest-to-rest time of a distance d [rad] with limits v, a (per joint, vectorised)."""
    d = np.abs(d)
    tri = d < v * v / a
    return np.where(tri, 2 * np.sqrt(d / a), d / v + v / a)


def trapezoid_baseline(q):
    return float(sum(trapezoid_time(dq, V, A).max() for dq in np.diff(q, axis=0)))


def plain_toppra(q, per):
    path = SegmentPath(q, per)
    inst = talgo.TOPPRA([tcon.JointVelocityConstraint(np.full(12, V)), tcon.JointAccelerationConstraint(np.full(12, A))],
                        path, gridpoints=path.gridpoints, solver_wrapper="seidel", parametrizer="ParametrizeConstAccel")
    return inst.compute_trajectory()


def overshoot(traj):
    t = np.arange(0.0, traj.duration, 0.01)
    return np.abs(traj(t, 1)).max() / V - 1, np.abs(traj(t, 2)).max() / A - 1


def bench(model, name, q):
    path = JointTrajectory.create(q)
    cfg = TimingConfig(solver="compiled")
    ours = TimeParameterizer(model, cfg)
    fine = TimeParameterizer(model, TimingConfig(solver="compiled", gridpoints_per_interval=10 * cfg.gridpoints_per_interval))
    r, rf = ours.parameterize(path), fine.parameterize(path)
    assert r.ok and rf.ok, (r.reason, rf.reason)
    med, p95 = median_ms(lambda: ours.parameterize(path), runs=30)
    cpu = cpu_ms(lambda: ours.parameterize(path))
    seidel = TimeParameterizer(model, TimingConfig(solver="toppra"))
    rs = seidel.parameterize(path)
    med_s, _ = median_ms(lambda: seidel.parameterize(path), runs=10, warmup=1)
    cpu_s = cpu_ms(lambda: seidel.parameterize(path), runs=10, warmup=1)
    med_f, _ = median_ms(lambda: fine.parameterize(path), runs=5, warmup=1)
    per = cfg.gridpoints_per_interval
    tp, tpf = plain_toppra(q, per), plain_toppra(q, 10 * per)
    med_t, _ = median_ms(lambda: plain_toppra(q, per), runs=30)
    cpu_t = cpu_ms(lambda: plain_toppra(q, per), runs=10, warmup=1)
    med_tf, _ = median_ms(lambda: plain_toppra(q, 10 * per), runs=5, warmup=1)
    trap = trapezoid_baseline(q)
    n_grid = r.segments[0].gridpoints
    print(f"\n{name}: 12 DOF, {len(q)} waypoints, v {V} rad/s, a {A} rad/s^2, 100 Hz")
    row("rotri_exec TimeParameterizer (solver='compiled', default)", f"{med:.2f} ms",
        f"p95 {p95:.2f} ms, cpu {cpu:.2f} ms, {n_grid} gridpoints, duration {r.duration:.4f} s, "
        f"sampled/limit vel {r.max_vel_ratio:.4f} acc {r.max_acc_ratio:.4f}")
    row("  peer: same with solver='toppra' (seidel)", f"{med_s:.2f} ms",
        f"cpu {cpu_s:.2f} ms, duration {rs.duration:.4f} s ({100 * (rs.duration / r.duration - 1):+.5f}%), "
        f"sampled/limit vel {rs.max_vel_ratio:.4f} acc {rs.max_acc_ratio:.4f}")
    row("  reference: same, 10x gridpoints", f"{med_f:.2f} ms",
        f"duration {rf.duration:.4f} s -> ours {100 * (r.duration / rf.duration - 1):+.2f}%")
    ov_v, ov_a = overshoot(tp)
    row(f"  plain TOPPRA, {n_grid} gridpoints", f"{med_t:.2f} ms",
        f"cpu {cpu_t:.2f} ms, duration {tp.duration:.4f} s, sampled overshoot vel {100 * ov_v:+.2f}% acc {100 * ov_a:+.2f}%")
    ov_v, ov_a = overshoot(tpf)
    row(f"  plain TOPPRA, {len(SegmentPath(q, 10 * per).gridpoints)} gridpoints", f"{med_tf:.2f} ms",
        f"duration {tpf.duration:.4f} s, sampled overshoot vel {100 * ov_v:+.2f}% acc {100 * ov_a:+.2f}%")
    row("  baseline: trapezoid per segment", "-",
        f"duration {trap:.4f} s -> ours {100 * (1 - r.duration / trap):.1f}% shorter")
    row("  goal", "<= 4 ms", "limits within 0.5%, within 1% of 10x grid, >= 20% shorter than trapezoid")


def main():
    model = DualArmModel.load()
    bench(model, "wiggly joint path (tests/timing_paths.py)", wiggly_path(model.home))
    bench(model, "IK of two TCP arcs", ik_path(model))


if __name__ == "__main__":
    main()
