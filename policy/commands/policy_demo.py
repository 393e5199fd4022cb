"""``rotri-exec policy-demo``: the shipped RoTri-Diff checkpoint in the closed loop on one episode.

Observation -> proposal -> executor -> task simulation, decision by decision, on a held-out
seed of the default scene; the report goes to stdout (its last line says SUCCESS or
FAILURE) and the last plan's meshcat page to ``OUT/policy_demo.html``. ``make demo`` runs it
after ``rotri-exec demo``. Exit 0 when the task succeeds, 1 when it does not.
"""

from __future__ import annotations

import argparse

from policy.evaluation.checkpoints import DEMO_SEED, DEMO_TASK, FAILING_SEED
from rotri_exec.exceptions import InvalidInput
from rotri_exec.tasks.registry import task_names


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "policy-demo", help="the shipped policy in the closed loop on one episode (make demo's second half)",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"examples:\n  rotri-exec policy-demo                      # {DEMO_TASK}, seed {DEMO_SEED}: solved\n"
               f"  rotri-exec policy-demo --seed {FAILING_SEED}          # a test seed the shipped policy fails\n"
               "  rotri-exec policy-demo --task lift_ball --seed 1001")
    p.add_argument("--task", default=DEMO_TASK, help=f"task name (default {DEMO_TASK})")
    p.add_argument("--seed", type=int, default=DEMO_SEED, help=f"episode seed (default {DEMO_SEED})")
    p.add_argument("--checkpoint", default=None,
                   help="checkpoint folder (default: the task's shipped checkpoint)")
    p.add_argument("--max-decisions", type=int, default=None, help="decision budget (default: the task's)")
    p.add_argument("--out", default="out/demo", help="folder for policy_demo.html (default out/demo)")
    return p


def run(args) -> int:
    from policy.evaluation.demo import run_policy_demo  # CLI start-up: torch, the executor

    if args.task not in task_names():
        raise InvalidInput("--task", f"unknown task {args.task!r}; one of {', '.join(task_names())}")
    if args.max_decisions is not None and args.max_decisions < 1:
        raise InvalidInput("--max-decisions", f"must be >= 1. Got {args.max_decisions}")
    report = run_policy_demo(task=args.task, seed=args.seed, checkpoint=args.checkpoint, out=args.out,
                             max_decisions=args.max_decisions)
    print(report["text"])
    return 0 if report["result"].success else 1
