"""CLIP text conditioning (CLIPTextEncoder) on a tiny randomly initialised CLIP text tower.

No pretrained CLIP can be downloaded here, so a directory with the layout of a released
checkpoint is built: ``vocab.json`` + ``merges.txt`` of a hand-made byte-level BPE (the
256-symbol byte alphabet with and without ``</w>``, a few merges, the two specials), turned
into ``tokenizer.json`` by ``CLIPTokenizer.save_pretrained``, and a 2-layer ``CLIPTextModel``
saved with ``save_pretrained``. Everything ``CLIPTextEncoder`` does with real weights
(tokenise, pad, truncate, run the tower under its attention mask, project) runs for real.
"""

import json

import pytest
import torch

transformers = pytest.importorskip("transformers")

from _policy_helpers import assert_same_network, fitted_net, make_batch, small_config
from tokenizers import pre_tokenizers

from policy.checkpoint import load_checkpoint, save_checkpoint
from policy.encoders.language import CLIPTextEncoder
from policy.sampling import sample
from rotri_exec.exceptions import ConfigError

MERGES = [("p", "i"), ("c", "k</w>"), ("pi", "ck</w>"), ("t", "h"), ("th", "e</w>"), ("u", "p</w>")]
BOS, EOS = "<|startoftext|>", "<|endoftext|>"
D_MODEL = 24
TEXTS = ["pick", "pick up the cube", "", "lift the box with both hands, then put it on the left of the red mug"]
N_TOKENS_16 = [3, 9, 2, 16]  # by hand: <bos> pick</w> <eos>; <bos> pick up the c u b e</w> <eos>; ...; truncated


def _write_clip(d, attention_dropout=0.0, max_position_embeddings=32):
    """A CLIP text checkpoint directory: hand-made BPE tokenizer + random 2-layer text tower."""
    d.mkdir(parents=True)
    alphabet = sorted(pre_tokenizers.ByteLevel.alphabet())  # GPT-2 bytes_to_unicode: 256 symbols
    vocab = {s: i for i, s in enumerate(alphabet + [s + "</w>" for s in alphabet])}
    for a, b in MERGES:
        vocab.setdefault(a + b, len(vocab))
    vocab[BOS], vocab[EOS] = len(vocab), len(vocab) + 1
    (d / "vocab.json").write_text(json.dumps(vocab))
    (d / "merges.txt").write_text("#version: 0.2\n" + "".join(f"{a} {b}\n" for a, b in MERGES))
    # transformers 5.x: CLIPTokenizer(vocab_file=..., merges_file=...) silently ignores the files and
    # builds a 3-token vocabulary; from_pretrained reads them (and save_pretrained adds tokenizer.json)
    tok = transformers.CLIPTokenizer.from_pretrained(str(d), local_files_only=True)
    assert len(tok) == len(vocab)
    ids = tok("Pick up the cube").input_ids  # lower-cased, merged by hand-checkable rules
    assert tok.convert_ids_to_tokens(ids) == [BOS, "pick</w>", "up</w>", "the</w>", "c", "u", "b", "e</w>", EOS]
    tok.save_pretrained(str(d))
    cfg = transformers.CLIPTextConfig(vocab_size=len(vocab), hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                                      num_attention_heads=2, max_position_embeddings=max_position_embeddings,
                                      attention_dropout=attention_dropout, bos_token_id=vocab[BOS],
                                      eos_token_id=vocab[EOS], pad_token_id=vocab[EOS])
    torch.manual_seed(0)
    transformers.CLIPTextModel(cfg).save_pretrained(str(d))
    return d


@pytest.fixture(scope="module")
def clip_dir(tmp_path_factory):
    return _write_clip(tmp_path_factory.mktemp("clip") / "clip")


def _encoder(path, max_tokens=16, seed=0):
    torch.manual_seed(seed)
    return CLIPTextEncoder(str(path), D_MODEL, max_tokens)


def test_shapes_and_mask_follow_the_tokenizer(clip_dir):
    enc = _encoder(clip_dir, max_tokens=16)
    with torch.no_grad():
        x, mask = enc(TEXTS)
    assert x.shape == (4, 16, D_MODEL) and mask.shape == (4, 16) and mask.dtype == torch.bool
    assert mask.sum(1).tolist() == N_TOKENS_16
    assert torch.all(mask[:, :-1] >= mask[:, 1:])  # real tokens first, then padding
    tok = enc.tokenizer(TEXTS, padding="max_length", truncation=True, max_length=16, return_tensors="pt")
    assert torch.equal(mask, tok.attention_mask.bool())
    ids = tok.input_ids
    eos = enc.tokenizer.eos_token_id
    assert torch.all(ids[:, 0] == enc.tokenizer.bos_token_id)
    assert all(ids[i, n - 1] == eos for i, n in enumerate(N_TOKENS_16))  # truncation keeps the closing <eos>
    assert torch.isfinite(x).all()  # padding rows too (they are masked downstream, a NaN would still leak)
    assert torch.allclose(x[0, :2], x[1, :2], atol=1e-5)  # causal: the common prefix <bos> pick encodes alike
    assert not torch.allclose(x[0, 2], x[1, 2], atol=1e-3)  # then <eos> vs up</w>: the text matters


def test_clip_tower_is_frozen_and_only_the_projection_learns(clip_dir):
    enc = _encoder(clip_dir)
    assert not any(p.requires_grad for p in enc.model.parameters())
    trainable = {n for n, p in enc.named_parameters() if p.requires_grad}
    assert trainable == {"proj.weight", "proj.bias"}
    x, mask = enc(TEXTS)
    (x * mask[..., None]).square().sum().backward()
    assert enc.proj.weight.grad.abs().max() > 0 and enc.proj.bias.grad.abs().max() > 0
    assert all(p.grad is None for p in enc.model.parameters())


def test_frozen_tower_stays_in_eval_mode_when_the_network_trains(tmp_path):
    """With attention dropout in the tower, train() on the encoder must not switch it on."""
    enc = _encoder(_write_clip(tmp_path / "clip_dropout", attention_dropout=0.5))
    with torch.no_grad():
        ref, _ = enc.eval()(TEXTS)
        enc.train()
        assert enc.training and not enc.model.training
        a, _ = enc(TEXTS)
        b, _ = enc(TEXTS)
    assert torch.equal(a, b) and torch.equal(a, ref)


def test_real_tokens_do_not_depend_on_padding_or_batch(clip_dir):
    """CLIP's causal mask: a real token attends only to earlier (real) tokens, so neither the
    padding length nor the other texts of the batch change it."""
    e16, e32 = _encoder(clip_dir, 16), _encoder(clip_dir, 32, seed=1)
    e32.proj.load_state_dict(e16.proj.state_dict())
    short = TEXTS[:3]
    with torch.no_grad():
        x16, m16 = e16(short)
        x32, m32 = e32(short)
        alone, _ = e16([short[1]])
    assert torch.equal(m32[:, :16], m16) and not m32[:, 16:].any()
    assert torch.allclose(x16[m16], x32[:, :16][m16], atol=1e-5)
    assert torch.allclose(alone[0], x16[1], atol=1e-5)


def test_max_tokens_beyond_the_position_table_fails_on_construction(clip_dir):
    with pytest.raises(ConfigError, match="`max_tokens` must be <= max_position_embeddings=32"):
        CLIPTextEncoder(str(clip_dir), D_MODEL, 40)


def test_network_with_clip_text_trains_samples_and_round_trips(tmp_path, clip_dir, syn_episodes):
    cfg = small_config(language="clip", clip_path=str(clip_dir), max_tokens=16)
    net = fitted_net(cfg, syn_episodes)
    assert isinstance(net.lang, CLIPTextEncoder)
    b = make_batch(cfg, syn_episodes)
    b["instruction"] = list(TEXTS)  # four different lengths, one truncated
    net.train()
    L = net(b, generator=torch.Generator().manual_seed(0))
    assert all(torch.isfinite(v) for v in L.values())
    L["loss"].backward()
    assert all(p.grad is not None for p in net.parameters() if p.requires_grad)  # proj included
    assert net.lang.proj.weight.grad.abs().max() > 0
    assert all(p.grad is None for p in net.lang.model.parameters())
    net.eval()
    out = sample(net, b, steps=2, generator=torch.Generator().manual_seed(0))
    assert all(torch.isfinite(v).all() for v in out.values())
    with torch.no_grad():  # perturb every weight, the frozen CLIP ones too: the checkpoint's copy must win
        for p in net.parameters():
            p.add_(0.01 * torch.randn_like(p))
    save_checkpoint(net, tmp_path / "ckpt")
    net2 = load_checkpoint(tmp_path / "ckpt")
    assert net2.cfg.clip_path == str(clip_dir) and isinstance(net2.lang, CLIPTextEncoder)
    assert not any(p.requires_grad for p in net2.lang.model.parameters())
    assert_same_network(net, net2, b, steps=2)
