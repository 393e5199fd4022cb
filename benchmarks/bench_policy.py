"""RoTri-Diff on this CPU: latency per proposal and training throughput.

Proposal latency for ``tiny`` and ``paper`` with DDIM 20 and DDPM 1000 steps. Baseline
(same run, same weights): the naive loop that re-encodes the observation (PointNet++,
language, F0, R0, pointflow, RoTri) in every denoising step, against ours, which encodes
once and runs only the action tokens per step. Training: samples/s of ``tiny`` (batch 16,
forward + backward + AdamW), baseline a plain 4-layer d=128 transformer over 512 tokens
(the reference figure of anchors.md). Goals for tiny: proposal <= 150 ms with DDIM 20;
training >= 50 samples/s. torch runs with 2 threads; the machine is shared by several
engineers, so the figures are noisy: compare only figures of the same run.

Usage: .venv/bin/python benchmarks/bench_policy.py [--quick] [--paper-ddpm-steps N]
  --quick: fewer repetitions; paper DDPM 1000 is extrapolated from --paper-ddpm-steps steps.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
sys.path.insert(0, str(Path(__file__).resolve().parent))
import torch
from _common import median_ms, row

from policy.configs import TrainConfig, get_config
from policy.data import EpisodeDataset, collate, fit_arrays, read_episode_arrays
from policy.model import RoTriDiffNet
from policy.normalizer import Normalizer
from policy.sampling import sample
from policy.synthetic import write_synthetic

torch.set_num_threads(2)


def on_threads(n, fn):
    """fn() with torch on ``n`` threads (the previous count restored after)."""
    prev = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        return fn()
    finally:
        torch.set_num_threads(prev)


def build(cfg, eps):
    torch.manual_seed(0)
    net = RoTriDiffNet(cfg)
    net.normalizer.load_state_dict(Normalizer.fit(*fit_arrays(eps, cfg)).state_dict())
    return net.eval()


@torch.no_grad()
def naive_sample(net, obs, steps):
    """Baseline: everything re-encoded in every denoising step."""
    c = net.cfg
    sampler = net.diffusion.sampler("ddim", steps)
    B = obs["points"].shape[0]
    x_kp = torch.randn(B, 2 * c.h_k, 10)
    x_d = torch.randn(B, 2 * c.h_c, 10)
    obs = {k: v for k, v in obs.items() if not k.startswith("sa")}  # no cached FPS either
    for t in sampler.timesteps:
        cache = net.encode(obs)
        tb = torch.full((B,), int(t))
        cond = net.condition(cache, tb)
        g = net.guide(cache, cond, net.kp_offsets_from_timing(cache))
        e_kp, e_d = net.denoise(cache, g, x_kp, x_d, cond, tb)
        x_kp, x_d = sampler.step(e_kp, int(t), x_kp, None), sampler.step(e_d, int(t), x_d, None)
    return x_d


def obs_of(ds, i=5):
    b = collate([ds[i]])
    return {k: v for k, v in b.items() if not k.startswith("sa")}  # a fresh observation: FPS included


def bench_latency(name, cfg, eps, runs, ddpm_steps, quick):
    net = build(cfg, eps)
    ds = EpisodeDataset(eps, cfg)
    obs = obs_of(ds)
    print(f"\n{name}: {sum(p.numel() for p in net.parameters()) / 1e6:.2f} M parameters, "
          f"guidance_per_step={cfg.guidance_per_step}")
    base, _ = median_ms(lambda: naive_sample(net, obs, 20), runs=max(1, runs // 3), warmup=1 if runs > 2 else 0)
    row(f"{name} DDIM 20, baseline (re-encode every step)", f"{base:.1f} ms")
    ours, p95 = median_ms(lambda: sample(net, obs, scheduler="ddim", steps=20), runs=runs, warmup=2 if runs > 2 else 1)
    goal = "  goal <= 150 ms" if name == "tiny" else ""
    row(f"{name} DDIM 20, ours (encode once)", f"{ours:.1f} ms", f"p95 {p95:.1f} ms, {base / ours:.1f}x{goal}")
    if name == "tiny":
        one, _ = on_threads(1, lambda: median_ms(lambda: sample(net, obs, scheduler="ddim", steps=20), runs=runs,
                                                 warmup=1))
        row(f"{name} DDIM 20, ours, 1 thread", f"{one:.1f} ms", "(the evaluation loop's --threads default)")
    if cfg.guidance_per_step:
        fast = net.cfg.replace(guidance_per_step=False)
        net2 = RoTriDiffNet(fast)
        net2.load_state_dict(net.state_dict())
        net2.eval()
        m, _ = median_ms(lambda: sample(net2, obs, scheduler="ddim", steps=20), runs=runs, warmup=0)
        row(f"{name} DDIM 20, guidance once per observation", f"{m:.1f} ms", "(the deviation option)")
    steps = 1000 if not quick else ddpm_steps
    t0 = time.perf_counter()
    sample(net, obs, scheduler="ddpm", steps=steps)
    ms = 1e3 * (time.perf_counter() - t0)
    if steps == 1000:
        row(f"{name} DDPM 1000", f"{ms:.0f} ms")
    else:
        enc = median_ms(lambda: sample(net, obs, scheduler="ddpm", steps=1), runs=1, warmup=0)[0]
        est = enc + (ms - enc) * 1000 / max(steps - 1, 1)
        row(f"{name} DDPM 1000 (extrapolated from {steps} steps)", f"{est:.0f} ms")


def bench_training(eps, steps):
    cfg = get_config("tiny")
    net = build(cfg, eps).train()
    ds = EpisodeDataset(eps, cfg)
    ds.precompute()
    tcfg = TrainConfig()
    opt = torch.optim.AdamW(net.parameters(), lr=tcfg.lr, betas=tcfg.betas, weight_decay=tcfg.weight_decay)
    loader = torch.utils.data.DataLoader(ds, 16, shuffle=True, collate_fn=collate, drop_last=True)
    it = iter(loader)
    gen = torch.Generator().manual_seed(0)

    def step():
        nonlocal it
        try:
            b = next(it)
        except StopIteration:
            it = iter(loader)
            b = next(it)
        opt.zero_grad()
        net(b, generator=gen)["loss"].backward()
        opt.step()

    ms, _ = median_ms(step, runs=steps, warmup=2)
    ms1, _ = on_threads(1, lambda: median_ms(step, runs=steps, warmup=1))  # the same steps on one thread
    # baseline: plain transformer over all tokens (anchors.md: ~14 samples/s here)
    enc = torch.nn.TransformerEncoder(torch.nn.TransformerEncoderLayer(128, 4, 256, 0.0, batch_first=True), 4)
    x = torch.randn(16, 512, 128)
    opt2 = torch.optim.AdamW(enc.parameters())

    def base_step():
        opt2.zero_grad()
        enc(x).square().mean().backward()
        opt2.step()

    bms, _ = median_ms(base_step, runs=max(3, steps // 2), warmup=1)
    print("\ntraining (tiny, batch 16, forward + backward + AdamW)")
    row("baseline: plain transformer, 512 tokens, d=128", f"{16e3 / bms:.1f} samples/s")
    row("tiny RoTri-Diff", f"{16e3 / ms:.1f} samples/s", "goal >= 50 samples/s")
    row("tiny RoTri-Diff, 1 thread", f"{16e3 / ms1:.1f} samples/s",
        "(two 1-thread runs side by side use both cores: see the training notes)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--paper-ddpm-steps", type=int, default=50)
    args = ap.parse_args()
    runs = 5 if args.quick else 15
    with tempfile.TemporaryDirectory() as d:
        write_synthetic(d, n=8, T=60, n_points=6000, seed=0)
        eps = [read_episode_arrays(p, 200) for p in sorted(Path(d).glob("*.h5"))]
        print(f"RoTri-Diff CPU benchmark (torch {torch.__version__}, {torch.get_num_threads()} threads; shared "
              f"machine: noisy, compare within this run)")
        bench_training(eps, 10 if args.quick else 30)
        bench_latency("tiny", get_config("tiny"), eps, runs, 1000, quick=False)
        bench_latency("paper", get_config("paper"), eps, 2 if args.quick else 5, args.paper_ddpm_steps, quick=True)


if __name__ == "__main__":
    main()
