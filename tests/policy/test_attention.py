"""Rotary 3D relative attention, AdaLN and the parallel attention block."""

import pytest
import torch

from policy.attention import (
    AdaLN,
    AttentionLayer,
    MultiHeadAttention,
    RotaryPositionEncoding3D,
    apply_rotary,
    rotate_pairs,
)


def test_rotary_frequencies_follow_3d_diffuser_actor():
    rope = RotaryPositionEncoding3D(24)  # 8 dims per axis -> 4 frequencies, each duplicated
    expected = torch.exp(-torch.log(torch.tensor(10000.0)) * torch.arange(0, 8, 2) / 8)
    assert torch.allclose(rope.inv_freq, expected)
    pos = torch.tensor([[[0.5, 0.0, 0.0]]])
    cos, sin = rope(pos)
    # x occupies the first third, pairwise duplicated; y and z are at angle 0
    assert torch.allclose(cos[0, 0, 0, :8], torch.cos(0.5 * expected).repeat_interleave(2))
    assert torch.allclose(cos[0, 0, 0, 8:], torch.ones(16)) and torch.allclose(sin[0, 0, 0, 8:], torch.zeros(16))


def test_rotary_logits_depend_only_on_relative_offset():
    torch.manual_seed(0)
    rope = RotaryPositionEncoding3D(24)
    q, k = torch.randn(1, 1, 5, 24), torch.randn(1, 1, 7, 24)
    pq, pk = torch.rand(1, 5, 3) * 2 - 1, torch.rand(1, 7, 3) * 2 - 1
    logits = apply_rotary(q, *rope(pq)) @ apply_rotary(k, *rope(pk)).transpose(-1, -2)
    shift = torch.tensor([0.7, -1.3, 2.1])
    logits2 = apply_rotary(q, *rope(pq + shift)) @ apply_rotary(k, *rope(pk + shift)).transpose(-1, -2)
    assert torch.allclose(logits, logits2, atol=1e-5)
    # and they do depend on the offset: move one key
    pk3 = pk.clone()
    pk3[0, 0] += 0.5
    logits3 = apply_rotary(q, *rope(pq)) @ apply_rotary(k, *rope(pk3)).transpose(-1, -2)
    assert (logits3[..., 0] - logits[..., 0]).abs().max() > 1e-2


def test_attention_output_invariant_to_translating_all_positions():
    torch.manual_seed(1)
    attn = MultiHeadAttention(48, 2, rotary=True).eval()
    x, ctx = torch.randn(2, 6, 48), torch.randn(2, 9, 48)
    px, pc = torch.rand(2, 6, 3) * 2 - 1, torch.rand(2, 9, 3) * 2 - 1
    shift = torch.tensor([0.31, -0.77, 0.52])
    out = attn(x, ctx, px, pc)
    out2 = attn(x, ctx, px + shift, pc + shift)
    assert torch.allclose(out, out2, atol=1e-5)
    assert (attn(x, ctx, px, pc + shift) - out).abs().max() > 1e-3  # moving only the keys changes it


def test_full_layer_invariant_to_translation_with_context_and_language():
    torch.manual_seed(2)
    layer = AttentionLayer(48, 2).eval()
    for p in layer.parameters():  # leave the zero-initialised FiLM non-trivial
        torch.nn.init.normal_(p, std=0.2)
    x, ctx, lang, cond = torch.randn(1, 8, 48), torch.randn(1, 20, 48), torch.randn(1, 5, 48), torch.randn(1, 48)
    px, pc = torch.rand(1, 8, 3), torch.rand(1, 20, 3)
    shift = torch.tensor([-0.4, 0.25, 0.9])
    out = layer(x, cond, px, ctx=ctx, ctx_pos=pc, plain=lang)
    out2 = layer(x, cond, px + shift, ctx=ctx, ctx_pos=pc + shift, plain=lang)
    assert torch.allclose(out, out2, atol=1e-5)


def test_adaln_starts_as_plain_layernorm():
    ada = AdaLN(24)
    x, cond = torch.randn(3, 4, 24), torch.randn(3, 24)
    assert torch.equal(ada(x, cond), torch.nn.functional.layer_norm(x, (24,)))


def test_attention_mask_blocks_keys():
    torch.manual_seed(3)
    attn = MultiHeadAttention(24, 1, rotary=False)
    x, ctx = torch.randn(1, 2, 24), torch.randn(1, 4, 24)
    mask = torch.tensor([[[True, True, False, False]]])
    ctx2 = ctx.clone()
    ctx2[:, 2:] = torch.randn(1, 2, 24)  # masked keys change: output must not
    assert torch.allclose(attn(x, ctx, mask=mask), attn(x, ctx2, mask=mask), atol=1e-6)


def test_precomputed_static_context_equals_direct_context():
    torch.manual_seed(4)
    layer = AttentionLayer(48, 2).eval()
    x, ctx, lang, cond = torch.randn(2, 6, 48), torch.randn(2, 10, 48), torch.randn(2, 3, 48), torch.randn(2, 48)
    px, pc = torch.rand(2, 6, 3), torch.rand(2, 10, 3)
    direct = layer(x, cond, px, ctx=ctx, ctx_pos=pc, plain=lang)
    cached = layer(x, cond, px, static=layer.static(ctx, pc, lang))
    assert torch.allclose(direct, cached, atol=1e-6)


def test_rotary_frequency_range_is_geometric_and_resolves_centimetres():
    rope = RotaryPositionEncoding3D(24, (1.0, 100.0))
    assert torch.allclose(rope.inv_freq, torch.tensor([100.0, 100 ** (2 / 3), 100 ** (1 / 3), 1.0]), rtol=1e-5)
    # two tokens 0.03 normalised units apart (~1 cm): the finest frequency turns by 3 rad
    cos, _ = rope(torch.tensor([[[0.0, 0, 0], [0.03, 0, 0]]]))
    assert float(cos[0, 0, 1, 0]) < 0.0 < float(cos[0, 0, 0, 0])
    with pytest.raises(ValueError, match="freq_range"):
        RotaryPositionEncoding3D(24, (2.0, 1.0))


@pytest.mark.parametrize("freq_range", [None, (1.0, 100.0)])
def test_rotary_values_stay_translation_invariant_and_see_offsets(freq_range):
    torch.manual_seed(5)
    attn = MultiHeadAttention(48, 2, rotary=True, freq_range=freq_range, rotary_values=True).eval()
    x, ctx = torch.randn(2, 6, 48), torch.randn(2, 9, 48)
    px, pc = torch.rand(2, 6, 3) * 2 - 1, torch.rand(2, 9, 3) * 2 - 1
    shift = torch.tensor([0.31, -0.77, 0.52])
    out = attn(x, ctx, px, pc)
    assert torch.allclose(out, attn(x, ctx, px + shift, pc + shift), atol=1e-4)
    # one key, so the attention weight is 1 whatever the logits: only rotary values can make the
    # output depend on where that key is
    one = attn(x, ctx[:, :1], px, pc[:, :1])
    moved = attn(x, ctx[:, :1], px, pc[:, :1] + torch.tensor([0.05, 0.0, 0.0]))
    assert (one - moved).abs().max() > 1e-3
    plain = MultiHeadAttention(48, 2, rotary=True, freq_range=freq_range).eval()
    plain.load_state_dict(attn.state_dict())
    assert torch.allclose(plain(x, ctx[:, :1], px, pc[:, :1]),
                          plain(x, ctx[:, :1], px, pc[:, :1] + torch.tensor([0.05, 0.0, 0.0])), atol=1e-6)


def test_apply_rotary_is_the_pairwise_rotation():
    """apply_rotary's swap-and-signed-sine form against the reference x cos + rotate_pairs(x) sin,
    and (cos, -ssin) undoes it."""
    torch.manual_seed(5)
    rope = RotaryPositionEncoding3D(24, (1.0, 100.0))
    x, pos = torch.randn(2, 3, 7, 24), torch.rand(2, 7, 3) * 2 - 1
    cos, ssin = rope(pos)
    ang = (pos[..., None] * rope.inv_freq).repeat_interleave(2, -1).flatten(-2)[:, None]
    ref = x * ang.cos() + rotate_pairs(x) * ang.sin()
    assert torch.allclose(apply_rotary(x, cos, ssin), ref, atol=1e-6)
    assert torch.allclose(apply_rotary(apply_rotary(x, cos, ssin), cos, -ssin), x, atol=1e-5)
    assert (ref - x).abs().max() > 0.1


@pytest.mark.parametrize("rotary_values", [False, True])
def test_fused_projections_match_the_separate_ones_and_follow_weight_updates(rotary_values):
    """Without autograd a block projects q / k / v / parallel q with one cached matmul: the same
    output as the autograd path (separate weights concatenated afresh), also after an in-place
    weight update (the cache must notice) and after load_state_dict."""
    torch.manual_seed(6)
    layer = AttentionLayer(48, 2, freq_range=(1.0, 100.0), rotary_values=rotary_values)
    for p in layer.parameters():
        torch.nn.init.normal_(p, std=0.2)
    x, ctx, lang, cond = torch.randn(2, 8, 48), torch.randn(2, 12, 48), torch.randn(2, 5, 48), torch.randn(2, 48)
    px, pc = torch.rand(2, 8, 3), torch.rand(2, 12, 3)

    def run():
        return layer(x, cond, px, ctx=ctx, ctx_pos=pc, plain=lang)

    with torch.no_grad():
        fast = run()
    ref = run().detach()  # autograd path: nothing cached
    assert torch.allclose(fast, ref, atol=1e-5)
    with torch.no_grad():
        layer.attn.kv.weight.add_(0.3)  # in place: the cached concatenation is stale now
        layer.par.q.bias.mul_(-1.0)
        fast2 = run()
    ref2 = run().detach()
    assert (ref2 - ref).abs().max() > 1e-2
    assert torch.allclose(fast2, ref2, atol=1e-5)
    other = AttentionLayer(48, 2, freq_range=(1.0, 100.0), rotary_values=rotary_values)
    other.load_state_dict({k: v + 0.1 for k, v in layer.state_dict().items()})
    layer.load_state_dict(other.state_dict())
    with torch.no_grad():
        fast3 = run()
    assert torch.allclose(fast3, run().detach(), atol=1e-5) and (fast3 - fast2).abs().max() > 1e-2


def test_precomputed_modulations_equal_the_condition():
    """forward(mods=modulations(cond)) is forward(cond); a leading axis batches several conditions."""
    torch.manual_seed(7)
    layer = AttentionLayer(48, 2).eval()
    for p in layer.parameters():
        torch.nn.init.normal_(p, std=0.2)
    x, lang, px = torch.randn(2, 8, 48), torch.randn(2, 5, 48), torch.rand(2, 8, 3)
    conds = torch.randn(3, 2, 48)  # three conditions at once
    mods = layer.modulations(conds)
    with torch.no_grad():
        for i in range(3):
            a = layer(x, conds[i], px, plain=lang)
            b = layer(x, None, px, plain=lang, mods=tuple(m[i] for m in mods))
            assert torch.allclose(a, b, rtol=1e-5, atol=1e-5)
        assert (layer(x, conds[0], px, plain=lang) - layer(x, conds[1], px, plain=lang)).abs().max() > 1e-2
