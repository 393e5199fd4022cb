"""Helpers for DDP: a free local port and a gradient worker (the DDP equivalence check).

:func:`gradient_worker` is what ``torch.multiprocessing.spawn`` runs in each process of the
check: it joins a gloo group on 127.0.0.1, loads the same checkpoint, computes the loss of
its shard of a global batch (with the given diffusion noise) through
``DistributedDataParallel`` and rank 0 saves the all-reduced gradients.
"""

from __future__ import annotations

import datetime
import socket

import torch
import torch.distributed as dist

from policy.checkpoint import load_checkpoint


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def shard(batch: dict, rank: int, world: int) -> dict:
    """The rank's contiguous slice of every batched field (lists included)."""
    B = len(batch["instruction"]) if "instruction" in batch else len(next(iter(batch.values())))
    n = B // world
    return {k: v[rank * n:(rank + 1) * n] for k, v in batch.items()}


def gradient_worker(rank: int, world: int, port: int, checkpoint: str, inputs: str, out: str) -> None:
    torch.set_num_threads(1)
    # a bounded rendezvous: a peer that never arrives is an error, not a hang
    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=world,
                            timeout=datetime.timedelta(seconds=120))
    try:
        net = load_checkpoint(checkpoint).train()
        model = torch.nn.parallel.DistributedDataParallel(net)
        data = torch.load(inputs, weights_only=False)
        loss = model(shard(data["batch"], rank, world), shard(data["noise"], rank, world))["loss"]
        loss.backward()
        if rank == 0:
            torch.save({n: p.grad.detach().clone() for n, p in net.named_parameters() if p.grad is not None}, out)
    finally:
        dist.destroy_process_group()
