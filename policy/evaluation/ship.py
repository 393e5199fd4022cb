"""Copy a trained run's best checkpoint into the package with its provenance record.

``python -m policy.evaluation.ship RUN DATA_DIR DEST --train-cmd "..." --data-cmd "..."`` copies
RUN/best (config.json, normalizer.json, model.safetensors, meta.json) to DEST and writes
DEST/provenance.json: the exact commands, the data card (dataset.json of DATA_DIR), the
training seed, split and step, the validation loss and the file sizes. Refuses more than 20 MB.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from rotri_exec.exceptions import InvalidInput

LIMIT_BYTES = 20_000_000
FILES = ("config.json", "normalizer.json", "model.safetensors", "meta.json")


def ship(run: str | Path, data: str | Path, dest: str | Path, commands: dict, notes: str = "") -> dict:
    src = Path(run) / "best"
    missing = [f for f in FILES if not (src / f).is_file()]
    if missing:
        raise InvalidInput("run", f"{src} lacks {missing}")
    size = sum((src / f).stat().st_size for f in FILES)
    if size > LIMIT_BYTES:
        raise InvalidInput("run", f"checkpoint is {size / 1e6:.1f} MB > {LIMIT_BYTES / 1e6:.0f} MB")
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for f in FILES:
        shutil.copyfile(src / f, dest / f)
    meta = json.loads((src / "meta.json").read_text())
    card_path = Path(data) / "dataset.json"
    card = json.loads(card_path.read_text()) if card_path.is_file() else None
    if card is not None:
        card = {k: v for k, v in card.items() if k != "episodes"}  # the per-episode list is long
    rec = {"format": "rotri-checkpoint-provenance/1", "commands": commands, "notes": notes,
           "train_seed": meta.get("train", {}).get("seed"), "step": meta.get("step"), "best_val": meta.get("best_val"),
           "train_episodes": meta.get("train_episodes"), "val_episodes": meta.get("val_episodes"),
           "data_card": card, "bytes": size}
    (dest / "provenance.json").write_text(json.dumps(rec, indent=1))
    return rec


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("data")
    p.add_argument("dest")
    p.add_argument("--data-cmd", required=True)
    p.add_argument("--convert-cmd", required=True)
    p.add_argument("--train-cmd", required=True)
    p.add_argument("--notes", default="")
    a = p.parse_args(argv)
    rec = ship(a.run, a.data, a.dest, {"data": a.data_cmd, "convert": a.convert_cmd, "train": a.train_cmd}, a.notes)
    print(json.dumps({k: rec[k] for k in ("step", "best_val", "bytes", "train_seed")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
