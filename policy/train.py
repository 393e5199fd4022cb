"""Training of RoTri-Diff: AdamW, cosine schedule with warm-up, EMA, best-validation
checkpoint, resumable, progress bar, ``torchrun`` DDP (gloo on CPU, nccl on GPUs).

Layout of a run directory::

    RUN/best/    model.safetensors (EMA weights + normaliser), config.json, normalizer.json, meta.json
    RUN/last/    the same for the latest EMA weights, plus trainer.pt (raw weights, EMA,
                 optimiser, LR schedule, step, best validation loss, RNG state) to resume
    RUN/history.jsonl   one line of losses per log / validation step

Every rank seeds torch with ``seed`` before building the network (identical initial
weights; DDP also broadcasts rank 0's); the data order comes from a seeded
DistributedSampler, the diffusion noise from a generator seeded with (seed, rank).
"""

from __future__ import annotations

import enum
import json
import logging
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from diffusers.optimization import get_cosine_schedule_with_warmup
from diffusers.training_utils import EMAModel
from torch.utils.data import DataLoader, DistributedSampler, RandomSampler
from tqdm import tqdm

from policy.checkpoint import load_checkpoint, save_checkpoint, state_dict_of
from policy.configs import PolicyConfig, TrainConfig
from policy.data import (
    EpisodeDataset,
    collate,
    episode_paths,
    fit_arrays,
    read_episode_arrays,
    split_episodes,
)
from policy.evaluation.checkpoints import resolve_checkpoint
from policy.model import RoTriDiffNet
from policy.normalizer import Normalizer
from rotri_exec.exceptions import ConfigError, InvalidInput

log = logging.getLogger(__name__)

LOSS_KEYS = ("loss", "L_c", "L_k", "L_pf", "L_rotri", "L_time")


class TrainStatus(enum.Enum):
    COMPLETED = "completed"  # reached max_steps
    ALREADY_DONE = "already_done"  # resumed a run that had finished
    DIVERGED = "diverged"  # a non-finite loss stopped training


@dataclass
class TrainResult:
    status: TrainStatus
    steps: int
    best_val: float
    out: Path
    samples_per_s: float
    wall_s: float
    history: list[dict] = field(default_factory=list)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def _dist() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def init_distributed() -> tuple[int, int]:
    """Initialise torch.distributed from torchrun's environment (WORLD_SIZE > 1)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return _dist()


def to_device(batch: dict, device) -> dict:
    return {k: (v.to(device) if torch.is_tensor(v) else v) for k, v in batch.items()}


@torch.no_grad()
def evaluate(net: RoTriDiffNet, loader: DataLoader, n_batches: int, seed: int, device) -> dict[str, float]:
    """Mean losses over up to ``n_batches`` with fixed noise (comparable across validations)."""
    was = net.training
    net.eval()
    gen = torch.Generator().manual_seed(seed)
    sums, n = {k: 0.0 for k in LOSS_KEYS}, 0
    for i, batch in enumerate(loader):
        if i >= n_batches:
            break
        out = net(to_device(batch, device), generator=gen)
        for k in LOSS_KEYS:
            sums[k] += float(out[k])
        n += 1
    net.train(was)
    return {k: v / max(n, 1) for k, v in sums.items()}


def build(data: str | Path, cfg: PolicyConfig, tcfg: TrainConfig):
    """Episodes, split, fitted normaliser, network and datasets (deterministic in the seeds)."""
    paths = episode_paths(data)
    train_paths, val_paths = split_episodes(paths, tcfg.val_fraction, tcfg.seed)
    train_eps = [read_episode_arrays(p, cfg.n_q, tcfg.seed) for p in train_paths]
    val_eps = [read_episode_arrays(p, cfg.n_q, tcfg.seed) for p in val_paths]
    rates = {e.rate_hz for e in train_eps}
    if len(rates) > 1:
        raise InvalidInput("data", f"episodes have different rates {sorted(rates)} Hz")
    cfg = cfg.replace(rate_hz=float(rates.pop()))
    seed_everything(tcfg.seed)
    net = RoTriDiffNet(cfg)
    net.normalizer.load_state_dict(Normalizer.fit(*fit_arrays(train_eps, cfg)).state_dict())
    steps = {"steps": tcfg.sample_steps, "window": tcfg.decision_window}
    train_ds = EpisodeDataset(train_eps, cfg, seed=tcfg.seed, **steps)
    val_ds = EpisodeDataset(val_eps, cfg, seed=tcfg.seed + 1, **steps) if val_eps else None
    return net, train_ds, val_ds, [p.name for p in train_paths], [p.name for p in val_paths]


# PolicyConfig fields that only weigh the losses: a fine-tuned run may change them, not the network
LOSS_WEIGHTS = ("w_c", "w_k", "w_pf", "w_rotri", "w_time")
# fields a fine-tuned run may change: the loss weights and the action frames (no parameter depends on them)
INIT_FREE = LOSS_WEIGHTS + ("arm_anchors",)


def init_weights(net: RoTriDiffNet, source: str | Path) -> Path:
    """Load the weights and normaliser of checkpoint ``source`` (a checkpoint folder, or a run: its
    best/) into ``net``, whose config may differ from the checkpoint's only in ``INIT_FREE`` (the
    loss weights, and ``arm_anchors``: the same parameters in other action frames).

    Fine-tuning a trained network (the optimiser, schedule and EMA start afresh); the normaliser
    is the checkpoint's, not the one fitted on this run's data, because the weights were learned in
    its units. Raises ConfigError when the networks differ."""
    src = resolve_checkpoint(source)
    stored = load_checkpoint(src)
    was, now = stored.cfg.to_dict(), net.cfg.to_dict()
    diff = sorted(k for k in set(was) | set(now) if k not in INIT_FREE and was.get(k) != now.get(k))
    if diff:
        raise ConfigError(f"--init-from {source}: that checkpoint's network differs from this run's "
                          f"({', '.join(diff)}); only {', '.join(INIT_FREE)} may change")
    net.load_state_dict(stored.state_dict())
    log.info("initialised from %s (changed: %s)", src, {k: now[k] for k in INIT_FREE if was.get(k) != now[k]})
    return src


def train(data: str | Path, out: str | Path, cfg: PolicyConfig, tcfg: TrainConfig, resume: bool = True,
          progress: bool = True, device: str | None = None) -> TrainResult:
    """Train (or resume) a run; see the module docstring for what is written."""
    rank, world = init_distributed()
    dev = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
    if dev.type == "cuda" and world > 1:
        dev = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
    out = Path(out)
    if tcfg.batch_size % world:
        raise InvalidInput("batch_size", f"global batch {tcfg.batch_size} is not divisible by {world} ranks")
    net, train_ds, val_ds, train_names, val_names = build(data, cfg, tcfg)
    cfg = net.cfg
    trainer_file = out / "last" / "trainer.pt"
    resumed = resume and trainer_file.is_file()
    if not resumed and tcfg.init_from:
        init_weights(net, tcfg.init_from)
    elif resumed and tcfg.init_from:
        log.info("resuming %s: --init-from %s was used when the run started and is not applied again", out,
                 tcfg.init_from)
    if resumed:  # the normaliser comes with the weights
        stored = load_checkpoint(out / "last").train()
        was = stored.cfg.to_dict()
        diff = sorted(k for k, v in cfg.to_dict().items() if was.get(k) != v)
        if diff:  # e.g. another --ablation or --set on an existing run: it would be silently ignored
            raise ConfigError(f"{out} was trained with another network config ({', '.join(diff)} differ); "
                              f"use a new --out, or --no-resume to start over")
        net = stored
    net.to(dev).train()
    model = net
    if world > 1:
        model = torch.nn.parallel.DistributedDataParallel(net, device_ids=[dev.index] if dev.type == "cuda" else None)
    opt = torch.optim.AdamW([p for p in net.parameters() if p.requires_grad], lr=tcfg.lr, betas=tcfg.betas,
                            weight_decay=tcfg.weight_decay)
    sched = get_cosine_schedule_with_warmup(opt, tcfg.warmup_steps, tcfg.max_steps)
    ema = EMAModel(net.parameters(), decay=tcfg.ema_max_decay, use_ema_warmup=True, power=tcfg.ema_power)
    step, best_val = 0, float("inf")
    gen = torch.Generator().manual_seed(tcfg.seed * 1009 + rank)
    if resumed:
        st = torch.load(trainer_file, map_location="cpu", weights_only=False)
        net.load_state_dict(st["model"])
        opt.load_state_dict(st["optimizer"])
        sched.load_state_dict(st["scheduler"])
        ema.load_state_dict(st["ema"])
        step, best_val = int(st["step"]), float(st["best_val"])
        gen.set_state(st["generator"])
        log.info("resumed %s at step %d (best val %.4f)", out, step, best_val)
    if step >= tcfg.max_steps:
        return TrainResult(TrainStatus.ALREADY_DONE, step, best_val, out, 0.0, 0.0)
    per_rank = tcfg.batch_size // world
    sampler = (DistributedSampler(train_ds, world, rank, shuffle=True, seed=tcfg.seed, drop_last=True) if world > 1
               else RandomSampler(train_ds, generator=torch.Generator().manual_seed(tcfg.seed)))
    loader = DataLoader(train_ds, per_rank, sampler=sampler, collate_fn=collate, num_workers=tcfg.num_workers,
                        drop_last=len(train_ds) >= per_rank * world)
    val_loader = DataLoader(val_ds or train_ds, per_rank, shuffle=False, collate_fn=collate)
    if val_ds is None:
        log.warning("no validation episodes (%d in total): selecting the checkpoint on training samples",
                    len(train_names))
    # the body whose F0 the policy was trained on: the closed loop observes the same (policy.evaluation.policies)
    episodes = train_ds.episodes + (val_ds.episodes if val_ds is not None else [])
    objects = sorted({str(e.object) for e in episodes})
    if len(objects) > 1:
        log.warning("the episodes are of different objects %s: meta.json names none, and the closed loop "
                    "observes the task's first primary body", objects)
    arms = sorted({(e.arm_objects, e.arm_views) for e in episodes}, key=str)
    if cfg.arm_anchors and (len(arms) != 1 or arms[0][0] is None):
        raise InvalidInput("data", f"arm_anchors needs every training episode converted with the same "
                           f"--arm-objects / --arm-views; found {arms}")
    meta = {"train_episodes": train_names, "val_episodes": val_names, "train": tcfg.to_dict(), "world_size": world,
            "object": objects[0] if len(objects) == 1 and objects[0] != "None" else None,
            "arm_objects": list(arms[0][0]) if cfg.arm_anchors else None,
            "arm_views": list(arms[0][1]) if cfg.arm_anchors else None}
    history: list[dict] = []
    hist_file = out / "history.jsonl"
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    bar = tqdm(total=tcfg.max_steps, initial=step, disable=not progress or rank != 0, desc="train", unit="step")
    t0, seen, epoch, status = time.perf_counter(), 0, step, TrainStatus.COMPLETED
    while step < tcfg.max_steps and status is TrainStatus.COMPLETED:
        if isinstance(sampler, DistributedSampler):
            sampler.set_epoch(epoch)
        epoch += 1
        for batch in loader:
            losses = model(to_device(batch, dev), generator=gen)
            if not torch.isfinite(losses["loss"]):
                log.error("non-finite loss at step %d: %s", step, {k: float(v) for k, v in losses.items()})
                status = TrainStatus.DIVERGED
                break
            opt.zero_grad(set_to_none=True)
            losses["loss"].backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), tcfg.grad_clip)
            opt.step()
            sched.step()
            ema.step(net.parameters())
            step += 1
            seen += len(batch["instruction"]) * world
            vals = {k: float(losses[k].detach()) for k in LOSS_KEYS}
            if step % tcfg.log_every == 0 or step == tcfg.max_steps:
                bar.set_postfix({k: f"{v:.3g}" for k, v in vals.items()})
                history.append({"step": step, "lr": sched.get_last_lr()[0], **vals})
            bar.update(1)
            if step % tcfg.val_every == 0 or step == tcfg.max_steps:
                best_val = _validate_and_save(net, ema, opt, sched, gen, step, best_val, val_loader, tcfg, out,
                                              meta, history, rank, dev)
                if rank == 0:
                    with hist_file.open("a") as f:
                        for h in history:
                            f.write(json.dumps(h) + "\n")
                history = []
            if step >= tcfg.max_steps:
                break
    bar.close()
    wall = time.perf_counter() - t0
    if world > 1:
        dist.barrier()
    lines = [json.loads(x) for x in hist_file.read_text().splitlines()] if hist_file.is_file() else []
    return TrainResult(status, step, best_val, out, seen / max(wall, 1e-9), wall, lines)


def _validate_and_save(net, ema, opt, sched, gen, step, best_val, val_loader, tcfg, out, meta, history, rank, dev):
    """Validate the EMA weights (rank 0), save last (+ best when it improved), sync ranks."""
    ema.store(net.parameters())
    ema.copy_to(net.parameters())
    if rank == 0:
        val = evaluate(net, val_loader, tcfg.val_batches, tcfg.seed + 7, dev)
        history.append({"step": step, **{f"val_{k}": v for k, v in val.items()}})
        ema_state = state_dict_of(net)
        improved = val["loss"] < best_val
        best_val = min(best_val, val["loss"])
        m = {**meta, "step": step, "val": val, "best_val": best_val}
        save_checkpoint(net, out / "last", m, state=ema_state)
        if improved:
            save_checkpoint(net, out / "best", m, state=ema_state)
    ema.restore(net.parameters())
    if rank == 0:
        tmp = out / "last" / "trainer.pt.tmp"
        torch.save({"model": state_dict_of(net), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                    "ema": ema.state_dict(), "step": step, "best_val": best_val, "generator": gen.get_state()}, tmp)
        tmp.replace(out / "last" / "trainer.pt")
    if dist.is_initialized():
        t = torch.tensor([best_val], dtype=torch.float64)
        dist.broadcast(t, 0)
        best_val = float(t)
    return best_val
