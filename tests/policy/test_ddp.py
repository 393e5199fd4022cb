"""DDP with 2 gloo processes gives the gradients of one process on the same global batch."""

import pytest
import torch
import torch.multiprocessing as mp
from _policy_helpers import fitted_net, make_batch, small_config

from policy.checkpoint import save_checkpoint
from policy.distributed import free_port, gradient_worker
from policy.losses import draw_noise


# slow: two spawned processes, and the gloo rendezvous can stall on a loaded machine (it has a
# 120 s timeout), so it stays out of the default run. Run with -m slow.
@pytest.mark.slow
def test_two_gloo_processes_match_single_process_gradients(tmp_path, syn_episodes):
    cfg = small_config()
    net = fitted_net(cfg, syn_episodes)
    save_checkpoint(net, tmp_path / "ckpt")
    batch = make_batch(cfg, syn_episodes, idx=(0, 17, 33, 58))
    noise = draw_noise(net, 4, torch.Generator().manual_seed(5))
    torch.save({"batch": batch, "noise": noise}, tmp_path / "inputs.pt")
    mp.spawn(gradient_worker, args=(2, free_port(), str(tmp_path / "ckpt"), str(tmp_path / "inputs.pt"),
                                    str(tmp_path / "grads.pt")), nprocs=2, join=True)
    ddp_grads = torch.load(tmp_path / "grads.pt")
    net.train()
    net(batch, noise)["loss"].backward()
    single = {n: p.grad for n, p in net.named_parameters() if p.grad is not None}
    assert set(single) == set(ddp_grads) and len(single) > 50
    worst = max(float((single[n] - ddp_grads[n]).abs().max()) for n in single)
    assert worst < 1e-5, worst
    assert max(float(g.abs().max()) for g in single.values()) > 1e-3  # the gradients are not trivially zero
