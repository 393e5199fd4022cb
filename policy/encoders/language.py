"""Language encoders: a built-in learned token embedding (default) or CLIP text (local path).

The built-in tokenizer splits lower-cased text into words and hashes each with CRC-32
into ``vocab_size - 1`` buckets (0 is padding): stable across processes and machines,
no vocabulary file. A learned embedding + learned positions + one transformer encoder
layer give contextual tokens. CLIP (``transformers.CLIPTextModel`` from a local path,
frozen) is the paper's choice when weights are available.
"""

from __future__ import annotations

import re
import zlib

import torch
from torch import nn

from rotri_exec.exceptions import ConfigError

_WORD = re.compile(r"[a-z0-9]+")


def tokenize(texts: list[str], vocab_size: int, max_tokens: int) -> tuple[torch.Tensor, torch.Tensor]:
    """-> (ids [B, L] int64, mask [B, L] bool, True = real token); empty texts get one token."""
    ids = torch.zeros(len(texts), max_tokens, dtype=torch.long)
    for i, text in enumerate(texts):
        words = _WORD.findall(text.lower())[:max_tokens] or ["<empty>"]
        ids[i, :len(words)] = torch.tensor([1 + zlib.crc32(w.encode()) % (vocab_size - 1) for w in words])
    return ids, ids > 0


class LearnedTextEncoder(nn.Module):
    def __init__(self, d_model: int, vocab_size: int, max_tokens: int, n_heads: int):
        super().__init__()
        self.vocab_size, self.max_tokens = vocab_size, max_tokens
        self.embed = nn.Embedding(vocab_size, d_model, padding_idx=0)
        self.pos = nn.Parameter(torch.zeros(max_tokens, d_model))
        nn.init.normal_(self.pos, std=0.02)
        self.layer = nn.TransformerEncoderLayer(d_model, n_heads, 2 * d_model, dropout=0.0, batch_first=True,
                                                norm_first=True)

    def forward(self, texts: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (tokens [B, L, d], mask [B, L] bool)."""
        ids, mask = tokenize(texts, self.vocab_size, self.max_tokens)
        ids, mask = ids.to(self.pos.device), mask.to(self.pos.device)
        x = self.embed(ids) + self.pos
        return self.layer(x, src_key_padding_mask=~mask), mask


class CLIPTextEncoder(nn.Module):
    """Frozen CLIP text tower from a local directory, projected to ``d_model``."""

    def __init__(self, path: str, d_model: int, max_tokens: int):
        super().__init__()
        from transformers import CLIPTextModel, CLIPTokenizer  # optional dependency

        self.tokenizer = CLIPTokenizer.from_pretrained(path, local_files_only=True)
        self.model = CLIPTextModel.from_pretrained(path, local_files_only=True).eval().requires_grad_(False)
        n_pos = int(self.model.config.max_position_embeddings)
        if max_tokens > n_pos:  # fail when the network is built, not at its first batch
            raise ConfigError(f"`max_tokens` must be <= max_position_embeddings={n_pos} of the CLIP model at "
                              f"{path}. Got {max_tokens}")
        self.max_tokens = max_tokens
        self.proj = nn.Linear(self.model.config.hidden_size, d_model)

    def train(self, mode: bool = True):  # the frozen tower stays in eval mode (no dropout)
        super().train(mode)
        self.model.eval()
        return self

    def forward(self, texts: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
        tok = self.tokenizer(list(texts), padding="max_length", truncation=True, max_length=self.max_tokens,
                             return_tensors="pt")
        dev = self.proj.weight.device
        with torch.no_grad():
            h = self.model(input_ids=tok.input_ids.to(dev), attention_mask=tok.attention_mask.to(dev)).last_hidden_state
        return self.proj(h), tok.attention_mask.to(dev).bool()
