"""``rotri-exec plan PROPOSAL.json -o PLAN.json``: the executor on one proposal."""

from __future__ import annotations

import sys
from pathlib import Path


def add_parser(sub):
    p = sub.add_parser(
        "plan", help="plan a rotri-proposal/1 file into a rotri-plan/1 (checks, projection, fallback, timing)",
        description="Plan a proposal: IK -> checks -> QP projection -> OMPL fallback -> TOPPRA -> final check.\n"
                    "Exit 0: feasible plan, 1: infeasible (see the reason), 2: bad input.",
        epilog="examples:\n  rotri-exec plan examples/proposal_tray_lift.json -o plan.json\n"
               "  rotri-exec plan proposal.json --config my_limits.yaml > plan.json",
        formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    p.add_argument("proposal", help="rotri-proposal/1 JSON file ('-' for stdin)")
    p.add_argument("-o", "--out", help="write the rotri-plan/1 JSON here (default: stdout)")
    p.add_argument("--config", help="executor config YAML (limits, margins, resolution, rates, budgets)")
    return p


def read_proposal(arg: str):
    from rotri_exec.formats import load_file, loads, proposal_from_dict

    data = loads(sys.stdin.read()) if arg == "-" else load_file(arg)
    return proposal_from_dict(data)


def make_executor(config_path: str | None):
    from rotri_exec.config import ExecutorConfig
    from rotri_exec.pipeline import Executor

    cfg = ExecutorConfig.from_yaml(config_path) if config_path else ExecutorConfig()
    return Executor(config=cfg)


def run(args) -> int:
    from rotri_exec.formats import dumps

    proposal = read_proposal(args.proposal)
    plan = make_executor(args.config).plan(proposal)
    text = dumps(plan.to_dict())
    if args.out:
        Path(args.out).write_text(text)
        print(plan.summary())
    else:
        sys.stdout.write(text + "\n")
        print(plan.summary(), file=sys.stderr)
    return 0 if plan.feasible else 1
