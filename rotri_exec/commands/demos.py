"""``rotri-exec demos``: scripted-expert demonstrations of a task, as HDF5 episodes + a dataset card."""

from __future__ import annotations

import argparse
import sys

from rotri_exec.exceptions import ConfigError
from rotri_exec.tasks.base import WORLDS
from rotri_exec.tasks.registry import get_task


def add_parser(sub):
    p = sub.add_parser("demos", help="generate scripted-expert demonstrations of a bimanual task (HDF5 + card)",
                       epilog="examples:\n  rotri-exec demos --task lift_tray --episodes 100 --workers 2 --out data/lift_tray\n"
                              "  rotri-exec demos --task put_item_in_drawer --episodes 10 --world mujoco --out data/drawer_mj\n"
                              "  rotri-exec demos --task nope   # exit 2, lists the known tasks",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", required=True, help="task name (an unknown name lists the known tasks)")
    p.add_argument("--episodes", type=int, default=10, help="number of episodes (seeds SEED .. SEED+N-1)")
    p.add_argument("--out", default=None, help="output folder (default: data/<task>)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes")
    p.add_argument("--obs-every", type=int, default=0,
                   help="also render every n-th step (default 0: the first step and the keyposes only)")
    p.add_argument("--image-size", type=int, default=128, help="camera resolution [px]")
    p.add_argument("--planner", choices=("executor", "chain"), default="executor",
                   help="segment planner: the project's Executor (default) or the plain IK + TOPPRA + checks chain")
    p.add_argument("--perturb-pos", type=float, default=0.0, metavar="M",
                   help="DART-style noise: per-axis std of the free-space approach waypoints' positions [m] (default 0)")
    p.add_argument("--perturb-rot", type=float, default=0.0, metavar="RAD",
                   help="per-axis std of their rotation vectors [rad] (default 0)")
    p.add_argument("--miss-rate", type=float, default=0.0, metavar="P",
                   help="recovery demonstrations: fraction of episodes whose first grasp misses on purpose, then "
                        "the expert opens, backs off and grasps again (default 0)")
    p.add_argument("--world", choices=WORLDS, default="kinematic",
                   help="where the expert's motions run: the kinematic task world or MuJoCo contact physics "
                        "(default kinematic)")
    p.add_argument("--keep-failed", action="store_true", help="also write episodes whose expert failed")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def run(args) -> int:
    from rotri_exec.tasks.dataset import (  # CLI start-up: the expert and the executor
        GenerateConfig,
        generate,
    )

    get_task(args.task)  # NotFound (exit 2) lists the tasks
    if args.episodes < 1:
        raise ConfigError(f"`--episodes` must be >= 1. Got {args.episodes}")
    cfg = GenerateConfig(workers=args.workers, keep_failed=args.keep_failed, obs_every=args.obs_every,
                         image_size=args.image_size, backend=args.planner,
                         perturb_pos=args.perturb_pos, perturb_rot=args.perturb_rot, miss_rate=args.miss_rate,
                         world=args.world)
    out = args.out or f"data/{args.task}"
    bar = None
    if not args.no_progress:
        from tqdm import tqdm  # CLI start-up

        bar = tqdm(total=args.episodes, desc=args.task, unit="ep", file=sys.stderr)
    n_ok = [0]

    def progress(r):
        n_ok[0] += int(r.success)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(success=f"{n_ok[0]}/{bar.n}")

    card = generate(args.task, args.episodes, out, seed=args.seed, cfg=cfg, progress=progress)
    if bar is not None:
        bar.close()
    s = card["expert_success"]
    kp = card["keypose_heuristic"]
    print(f"{args.task}: {s['succeeded']}/{card['count']} expert successes, {card['written']} episodes written "
          f"to {out} ({card['sizes']['bytes_total'] / 1e6:.1f} MB), keypose heuristic precision "
          f"{kp['precision_mean'] if kp['precision_mean'] is not None else float('nan'):.3f} recall "
          f"{kp['recall_mean'] if kp['recall_mean'] is not None else float('nan'):.3f}, "
          f"{card['generation']['episodes_per_s']:.2f} episodes/s")
    for seed, reason in s["failed"].items():
        print(f"  seed {seed}: {reason}")
    return 0 if s["succeeded"] == card["count"] else 1
