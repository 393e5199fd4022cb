"""Training works: the tiny config overfits 8 episodes (slow) and a small one 1 episode (fast).

Losses are measured before and after training with the same fixed diffusion noise and
timesteps on the training samples (``policy.train.evaluate``), with the EMA weights of the
best checkpoint; keyposes are sampled with DDIM 20 from that checkpoint.
"""

import pytest
import torch
from _policy_helpers import small_config
from torch.utils.data import DataLoader

from policy.configs import TrainConfig, tiny
from policy.data import EpisodeDataset, collate, read_episode_arrays
from policy.inference import RoTriDiffPolicy
from policy.sampling import sample
from policy.synthetic import write_synthetic
from policy.train import LOSS_KEYS, build, evaluate, train


def _losses(net, data_dir, cfg, tcfg):
    eps = [read_episode_arrays(p, cfg.n_q, tcfg.seed) for p in sorted(data_dir.glob("*.h5"))]
    loader = DataLoader(EpisodeDataset(eps, net.cfg, seed=tcfg.seed), 16, shuffle=False, collate_fn=collate)
    return evaluate(net, loader, 4, seed=99, device="cpu"), eps


def _overfit(tmp_path, cfg, n_episodes, T, tcfg):
    data = tmp_path / "data"
    write_synthetic(data, n=n_episodes, T=T, n_points=cfg.n_points)
    net0, *_ = build(data, cfg, tcfg)  # the same initial weights as train() builds
    before, _ = _losses(net0, data, cfg, tcfg)
    res = train(data, tmp_path / "run", cfg, tcfg, progress=False)
    pol = RoTriDiffPolicy.from_checkpoint(tmp_path / "run" / "best")
    after, eps = _losses(pol.net, data, cfg, tcfg)
    return before, after, pol, eps, res


def _keypose_error_m(pol, eps, n=16):
    ds = EpisodeDataset(eps, pol.cfg)
    b = collate([ds[i] for i in range(0, len(ds), max(1, len(ds) // n))])
    out = sample(pol.net, b, generator=torch.Generator().manual_seed(0), scheduler="ddim", steps=20)
    return (out["kp_pose"][..., :3] - b["kp_tcp"][..., :3]).norm(dim=-1)


def test_small_config_fits_one_episode(tmp_path):
    cfg = small_config()
    tcfg = TrainConfig(batch_size=8, max_steps=60, lr=1e-3, warmup_steps=5, val_fraction=0.0, val_every=60,
                       val_batches=2, log_every=10)
    before, after, _, _, res = _overfit(tmp_path, cfg, 1, 20, tcfg)
    assert res.steps == 60 and (tmp_path / "run" / "last" / "trainer.pt").is_file()
    # regressed heads fall fast; the epsilon losses (of the EMA weights, 60 steps) only start to
    for k in ("loss", "L_pf", "L_rotri", "L_time"):
        assert after[k] < before[k] / 3, (k, before[k], after[k])
    for k in ("L_c", "L_k"):
        assert after[k] < 0.9 * before[k], (k, before[k], after[k])


@pytest.mark.slow
def test_tiny_config_overfits_eight_episodes(tmp_path):
    """Acceptance: every loss falls >= 10x, keyposes within 1 cm."""
    tcfg = TrainConfig(batch_size=16, max_steps=1500, lr=1e-3, warmup_steps=20, val_fraction=0.0, val_every=250,
                       val_batches=4, log_every=50)
    before, after, pol, eps, _ = _overfit(tmp_path, tiny(), 8, 30, tcfg)
    for k in LOSS_KEYS:
        assert after[k] <= before[k] / 10, (k, before[k], after[k])
    err = _keypose_error_m(pol, eps)
    assert float(err.max()) < 0.01, float(err.max())
