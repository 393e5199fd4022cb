"""Output shapes for every config and ablation; determinism; exact save/load round trip."""

import json

import numpy as np
import pytest
import torch
from _policy_helpers import assert_same_network, fitted_net, make_batch, small_config

from policy.checkpoint import load_checkpoint, save_checkpoint
from policy.configs import ABLATIONS, get_config
from policy.inference import Observation, RoTriDiffPolicy
from policy.losses import compute_losses, draw_noise, targets
from policy.sampling import noise_shape, sample
from rotri_exec.exceptions import ConfigError, InvalidInput
from rotri_exec.types import Proposal, RobotStateIn


def _observation(b: dict, i: int = 0) -> Observation:
    return Observation.create(points=b["points"][i].numpy(), colors=b["colors"][i].numpy(),
                              instruction=b["instruction"][i], state=RobotStateIn.create(np.zeros(12), [1.0, 1.0]),
                              tcp=b["tcp"][i].numpy(), f0=b["f0"][i].numpy(), r0=b["r0"][i, :1].numpy(),
                              rotri=b["r_cur"][i].numpy(), object="box")


@pytest.mark.parametrize("ablation", ABLATIONS)
def test_losses_and_outputs_have_the_right_shapes(ablation, syn_episodes):
    cfg = small_config(ablation)
    net = fitted_net(cfg, syn_episodes)
    b = make_batch(cfg, syn_episodes)
    L = compute_losses(net, b, generator=torch.Generator().manual_seed(0))
    assert set(L) == {"loss", "L_c", "L_k", "L_pf", "L_rotri", "L_time"}
    assert all(torch.isfinite(v) and v.ndim == 0 for v in L.values())
    assert (float(L["L_k"].detach()) == 0.0) == (not cfg.keypose_module)
    assert (float(L["L_rotri"].detach()) == 0.0) == (cfg.rotri == "off")
    L["loss"].backward()
    assert all(p.grad is not None for p in net.parameters() if p.requires_grad)  # every parameter is used
    net.eval()
    out = sample(net, b, steps=2, generator=torch.Generator().manual_seed(0))
    B, c = 4, cfg
    assert out["dense_pose"].shape == (B, c.h_c, 2, 7) and out["dense_gripper"].shape == (B, c.h_c, 2)
    assert out["pointflow"].shape == (B, c.h_k, c.n_q, 3) and out["kp_offset"].shape == (B, c.h_k)
    assert ("kp_pose" in out) == c.keypose_module
    if c.keypose_module:
        assert out["kp_pose"].shape == (B, c.h_k, 2, 7) and out["kp_gripper"].shape == (B, c.h_k, 2)
    assert ("rotri" in out) == (c.rotri != "off")
    if c.rotri != "off":
        assert out["rotri"].shape == (B, c.n_rotri_tokens, 21)
    q = out["dense_pose"][..., 3:]
    assert torch.allclose(q.norm(dim=-1), torch.ones(()), atol=1e-5)
    assert torch.all((out["dense_gripper"] >= 0) & (out["dense_gripper"] <= 1))
    prop = RoTriDiffPolicy(net).propose(_observation(b), steps=2)
    assert isinstance(prop, Proposal) and prop.T == c.h_c
    assert (prop.rotri is None) == (c.rotri == "off")
    if prop.rotri is not None:
        assert prop.rotri.shape == (c.h_c, 21) and np.all(prop.rotri[:, [6, 13, 20]] >= 0)
    if prop.keyposes is not None:
        assert prop.pointflow.shape == (len(prop.keyposes.index), c.n_q, 3)


@pytest.mark.parametrize("base", ["tiny", "paper"])
def test_full_size_configs_build_and_sample(base, syn_episodes):
    cfg = get_config(base)
    net = fitted_net(cfg, syn_episodes).eval()
    b = make_batch(cfg, syn_episodes, idx=(3,))
    out = sample(net, b, scheduler="ddim", steps=1)
    assert out["dense_pose"].shape == (1, 50, 2, 7) and out["pointflow"].shape == (1, 4, 200, 3)
    assert out["rotri"].shape == (1, 50, 21)
    n_params = sum(p.numel() for p in net.parameters())
    assert (n_params > 5e6) == (base == "paper")


def test_config_validation_messages():
    with pytest.raises(ConfigError, match="`rotri_stride` must be a divisor of h_c=50. Got 7"):
        get_config("tiny").replace(rotri_stride=7)
    with pytest.raises(ConfigError, match="unknown ablation"):
        get_config("tiny", "nothing")
    with pytest.raises(ConfigError, match="divisible by 6"):
        get_config("tiny").replace(d_model=64, n_heads=4)


def test_injected_noise_gives_identical_proposals(syn_episodes):
    cfg = small_config()
    net = fitted_net(cfg, syn_episodes)
    pol = RoTriDiffPolicy(net)
    obs = _observation(make_batch(cfg, syn_episodes))
    noise = torch.randn(pol.noise_shape, generator=torch.Generator().manual_seed(1))
    for sched, steps in (("ddim", 3), ("ddpm", 4)):  # DDPM draws per-step noise from a seeded generator
        a = pol.predict(obs, noise=noise, scheduler=sched, steps=steps)
        b = pol.predict(obs, noise=noise.clone(), scheduler=sched, steps=steps)
        assert np.array_equal(a.dense_pose, b.dense_pose) and np.array_equal(a.kp_pose, b.kp_pose)
        assert np.array_equal(a.rotri, b.rotri) and np.array_equal(a.pointflow, b.pointflow)
    other = pol.predict(obs, noise=noise + 0.5, scheduler="ddim", steps=3)
    assert not np.allclose(other.dense_pose, pol.predict(obs, noise, "ddim", 3).dense_pose)
    with pytest.raises(InvalidInput, match="noise"):
        pol.predict(obs, noise=torch.zeros(3, 10))
    assert pol.noise_shape == noise_shape(net)[1:] == (2 * 4 + 2 * 50, 10)


def test_save_load_round_trip_is_bit_exact(tmp_path, syn_episodes):
    cfg = small_config()
    net = fitted_net(cfg, syn_episodes)
    b = make_batch(cfg, syn_episodes)
    with torch.no_grad():  # perturb every weight so zero-initialised layers matter too
        for p in net.parameters():
            p.add_(0.01 * torch.randn_like(p))
    save_checkpoint(net, tmp_path / "ckpt", meta={"note": "test"})
    net2 = load_checkpoint(tmp_path / "ckpt")
    net.eval()
    assert_same_network(net, net2, b, steps=3)
    norm = json.loads((tmp_path / "ckpt" / "normalizer.json").read_text())
    assert np.allclose(norm["pos_min"], net.normalizer.pos_min.numpy())


def test_corrupt_normaliser_fails_on_load(tmp_path, syn_episodes):
    from safetensors.torch import load_file, save_file

    net = fitted_net(small_config(), syn_episodes)
    d = save_checkpoint(net, tmp_path / "ckpt")
    sd = load_file(str(d / "model.safetensors"))
    sd["normalizer.rotri_std"][3] = float("inf")
    save_file(sd, str(d / "model.safetensors"))
    with pytest.raises(InvalidInput, match="rotri_std"):
        load_checkpoint(d)
    with pytest.raises(InvalidInput, match="not a RoTri-Diff checkpoint"):
        load_checkpoint(tmp_path)


def test_autoregressive_training_path_backpropagates_through_the_chain(syn_episodes):
    """rotri_teacher_forcing=False (the paper config): segment j starts from the model's own
    chain, so L_rotri reaches the RoTri head through every earlier segment."""
    cfg = small_config(rotri_teacher_forcing=False)
    net = fitted_net(cfg, syn_episodes).train()
    b = make_batch(cfg, syn_episodes)
    L = net(b, generator=torch.Generator().manual_seed(0))
    L["L_rotri"].backward()
    assert net.rotri_head[-1].weight.grad.abs().max() > 0
    assert net.r_state_mlp[0].weight.grad.abs().max() > 0  # through the predicted segment starts
    tf = fitted_net(small_config(), syn_episodes).train()
    assert torch.isfinite(tf(b)["L_rotri"])


def test_sampled_actions_stay_inside_the_workspace_box(syn_episodes):
    """The x0 estimate is clipped to the normalised range in every step, so even an untrained
    network cannot propose TCP targets outside the fitted workspace box (without clipping,
    samples land metres away: 1 / sqrt(alpha_bar_T) amplifies epsilon errors)."""
    cfg = small_config()
    net = fitted_net(cfg, syn_episodes).eval()
    b = make_batch(cfg, syn_episodes)
    lo, hi = net.normalizer.pos_min, net.normalizer.pos_max
    for sched, steps in (("ddim", 5), ("ddpm", 10)):
        out = sample(net, b, scheduler=sched, steps=steps, generator=torch.Generator().manual_seed(0))
        for k in ("dense_pose", "kp_pose"):
            xyz = out[k][..., :3]
            assert torch.all(xyz >= lo - 1e-5) and torch.all(xyz <= hi + 1e-5), (sched, k)


@pytest.mark.parametrize("object_centric", [True, False])
def test_object_centric_frame_makes_the_network_translation_equivariant(syn_episodes, object_centric):
    """Moving the whole sample (points, F0, TCPs and every target) by v leaves each loss term
    unchanged and moves the pointflow by v -- in the object-centric frame only (the workspace
    frame feeds absolute coordinates to its MLPs). RoTri is relative and does not move."""
    cfg = small_config(object_centric=object_centric)
    net = fitted_net(cfg, syn_episodes).eval()
    for m in net.modules():  # make the zero-initialised FiLM non-trivial
        if isinstance(m, torch.nn.Linear) and not m.weight.any():
            torch.nn.init.normal_(m.weight, std=0.05)
    b = make_batch(cfg, syn_episodes)
    v = torch.tensor([0.012, -0.008, 0.005])
    moved = dict(b)
    for k in ("points", "f0", "pointflow"):
        moved[k] = b[k] + v
    for k in ("tcp", "dense_tcp", "kp_tcp"):
        moved[k] = b[k].clone()
        moved[k][..., :3] += v
    noise = draw_noise(net, b["tcp"].shape[0], torch.Generator().manual_seed(3))
    with torch.no_grad():
        l1, l2 = compute_losses(net, b, noise), compute_losses(net, moved, noise)
        pf1 = sample(net, b, steps=2, generator=torch.Generator().manual_seed(0))["pointflow"]
        pf2 = sample(net, moved, steps=2, generator=torch.Generator().manual_seed(0))["pointflow"]
    gap = max(abs(float(l1[k] - l2[k])) for k in ("L_c", "L_k", "L_pf", "L_rotri"))
    pf_err = float((pf2 - pf1 - v).abs().max())
    if object_centric:
        assert gap < 1e-5 and pf_err < 1e-5, (gap, pf_err)
    else:
        assert gap > 1e-4, gap


def test_sample_output_converts_to_the_epsilon_the_scheduler_inverts(syn_episodes):
    """denoiser_output='sample': the heads' x0 becomes epsilon by the forward-process identity,
    and the schedulers' x0 formula (x - sqrt(1-abar) eps) / sqrt(abar) gives that x0 back."""
    net = fitted_net(small_config(), syn_episodes)
    x0 = torch.randn(3, 8, 10)
    eps = torch.randn(3, 8, 10)
    t = torch.tensor([0, 400, 999])
    x = net.diffusion.add_noise(x0, eps, t)
    back = net.diffusion.eps_from_sample(x, x0, t)
    assert torch.allclose(back, eps, atol=2e-3)  # 1/sqrt(1-abar_0) ~ 34 amplifies float rounding
    from policy.diffusion import POS_DIMS

    ab = net.diffusion.train_pos.alphas_cumprod[t].reshape(-1, 1, 1)
    rec = (x[..., POS_DIMS] - (1 - ab).sqrt() * back[..., POS_DIMS]) / ab.sqrt()
    assert torch.allclose(rec, x0[..., POS_DIMS], atol=1e-4)


@pytest.mark.parametrize("loss_target", ["epsilon", "sample"])
def test_loss_targets_are_the_noise_or_the_clean_tokens(syn_episodes, loss_target):
    """L_k / L_c against a hand computation from the heads' raw output."""
    cfg = small_config(loss_target=loss_target)
    net = fitted_net(cfg, syn_episodes).eval()
    b = make_batch(cfg, syn_episodes)
    noise = draw_noise(net, 4, torch.Generator().manual_seed(1))
    with torch.no_grad():
        L = compute_losses(net, b, noise)
        cache = net.encode(b)
        kp0, d0 = targets(net, b, cache.anchor)
        t = noise["timesteps"]
        g = net.guide(cache, net.condition(cache, None), b["kp_offset"], net.normalizer.drotri(b["drotri"]))
        xk = net.diffusion.add_noise(kp0, noise["noise_kp"], t)
        raw_k, _ = net.denoise_raw(cache, g, xk, net.diffusion.add_noise(d0, noise["noise_dense"], t),
                                net.condition(cache, t))
    want = (raw_k - kp0).abs().mean() if loss_target == "sample" else \
        (net.diffusion.eps_from_sample(xk, raw_k, t) - noise["noise_kp"]).abs().mean()
    assert torch.allclose(L["L_k"], want, rtol=1e-4)


def test_state_tokens_let_the_denoiser_see_the_current_tcp(syn_episodes):
    """With FiLM and the proprioception MLP cut off, moving one TCP still changes the keypose
    estimate: the denoisers attend to the per-arm state tokens placed at the TCPs."""
    cfg = small_config()
    net = fitted_net(cfg, syn_episodes).eval()
    with torch.no_grad():
        for p in net.proprio_mlp.parameters():
            p.zero_()
    b = make_batch(cfg, syn_episodes)
    moved = dict(b)
    moved["tcp"] = b["tcp"].clone()
    moved["tcp"][:, 0, 2] += 0.05
    noise = draw_noise(net, 4, torch.Generator().manual_seed(2))
    with torch.no_grad():
        a, c = compute_losses(net, b, noise), compute_losses(net, moved, noise)
    assert abs(float(a["L_k"] - c["L_k"])) > 1e-5


@pytest.mark.parametrize("ablation", ["full", "continuous_only"])
def test_sampler_fast_path_equals_the_plain_reverse_loop(ablation, syn_episodes):
    """sample() precomputes every step's FiLM, projects each block with one matmul and steps
    keyposes and dense actions in one scheduler call; a plain loop (condition per step,
    net.denoise, one scheduler call per token kind) gives the same DDIM proposal."""
    cfg = small_config(ablation)
    net = fitted_net(cfg, syn_episodes).eval()
    b = make_batch(cfg, syn_episodes)
    obs = {k: v for k, v in b.items() if not k.startswith("sa")}
    noise = torch.randn(noise_shape(net, 4), generator=torch.Generator().manual_seed(3))
    fast = sample(net, obs, noise=noise, scheduler="ddim", steps=6)
    with torch.no_grad():
        cache = net.encode(obs)
        kp_offset = net.kp_offsets_from_timing(cache)
        g = net.guide(cache, net.condition(cache, None), kp_offset)
        sampler = net.diffusion.sampler("ddim", 6)
        n_kp = 2 * cfg.h_k if cfg.keypose_module else 0
        x_kp, x_d = (noise[:, :n_kp], noise[:, n_kp:]) if n_kp else (None, noise)
        for t in sampler.timesteps:
            tb = torch.full((4,), int(t))
            e_kp, e_d = net.denoise(cache, g, x_kp, x_d, net.condition(cache, tb), tb)
            if n_kp:
                x_kp = sampler.step(e_kp, int(t), x_kp, None)
            x_d = sampler.step(e_d, int(t), x_d, None)
    from policy.sampling import decode_tokens

    pose, grip = decode_tokens(net, x_d, cache.anchor)
    assert torch.allclose(fast["dense_pose"], pose, atol=1e-5) and torch.allclose(fast["dense_gripper"], grip, atol=1e-5)
    if n_kp:
        assert torch.allclose(fast["kp_pose"], decode_tokens(net, x_kp, cache.anchor)[0], atol=1e-5)
    assert net.diffusion.sampler("ddim", 6) is sampler  # built once per (kind, steps)


def test_object_summary_reads_f0_order_free_and_old_configs_load_without_it(syn_episodes):
    cfg = small_config()
    assert cfg.object_summary  # the tiny preset has it
    net = fitted_net(cfg, syn_episodes).eval()
    b = make_batch(cfg, syn_episodes)
    with torch.no_grad():
        base = net.encode(b).proprio
        perm = dict(b, f0=b["f0"][:, torch.randperm(b["f0"].shape[1], generator=torch.Generator().manual_seed(0))])
        assert torch.allclose(net.encode(perm).proprio, base, atol=1e-6)  # max-pooled: point order is irrelevant
        c = 0.5 * (b["f0"].amax(1, keepdim=True) + b["f0"].amin(1, keepdim=True))  # the anchor stays put
        longer = dict(b, f0=c + (b["f0"] - c) * torch.tensor([1.0, 1.2, 1.0]))  # the object 20 % longer along y
        assert (net.encode(longer).proprio - base).abs().amax() > 1e-3  # its extent reaches the FiLM condition
        off = cfg.replace(object_summary=False)
        net_off = fitted_net(off, syn_episodes).eval()
        assert torch.allclose(net_off.encode(longer).proprio, net_off.encode(b).proprio, atol=1e-6)  # attention only
    # a checkpoint config without the field loads with it off (a network without the summary)
    d = cfg.to_dict()
    del d["object_summary"]
    assert not type(cfg).from_dict(d).object_summary
    assert not any(k.startswith("f0_summary") for k in net_off.state_dict())
