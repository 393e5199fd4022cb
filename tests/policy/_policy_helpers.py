"""Helpers of the policy tests (imported by conftest and the test modules)."""

import os
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import torch

from policy.configs import get_config
from policy.data import EpisodeDataset, collate, fit_arrays
from policy.model import RoTriDiffNet
from policy.normalizer import Normalizer

torch.set_num_threads(2)

# a small variant of tiny for the fast tests (same code paths, fewer points and channels)
SMALL = {"n_points": 256, "sa1_points": 64, "sa2_points": 32, "d_model": 48, "n_heads": 2, "pf_context_points": 16}


def expert_demo(directory, task: str, seed: int):
    """A real scripted-expert demonstration (cameras, F0 of every primary body) written to
    ``directory``; returns its file (asserting the expert succeeded)."""
    from rotri_exec.tasks.dataset import episode

    directory.mkdir(parents=True, exist_ok=True)
    s = episode(task, seed, str(directory))
    assert s.success and s.path, (task, seed, s.status)
    return Path(s.path)


def small_config(ablation: str = "full", **kw):
    return get_config("tiny", ablation, **{**SMALL, **kw})




def fitted_net(cfg, episodes, seed: int = 0) -> RoTriDiffNet:
    torch.manual_seed(seed)
    net = RoTriDiffNet(cfg)
    net.normalizer.load_state_dict(Normalizer.fit(*fit_arrays(episodes, cfg)).state_dict())
    return net


def make_batch(cfg, episodes, idx=(0, 17, 33, 58)) -> dict:
    ds = EpisodeDataset(episodes, cfg)
    return collate([ds[i] for i in idx])


def assert_same_network(net, net2, batch, steps: int) -> None:
    """Two networks (e.g. before / after a checkpoint round trip) agree bit for bit: state dicts,
    the training losses under one noise draw, and sampled outputs from one injected noise."""
    from policy.losses import draw_noise
    from policy.sampling import noise_shape, sample

    for (k, v), (k2, v2) in zip(net.state_dict().items(), net2.state_dict().items()):
        assert k == k2 and torch.equal(v, v2), k
    B = batch["tcp"].shape[0]
    noise = draw_noise(net, B, torch.Generator().manual_seed(3))
    with torch.no_grad():
        assert torch.equal(net(batch, noise)["loss"], net2(batch, noise)["loss"])
    x = torch.randn(noise_shape(net, B), generator=torch.Generator().manual_seed(4))
    o1, o2 = sample(net, batch, noise=x, steps=steps), sample(net2, batch, noise=x, steps=steps)
    assert o1.keys() == o2.keys() and all(torch.equal(o1[k], o2[k]) for k in o1)
