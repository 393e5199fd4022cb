"""``rotri-exec eval``: closed-loop evaluation of a policy through the executor in the task simulation.

Progress goes to stderr (a tqdm bar with the success count, off with ``--no-progress`` or when
stderr is not a terminal; each episode's outcome line either way); stdout gets the table and
its legend (:func:`policy.evaluation.metrics.legend`), then the files written.
"""

from __future__ import annotations

import argparse
import sys

from policy.evaluation.checkpoints import LOOP_FIELDS
from rotri_exec.exceptions import ConfigError
from rotri_exec.tasks.base import WORLDS


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "eval", help="closed-loop evaluation of a policy (policy -> executor -> simulation)",
        description="Each decision: the policy proposes (keyposes + dense actions), the executor plans (or IK "
                    "only with --no-executor), the task world executes until the next keypose; until success "
                    "or --max-decisions. Prints a table and a legend of its columns; --out writes the results JSON "
                    "and the first failure's HTML.",
        epilog="examples:\n  rotri-exec eval --task lift_tray --checkpoint policy/checkpoints/tiny --episodes 10 --seed 1000\n  rotri-exec eval --task lift_tray --checkpoint expert --episodes 5 --seed 1000 --no-executor",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", required=True, help="task name")
    p.add_argument("--checkpoint", default="shipped",
                   help="checkpoint folder or training run (RUN/best); 'shipped' (default): the checkpoint shipped "
                        "for the task (policy/checkpoints/); 'expert' replays the scripted expert")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=1000, help="first episode seed (keep test seeds apart from training)")
    p.add_argument("--no-executor", action="store_true", help="IK only: no checks, projection or planning")
    p.add_argument("--world", choices=WORLDS, default="kinematic",
                   help="where the plans run: the kinematic task world (grasp and support rules) or MuJoCo "
                        "contact physics (default kinematic)")
    p.add_argument("--twin-mujoco", action="store_true",
                   help="with the kinematic world: run every executed plan also in a MuJoCo twin of the episode "
                        "and judge both (where the two worlds disagree on identical plans)")
    p.add_argument("--max-decisions", type=int, default=None,
                   help="decision budget per episode (default: the task's, about twice its expert's keyposes: "
                        "10, or 20 for handover_item and put_item_in_drawer)")
    # the loop settings below default to None: unset, the checkpoint's loop.json (or EvalConfig's default) decides
    p.add_argument("--gripper-window", type=int, default=None,
                   help="end a motion at the dense actions' gripper change when it lies this close to the "
                        "keypose that changes the gripper (0: at the keypose head's index)")
    p.add_argument("--gripper-events", action=argparse.BooleanOptionalAction, default=None,
                   help="end a motion at the next keypose that opens or closes a gripper (pass through the others)")
    p.add_argument("--gripper-debounce", type=int, default=None,
                   help="binarise dense gripper commands; a change counts when it holds this many steps (0: off)")
    p.add_argument("--gripper-from-keyposes", action=argparse.BooleanOptionalAction, default=None,
                   help="dense gripper commands from the keypose head (each keypose's command from its index on)")
    p.add_argument("--snap-to-keypose", action=argparse.BooleanOptionalAction, default=None,
                   help="a motion that ends at a keypose ends at the keypose head's TCP poses (the last dense "
                        "targets blended onto them)")
    p.add_argument("--binary-gripper", action=argparse.BooleanOptionalAction, default=None,
                   help="feed back the world's binary gripper state (0 / 1) instead of the last command")
    p.add_argument("--no-checkpoint-loop", action="store_true",
                   help="ignore the checkpoint's loop.json (its loop settings chosen on validation, e.g. "
                        "gripper_from_keyposes; applied to the loop settings above that are not given)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument("--out", default=None, help="folder for eval_<task>_<mode>.json and the failure HTML")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (none either when stderr is not a terminal)")
    return p


def loop_flags() -> tuple[str, ...]:
    """The loop settings this command has a flag for: the checkpoint loop fields but the cut's minimum step."""
    return tuple(k for k in LOOP_FIELDS if k != "min_keypose_step")


def run(args) -> int:
    import torch  # CLI start-up: torch and the closed loop load when the command runs

    from policy.evaluation.loop import EvalConfig  # CLI start-up
    from policy.evaluation.metrics import legend  # CLI start-up
    from policy.evaluation.run import evaluate  # CLI start-up

    if args.episodes < 1:
        raise ConfigError(f"`--episodes` must be >= 1. Got {args.episodes}")
    torch.set_num_threads(args.threads)
    given = {k: getattr(args, k) for k in loop_flags() if getattr(args, k) is not None}
    cfg = EvalConfig(mode="ik_only" if args.no_executor else "executor", max_decisions=args.max_decisions,
                     world=args.world, twin_mujoco=args.twin_mujoco, **given)

    from tqdm import tqdm  # CLI start-up

    # disable=None: tqdm draws only on a terminal
    bar = tqdm(total=args.episodes, desc=args.task, unit="ep", file=sys.stderr,
               disable=True if args.no_progress else None)
    done = {"episodes": 0, "successes": 0}

    def progress(r):
        done["episodes"] += 1
        done["successes"] += int(r.success)
        twin = "" if r.twin is None else f"; MuJoCo twin: {'success' if r.twin['success'] else 'failure'} ({r.twin['reason']})"
        bar.write(f"  seed {r.seed}: {r.status.value} after {len(r.decisions)} decisions ({r.time_s:.0f} s): "
                  f"{r.reason}{twin}", file=sys.stderr)
        bar.set_postfix(success=f"{done['successes']}/{done['episodes']}", refresh=False)
        bar.update(1)

    try:
        res = evaluate(args.task, args.checkpoint, args.episodes, args.seed, cfg, args.out, progress,
                       checkpoint_settings=not args.no_checkpoint_loop, explicit=set(given))
    finally:
        bar.close()
    if res.get("checkpoint_loop"):
        print(f"loop settings of the checkpoint (loop.json): {res['checkpoint_loop']}", file=sys.stderr)
    print(res["table"])
    print(f"columns:\n{legend()}")
    m = res["metrics"]
    if "twin_successes" in m:
        print(f"MuJoCo twin on the same plans: {m['twin_successes']}/{m['episodes']} successes; the worlds disagree "
              f"on {m['twin_disagreements']}/{m['episodes']} episodes (seeds {m['twin_disagreeing_seeds']})")
    if res.get("results_json"):
        print(f"results: {res['results_json']}")
    if res.get("first_failure_html"):
        print(f"first failure: {res['first_failure_html']}")
    return 0
