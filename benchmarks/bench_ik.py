"""Trajectory IK for a 50-waypoint dual-arm trajectory vs a per-waypoint placo loop.

Baseline: placo's KinematicsSolver with a frame task per TCP, each waypoint iterated
to convergence (solve + update_kinematics until the step is below 1e-9), warm-started
from the previous waypoint. Goal: <= 1.5 ms for the 50 waypoints, both arms.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import placo  # noqa: E402
from _common import median_ms, row  # noqa: E402

from rotri_exec.ik import IKConfig, TrajectoryIK, tcp_poses  # noqa: E402
from rotri_exec.model import DualArmModel  # noqa: E402
from rotri_exec.spatial import pose_to_matrix  # noqa: E402


def make_targets(model, T=50):
    s = np.linspace(0.0, 1.0, T)
    start = tcp_poses(model, model.home[None])[0]
    tg = np.repeat(start[None], T, 0)
    tg[:, 0, 0] += 0.15 * s
    tg[:, 0, 1] -= 0.1 * s
    tg[:, 1, 0] += 0.1 * s
    tg[:, 1, 2] -= 0.12 * s
    return tg


class PlacoLoop:
    def __init__(self, model):
        self.robot = placo.RobotWrapper(str(model.description.urdf_path), placo.Flags.ignore_collisions)
        self.solver = placo.KinematicsSolver(self.robot)
        self.solver.mask_fbase(True)
        self.tasks = [self.solver.add_frame_task(f"{a}_tcp", np.eye(4)) for a in ("left", "right")]
        for t in self.tasks:
            t.configure("tcp", "soft", 1.0, 1.0)
        self.names = model.description.joint_names

    def solve(self, targets, q0):
        for n, v in zip(self.names, q0):
            self.robot.set_joint(n, v)
        self.robot.update_kinematics()
        out = np.zeros((len(targets), 12))
        for t, tg in enumerate(targets):
            for task, T in zip(self.tasks, pose_to_matrix(tg)):
                task.T_world_frame = T
            for _ in range(100):
                prev = np.array([self.robot.get_joint(n) for n in self.names])
                self.solver.solve(True)
                self.robot.update_kinematics()
                cur = np.array([self.robot.get_joint(n) for n in self.names])
                if np.abs(cur - prev).max() < 1e-9:
                    break
            out[t] = cur
        return out


def main():
    model = DualArmModel.load()
    targets = make_targets(model)
    ik = TrajectoryIK(model)
    res = ik.solve(targets, model.home)
    med, p95 = median_ms(lambda: ik.solve(targets, model.home))
    err = np.linalg.norm(tcp_poses(model, res.q)[..., :3] - targets[..., :3], axis=-1).max()
    ik_np = TrajectoryIK(model, IKConfig(compiled=False))
    med_np, p95_np = median_ms(lambda: ik_np.solve(targets, model.home))
    placo_loop = PlacoLoop(model)
    qp = placo_loop.solve(targets, model.home)
    med_p, p95_p = median_ms(lambda: placo_loop.solve(targets, model.home), runs=10, warmup=1)
    err_p = np.linalg.norm(tcp_poses(model, qp)[..., :3] - targets[..., :3], axis=-1).max()
    print("Trajectory IK, 50 waypoints x 2 arms (median of runs, same process)")
    row("rotri_exec TrajectoryIK (compiled Newton loop)", f"{med:.2f} ms", f"p95 {p95:.2f} ms, max pos err {err * 1e3:.4f} mm")
    row("rotri_exec TrajectoryIK (numpy batched, same iteration)", f"{med_np:.2f} ms", f"p95 {p95_np:.2f} ms")
    row("baseline: placo per-waypoint loop", f"{med_p:.2f} ms", f"p95 {p95_p:.2f} ms, max pos err {err_p * 1e3:.4f} mm")
    row("goal", "<= 1.5 ms", "same accuracy")


if __name__ == "__main__":
    main()
