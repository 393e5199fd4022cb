"""``rotri-exec check PROPOSAL.json``: IK the dense targets, run every check, print the report."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub):
    p = sub.add_parser(
        "check", help="check a rotri-proposal/1 file: IK, limits, swept collisions, RoTri consistency",
        description="Solve IK for the proposal's dense TCP targets, then check joint limits, joint velocity,\n"
                    "reachability, swept collisions (self, inter-arm, table, objects, held objects) and\n"
                    "RoTri consistency. Prints a summary table; writes the rotri-report/1 JSON with -o.\n"
                    "Exit 0: feasible, 1: infeasible, 2: bad input.",
        epilog="examples:\n  rotri-exec check examples/proposal_tray_lift.json\n"
               "  rotri-exec check proposal.json -o report.json --resolution 0.002 --margin 0.02",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("proposal", help="rotri-proposal/1 JSON file ('-' for stdin)")
    p.add_argument("-o", "--out", help="write the rotri-report/1 JSON here")
    p.add_argument("--resolution", type=float, default=0.005, help="swept-check resolution [m] (default 0.005)")
    p.add_argument("--margin", type=float, default=0.01, help="near-miss margin [m] (default 0.01)")
    p.add_argument("--no-values", action="store_true", help="leave the per-step values out of the JSON")
    return p


def run(args) -> int:
    from rotri_exec.checks import CheckConfig, FeasibilityChecker
    from rotri_exec.commands.plan import read_proposal
    from rotri_exec.formats import dumps
    from rotri_exec.ik import TrajectoryIK
    from rotri_exec.model import DualArmModel
    from rotri_exec.pipeline import default_scene
    from rotri_exec.types import JointTrajectory

    proposal = read_proposal(args.proposal)
    cfg = CheckConfig(resolution=args.resolution, margin=args.margin)
    model = DualArmModel.load()
    # design.md: a missing scene means the robot's default scene
    scene = proposal.scene if proposal.scene is not None else default_scene(model)
    ik = TrajectoryIK(model).solve(proposal.targets(), proposal.state.q)
    print(ik.summary())
    traj = JointTrajectory.create(ik.q, proposal.grippers(), proposal.dt)
    report = FeasibilityChecker(model, cfg).evaluate(traj, scene, proposal)
    print(report.summary())
    if args.out:
        d = report.to_dict(with_values=not args.no_values)
        d["ik"] = {"ok": ik.ok, "max_pos_error_m": float(ik.pos_err.max()), "max_rot_error_rad": float(ik.rot_err.max()),
                   "time_ms": ik.time_ms}
        Path(args.out).write_text(dumps(d, indent=1) + "\n")
    return 0 if report.feasible else 1
