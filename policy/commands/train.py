"""``rotri-exec train``: train RoTri-Diff on a directory of ``rotri-episode/1`` files."""

from __future__ import annotations

import argparse
import json
import logging

log = logging.getLogger(__name__)


def add_parser(subparsers) -> argparse.ArgumentParser:
    from policy.configs import ABLATIONS, BASES

    p = subparsers.add_parser(
        "train", help="train the RoTri-Diff policy on HDF5 episodes",
        description="Train RoTri-Diff (AdamW, cosine warm-up, EMA, best-validation checkpoint). Resumes RUN/last "
                    "when present. Multi-GPU / multi-process: torchrun --nproc_per_node N $(which rotri-exec) train ...",
        epilog="examples:\n  rotri-exec train --data data/lift_tray --config tiny --out runs/tiny\n  torchrun --nproc_per_node 2 $(which rotri-exec) train --data data/lift_tray --config paper --out runs/paper",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True, help="directory of rotri-episode/1 *.h5 files")
    p.add_argument("--config", default="tiny", choices=sorted(BASES), help="network size")
    p.add_argument("--ablation", default="full", choices=ABLATIONS, help="the paper's ablation variants")
    p.add_argument("--out", required=True, help="run directory (best/, last/, history.jsonl)")
    p.add_argument("--steps", type=int, default=None, help="training steps (default: the config's)")
    p.add_argument("--batch-size", type=int, default=None, help="global batch size")
    p.add_argument("--lr", type=float, default=None)
    p.add_argument("--val-every", type=int, default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--workers", type=int, default=None, help="DataLoader workers")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads per process")
    p.add_argument("--sample-steps", choices=("all", "decisions"), default=None,
                   help="train on every step (default) or only where the closed loop decides (step 0, keyposes)")
    p.add_argument("--decision-window", type=int, default=None,
                   help="with --sample-steps decisions: also the steps this close to a decision")
    p.add_argument("--no-resume", action="store_true", help="start over even if RUN/last exists")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def run(args) -> int:
    import torch

    from policy.configs import TRAIN_BASES, get_config
    from policy.train import TrainStatus, train

    torch.set_num_threads(args.threads)
    cfg = get_config(args.config, args.ablation)
    over = {k: v for k, v in (("max_steps", args.steps), ("batch_size", args.batch_size), ("lr", args.lr),
                              ("val_every", args.val_every), ("seed", args.seed), ("num_workers", args.workers),
                              ("sample_steps", args.sample_steps), ("decision_window", args.decision_window))
            if v is not None}
    tcfg = TRAIN_BASES[args.config].replace(**over)
    res = train(args.data, args.out, cfg, tcfg, resume=not args.no_resume, progress=not args.no_progress)
    print(json.dumps({"status": res.status.value, "steps": res.steps, "best_val": res.best_val,
                      "out": str(res.out), "samples_per_s": round(res.samples_per_s, 2)}))
    return 0 if res.status is not TrainStatus.DIVERGED else 1
