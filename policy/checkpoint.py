"""Checkpoints: ``model.safetensors`` (weights + normaliser buffers), ``config.json``
(the PolicyConfig), ``normalizer.json`` (the same statistics, readable) and optional
``meta.json``. Loading rebuilds the network from the config, loads the weights strictly and
checks the normaliser (finite, fitted), so a checkpoint either loads exactly or fails loudly.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from policy.configs import PolicyConfig
from policy.model import RoTriDiffNet
from rotri_exec.exceptions import InvalidInput

WEIGHTS, CONFIG, NORMALIZER, META = "model.safetensors", "config.json", "normalizer.json", "meta.json"


def state_dict_of(net: RoTriDiffNet) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()}


def save_checkpoint(net: RoTriDiffNet, directory: str | Path, meta: dict | None = None,
                    state: dict[str, torch.Tensor] | None = None) -> Path:
    """Write a checkpoint directory (atomic per file). ``state`` overrides the weights (EMA)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    sd = state if state is not None else state_dict_of(net)
    tmp = d / (WEIGHTS + ".tmp")
    save_file(sd, str(tmp), metadata={"format": "rotri-diff/1", "config": net.cfg.name})
    tmp.replace(d / WEIGHTS)
    (d / CONFIG).write_text(json.dumps(net.cfg.to_dict(), indent=2, sort_keys=True))
    norm = {k[len("normalizer."):]: v.tolist() for k, v in sd.items() if k.startswith("normalizer.")}
    (d / NORMALIZER).write_text(json.dumps(norm, indent=1))
    if meta is not None:
        (d / META).write_text(json.dumps(meta, indent=2, sort_keys=True))
    return d


def load_checkpoint(directory: str | Path, device: str | torch.device = "cpu") -> RoTriDiffNet:
    """Rebuild the network of a checkpoint directory; raises InvalidInput when it is incomplete."""
    d = Path(directory)
    for name in (WEIGHTS, CONFIG):
        if not (d / name).is_file():
            raise InvalidInput(str(d), f"not a RoTri-Diff checkpoint: {name} missing")
    cfg = PolicyConfig.from_dict(json.loads((d / CONFIG).read_text()))
    net = RoTriDiffNet(cfg)
    sd = load_file(str(d / WEIGHTS), device=str(device))
    missing, unexpected = net.load_state_dict(sd, strict=False)
    if missing or unexpected:
        raise InvalidInput(str(d / WEIGHTS), f"weights do not match the config: missing {missing[:5]}, "
                           f"unexpected {unexpected[:5]}")
    net.normalizer.check()
    return net.to(device).eval()
