"""``rotri-exec train``: train RoTri-Diff on a directory of ``rotri-episode/1`` files."""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math

from policy.configs import ABLATIONS, BASES, TRAIN_BASES, get_config
from rotri_exec.exceptions import ConfigError

log = logging.getLogger(__name__)


def add_parser(subparsers) -> argparse.ArgumentParser:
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
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", dest="overrides",
                   help="override a PolicyConfig field after the config and ablation (repeatable; the value "
                        "is JSON, else a string), e.g. --set w_time=1.0")
    p.add_argument("--init-from", default=None, metavar="CKPT",
                   help="a new run starts from this checkpoint's weights and normaliser (a run: its best/); "
                        "its network must equal this one but for the loss weights (--set w_k=...) and arm_anchors")
    p.add_argument("--no-resume", action="store_true", help="start over even if RUN/last exists")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def run(args) -> int:
    import torch  # CLI start-up: torch and the trainer load when the command runs

    from policy.train import TrainStatus, train  # CLI start-up

    torch.set_num_threads(args.threads)
    cfg = get_config(args.config, args.ablation)
    if args.overrides:
        try:
            cfg = cfg.replace(**parse_overrides(cfg, args.overrides))
        except (TypeError, ValueError) as exc:  # a value the config's own validation cannot judge
            raise ConfigError(f"`--set`: {exc}") from None
    over = {k: v for k, v in (("max_steps", args.steps), ("batch_size", args.batch_size), ("lr", args.lr),
                              ("val_every", args.val_every), ("seed", args.seed), ("num_workers", args.workers),
                              ("sample_steps", args.sample_steps), ("decision_window", args.decision_window),
                              ("init_from", args.init_from))
            if v is not None}
    tcfg = TRAIN_BASES[args.config].replace(**over)
    res = train(args.data, args.out, cfg, tcfg, resume=not args.no_resume, progress=not args.no_progress)
    print(json.dumps({"status": res.status.value, "steps": res.steps, "best_val": res.best_val,
                      "out": str(res.out), "samples_per_s": round(res.samples_per_s, 2)}))
    return 0 if res.status is not TrainStatus.DIVERGED else 1


def parse_overrides(cfg, items: list[str]) -> dict:
    """``["w_time=1.0", "scheduler=ddim"]`` -> {field: value} for the fields of ``cfg`` (a dataclass).

    Values are JSON (numbers, booleans, lists -> tuples where the field holds a tuple), else the
    string itself. Raises ConfigError naming the unknown field or the malformed item."""
    fields = {f.name: f for f in dataclasses.fields(cfg)}
    out = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"`--set` takes FIELD=VALUE. Got {item!r}")
        if key not in fields:
            raise ConfigError(f"`--set {key}`: no such config field; valid: {', '.join(sorted(fields))}")
        try:
            value = json.loads(raw)
        except ValueError:
            value = raw
        if isinstance(value, list):
            value = tuple(value)
        current = getattr(cfg, key)
        if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        optional = "None" in str(fields[key].type)
        if value is None and not optional:
            raise ConfigError(f"`--set {key}` cannot be null (it is a {type(current).__name__})")
        if value is not None and current is not None and type(value) is not type(current):
            raise ConfigError(f"`--set {key}` must be a {type(current).__name__} like {current!r}. Got {raw!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"`--set {key}` must be finite. Got {raw!r}")
        if isinstance(value, tuple) and isinstance(current, tuple):
            value = tuple(float(v) if isinstance(c, float) and isinstance(v, int) and not isinstance(v, bool) else v
                          for v, c in zip(value, current)) + value[len(current):]
        if isinstance(value, tuple) and isinstance(current, tuple) and (
                len(value) != len(current) or any(type(v) is not type(c) for v, c in zip(value, current))):
            raise ConfigError(f"`--set {key}` must be like {list(current)!r}. Got {raw!r}")
        out[key] = value
    return out
