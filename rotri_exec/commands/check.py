"""``rotri-exec check PROPOSAL.json``: IK the dense targets, run every check, print the report."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from rotri_exec.commands.plan import load_config, make_executor, read_proposal
from rotri_exec.types import JointTrajectory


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
    p.add_argument("--config", help="executor config YAML (limits, margins, resolution; its max_steps and "
                                    "workspace_radius bound the input as for `plan`)")
    p.add_argument("--resolution", type=float, default=None,
                   help="swept-check resolution [m] (default: the config's, 0.005)")
    p.add_argument("--margin", type=float, default=None, help="near-miss distance [m] (default: the config's, 0.01)")
    p.add_argument("--no-values", action="store_true", help="leave the per-step values out of the JSON")
    return p


def _config(args):
    """The executor config of ``--config`` with ``--resolution`` / ``--margin`` applied."""
    cfg = load_config(args.config)
    # CheckConfig validates the values (ConfigError naming the field: exit 2)
    over = {name: getattr(args, flag) for flag, name in (("resolution", "swept_resolution"), ("margin", "near_miss_distance"))
            if getattr(args, flag) is not None}
    return dataclasses.replace(cfg, checks=dataclasses.replace(cfg.checks, **over)) if over else cfg


def run(args) -> int:
    # CLI start-up: the executor stack loads when the command runs, not for --help
    from rotri_exec.boundary import check_object_names, output_path
    from rotri_exec.formats import dumps
    from rotri_exec.pipeline import default_scene

    # the same input contract as `plan`: the boundary, the step limit, then the executor's own
    # validation of the start (joint limits, start collision) and of the workspace
    output_path(args.out, "--out")
    cfg = _config(args)
    proposal = read_proposal(args.proposal, cfg.max_steps)
    executor = make_executor(None, cfg)
    state = proposal.state
    scene = proposal.scene if proposal.scene is not None else default_scene(executor.model)
    check_object_names(proposal, scene)
    executor._validate(proposal, state, scene)
    # as Executor.check (and /v1/check): anchored at the measured state, every check
    anchored, _, ik = executor.solve_ik(proposal, state)
    print(ik.summary())
    traj = JointTrajectory.create(ik.q, anchored.grippers(), anchored.dt)
    report = executor.checker.evaluate(traj, scene, anchored)
    print(report.summary())
    if args.out:
        d = report.to_dict(with_values=not args.no_values)
        d["ik"] = {"ok": ik.ok, "max_pos_error_m": float(ik.pos_err.max()), "max_rot_error_rad": float(ik.rot_err.max()),
                   "time_ms": ik.time_ms}
        Path(args.out).write_text(dumps(d, indent=1) + "\n")
    return 0 if report.feasible else 1
