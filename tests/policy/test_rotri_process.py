"""The autoregressive RoTri process: segmentation, accumulation, AR conditioning."""

import numpy as np
import pytest
import torch
from _policy_helpers import fitted_net, make_batch, small_config

from policy.model import accumulate_rotri, segment_ids


def test_accumulation_matches_reference_loop(rng):
    r_cur = torch.as_tensor(rng.normal(size=(3, 21)))
    d = torch.as_tensor(rng.normal(size=(3, 50, 21)))
    got = accumulate_rotri(r_cur, d)
    for b in range(3):
        r = r_cur[b].clone()
        for n in range(50):
            r = r + d[b, n]  # R_t = R_{t-1} + Delta R_t
            assert torch.allclose(got[b, n], r, atol=1e-12)


@pytest.mark.parametrize("stride", [1, 5, 10])
def test_segment_ids_match_reference(stride):
    n_r = 50 // stride
    offsets = torch.tensor([[3, 17, 40, 90], [1, 1, 2, 60], [55, 70, 80, 90], [10, 20, 30, 40]])
    seg, kp_index = segment_ids(offsets, stride, n_r)
    for b in range(len(offsets)):
        for j in range(4):  # the RoTri at keypose j: last timeline token at or before its step
            steps = [stride * (n + 1) for n in range(n_r) if stride * (n + 1) <= offsets[b, j]]
            assert kp_index[b, j] == (len(steps) - 1 if steps else -1)
        for n in range(n_r):  # a token belongs to the first keypose whose RoTri comes at or after it
            expected = sum(1 for j in range(4) if kp_index[b, j] < n)
            assert seg[b, n] == expected
    assert torch.all(seg[:, 1:] >= seg[:, :-1])


def test_ar_inference_conditions_each_segment_on_previous_final_rotri(syn_episodes):
    """Teacher forcing with the model's own AR deltas as 'ground truth' must reproduce them:
    both paths then condition every segment on the same starts (the AR chain's final RoTri
    of the previous segment, R_cur for the first)."""
    cfg = small_config()
    net = fitted_net(cfg, syn_episodes).eval()
    b = make_batch(cfg, syn_episodes)
    starts_seen = []
    hook = net.r_state_mlp.register_forward_hook(lambda m, i, o: starts_seen.append(i[0].detach().clone()))
    with torch.no_grad():
        cache = net.encode(b)
        cond = net.condition(cache, None)
        g = net.guide(cache, cond, b["kp_offset"])
        n_ar_calls = len(starts_seen)
        net.train()  # teacher forcing is a training-time path
        net.cfg.__dict__["rotri_teacher_forcing"] = True  # frozen dataclass: flip for this test only
        try:
            g_tf = net.guide(cache, cond, b["kp_offset"], gt_drotri=g.drotri)
        finally:
            net.cfg.__dict__["rotri_teacher_forcing"] = False
    hook.remove()
    assert torch.allclose(g_tf.drotri, g.drotri, atol=1e-5)
    assert torch.allclose(g.rotri, accumulate_rotri(b["r_cur"], net.normalizer.undrotri(g.drotri)), atol=1e-6)
    # reference loop over segments: segment j starts from R after the previous segments
    seg, _ = segment_ids(b["kp_offset"], cfg.rotri_stride, cfg.n_rotri_tokens)
    ar_starts = [s for s in starts_seen[:n_ar_calls - 2]]  # the last two calls embed the outputs
    used = [j for j in range(cfg.h_k + 1) if bool((seg == j).any())]
    assert len(ar_starts) == len(used)
    metric = net.normalizer.undrotri(g.drotri)
    for j, s in zip(used, ar_starts):
        start_norm = s[:, 0]  # every token of call j carries the same start
        for bi in range(len(seg)):
            r = b["r_cur"][bi].clone()
            for n in range(cfg.n_rotri_tokens):
                if seg[bi, n] < j:
                    r = r + metric[bi, n]
            assert torch.allclose(net.normalizer.unrotri(start_norm[bi]), r, atol=1e-4)


def test_keypose_rotri_token_is_rotri_at_keypose_step(syn_episodes):
    cfg = small_config()
    net = fitted_net(cfg, syn_episodes).eval()
    b = make_batch(cfg, syn_episodes)
    with torch.no_grad():
        cache = net.encode(b)
        g = net.guide(cache, net.condition(cache, None), b["kp_offset"])
    _, kp_index = segment_ids(b["kp_offset"], 1, cfg.n_rotri_tokens)
    for bi in range(len(kp_index)):
        for j in range(cfg.h_k):
            i = int(kp_index[bi, j])
            r = b["r_cur"][bi] if i < 0 else g.rotri[bi, i]
            expect = net.r_state_mlp(net.normalizer.rotri(r)) + net.kp_emb[j]
            assert torch.allclose(g.kp_rotri_tokens[bi, j], expect, atol=1e-5)


def test_dataset_deltas_sum_to_rotri_change(syn_episodes):
    cfg = small_config(ablation="sparse5")
    b = make_batch(cfg, syn_episodes)
    acc = accumulate_rotri(b["r_cur"].double(), b["drotri"].double())
    assert np.allclose(acc.numpy(), b["rotri"].double().numpy(), atol=1e-5)
