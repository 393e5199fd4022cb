"""``rotri-exec plan PROPOSAL.json -o PLAN.json``: the executor on one proposal."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(sub):
    p = sub.add_parser(
        "plan", help="plan a rotri-proposal/1 file into a rotri-plan/1 (checks, projection, fallback, timing)",
        description="Plan a proposal: IK -> checks -> QP projection -> OMPL fallback -> TOPPRA -> final check.\n"
                    "Exit 0: feasible plan, 1: infeasible (see the reason), 2: bad input.",
        epilog="examples:\n  rotri-exec plan examples/proposal_tray_lift.json -o plan.json\n"
               "  rotri-exec plan proposal.json --config my_limits.yaml > plan.json",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("proposal", help="rotri-proposal/1 JSON file ('-' for stdin)")
    p.add_argument("-o", "--out", help="write the rotri-plan/1 JSON here (default: stdout)")
    p.add_argument("--config", help="executor config YAML (limits, margins, resolution, rates, budgets)")
    return p


def read_proposal(arg: str, max_steps: int | None = None):
    """The proposal file ``arg`` ('-': stdin) through the input boundary (:mod:`rotri_exec.boundary`)."""
    # CLI start-up: the boundary and the config stack load when a command reads a proposal
    from rotri_exec.formats import read_proposal as read

    return read(arg, max_steps)


def load_config(config_path: str | None):
    from rotri_exec.config import ExecutorConfig  # CLI start-up: the stages' configs

    return ExecutorConfig.from_yaml(config_path) if config_path else ExecutorConfig()


def make_executor(config_path: str | None, config=None):
    from rotri_exec.pipeline import Executor  # CLI start-up: the executor stack

    return Executor(config=config or load_config(config_path))


def run(args) -> int:
    # CLI start-up: the executor stack loads when the command runs, not for --help
    from rotri_exec.boundary import check_object_names, output_path
    from rotri_exec.formats import dumps
    from rotri_exec.pipeline import default_scene

    # everything that can be refused is refused before the model loads and the planner runs
    output_path(args.out, "--out")
    cfg = load_config(args.config)
    proposal = read_proposal(args.proposal, cfg.max_steps)
    executor = make_executor(None, cfg)
    check_object_names(proposal, proposal.scene or default_scene(executor.model))
    plan = executor.plan(proposal)
    text = dumps(plan.to_dict())
    if args.out:
        Path(args.out).write_text(text)
        print(plan.summary())
    else:
        sys.stdout.write(text + "\n")
        print(plan.summary(), file=sys.stderr)
    return 0 if plan.feasible else 1
