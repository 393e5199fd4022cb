"""``rotri-exec demo``: the main job on the embedded default scene."""

from __future__ import annotations

import numpy as np


def add_parser(sub):
    p = sub.add_parser("demo", help="run the executor on the embedded default scene and print a report")
    p.add_argument("--out", default="out/demo", help="folder for the plan JSON and the HTML page")
    return p


def run(args) -> int:
    from rotri_exec.ik import TrajectoryIK, tcp_poses
    from rotri_exec.model import DualArmModel
    from rotri_exec.state import RobotState

    model = DualArmModel.load()
    state = RobotState(model)
    home_tcp = state.tcp_poses()
    print("rotri-exec demo: dual xArm6 on the default scene")
    print(f"  collision model: {len(model.geom_model.geometryObjects)} primitives, {model.n_pairs} pairs "
          + ", ".join(f"{k} {len(v.pairs)}" for k, v in model.groups.items()))
    for a, arm in enumerate(("left", "right")):
        print(f"  {arm:5s} TCP at home: {np.round(home_tcp[a, :3], 3).tolist()} m")
    d = state.compute_distances()
    print(f"  min distance at home: {d.min() * 100:.1f} cm ({' / '.join(model.pair_names(int(np.argmin(d))))})")
    # a 50-waypoint move of both TCPs towards the shared region in front
    T = 50
    s = np.linspace(0.0, 1.0, T)
    targets = np.repeat(home_tcp[None], T, 0)
    targets[:, 0, 1] -= 0.15 * s
    targets[:, 1, 1] += 0.15 * s
    targets[:, :, 2] -= 0.1 * s[:, None]
    res = TrajectoryIK(model).solve(targets, model.home)
    print("  " + res.summary())
    got = tcp_poses(model, res.q)
    print(f"  final TCPs: left {np.round(got[-1, 0, :3], 3).tolist()}, right {np.round(got[-1, 1, :3], 3).tolist()}")
    return 0 if res.ok else 1
