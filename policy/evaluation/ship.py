"""Copy a trained run's best checkpoint into the package with its provenance record.

``python -m policy.evaluation.ship RUN DATA_DIR [DATA_DIR ...] DEST --train-cmd "..." --data-cmd "..."``
copies RUN/best (config.json, normalizer.json, model.safetensors, meta.json) to DEST and writes
DEST/provenance.json: the exact commands, the data cards (dataset.json of each DATA_DIR: one
per ``rotri-exec demos`` call whose episodes were trained on), the training seed, split and
step, the validation loss and the file sizes. Refuses more than 20 MB. ``--loop FIELD=VALUE``
writes DEST/loop.json, the closed-loop settings chosen on validation (``--loop-chosen-on``);
``--set-loop DEST --loop ... --loop-chosen-on ...`` alone gives a shipped checkpoint new ones.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from policy.evaluation.checkpoints import LOOP_FILE
from policy.evaluation.run import loop_settings
from rotri_exec.exceptions import InvalidInput

LIMIT_BYTES = 20_000_000
FILES = ("config.json", "normalizer.json", "model.safetensors", "meta.json")


def _card(data: Path) -> dict | None:
    path = data / "dataset.json"
    if not path.is_file():
        return None
    card = json.loads(path.read_text())
    return {k: v for k, v in card.items() if k != "episodes"}  # the per-episode list is long


def ship(run: str | Path, data: str | Path | list, dest: str | Path, commands: dict, notes: str = "",
         loop: dict | None = None, loop_chosen_on: str = "") -> dict:
    """Copy RUN/best to DEST with provenance; ``data`` is one demonstration directory or a list.
    ``loop``: the closed-loop settings for DEST/loop.json (checked first); without them a loop.json
    left in DEST by an earlier checkpoint is removed (it was chosen for other weights)."""
    if loop:
        loop_settings(loop, Path(dest) / LOOP_FILE)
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
    dirs = [Path(d) for d in (data if isinstance(data, (list, tuple)) else [data])]
    cards = [_card(d) for d in dirs]
    card = cards[0] if len(cards) == 1 else cards
    rec = {"format": "rotri-checkpoint-provenance/1", "commands": commands, "notes": notes,
           "train_seed": meta.get("train", {}).get("seed"), "step": meta.get("step"), "best_val": meta.get("best_val"),
           "train_episodes": meta.get("train_episodes"), "val_episodes": meta.get("val_episodes"),
           "data_card": card, "bytes": size, "loop": loop or None}
    (dest / "provenance.json").write_text(json.dumps(rec, indent=1))
    if loop:
        write_loop(dest, loop, loop_chosen_on)
    elif (dest / LOOP_FILE).is_file():
        (dest / LOOP_FILE).unlink()
    return rec


def write_loop(dest: str | Path, config: dict, chosen_on: str = "") -> Path:
    """DEST/loop.json: the closed-loop settings the checkpoint is evaluated and demonstrated with
    (validated as ``rotri-exec eval`` reads them)."""
    path = Path(dest) / LOOP_FILE
    loop_settings(config, path)
    path.write_text(json.dumps({"config": config, "chosen_on": chosen_on}, indent=1) + "\n")
    return path


def set_loop(dest: str | Path, config: dict, chosen_on: str) -> Path:
    """Give a shipped checkpoint new loop settings (chosen on validation later than its shipping):
    DEST/loop.json, and ``loop`` / ``loop_chosen_on`` in its provenance. ``config`` replaces the
    settings it had (give every field it keeps)."""
    if not (Path(dest) / "config.json").is_file():
        raise InvalidInput("dest", f"{dest} is not a checkpoint folder (no config.json)")
    path = write_loop(dest, config, chosen_on)
    prov = Path(dest) / "provenance.json"
    if prov.is_file():
        rec = json.loads(prov.read_text())
        rec.update(loop=config, loop_chosen_on=chosen_on)
        prov.write_text(json.dumps(rec, indent=1))
    return path


def parse_loop(items: list[str], error) -> dict:
    """``FIELD=VALUE`` items (VALUE JSON) -> {field: value}; ``error(msg)`` on a malformed one."""
    loop = {}
    for item in items:
        field, sep, value = item.partition("=")
        if not sep or not field:
            error(f"--loop expects FIELD=VALUE. Got {item!r}")
        try:
            loop[field] = json.loads(value)
        except json.JSONDecodeError:
            error(f"--loop {field}: the value must be JSON (true, 3, ...). Got {value!r}")
    return loop


def main_set_loop(argv=None) -> int:
    """``python -m policy.evaluation.ship --set-loop DEST --loop FIELD=VALUE ... --loop-chosen-on TEXT``."""
    p = argparse.ArgumentParser(description="set a shipped checkpoint's loop settings (loop.json)")
    p.add_argument("--set-loop", required=True, metavar="DEST")
    p.add_argument("--loop", action="append", required=True, metavar="FIELD=VALUE")
    p.add_argument("--loop-chosen-on", required=True)
    a = p.parse_args(argv)
    print(set_loop(a.set_loop, parse_loop(a.loop, p.error), a.loop_chosen_on))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("data", nargs="+", help="demonstration directories (their dataset.json), then DEST")
    p.add_argument("--data-cmd", required=True, action="append", help="once per demonstration directory")
    p.add_argument("--convert-cmd", required=True, action="append", help="the conversion / merging steps, in order")
    p.add_argument("--train-cmd", required=True)
    p.add_argument("--notes", default="")
    p.add_argument("--loop", action="append", default=[], metavar="FIELD=VALUE",
                   help="a closed-loop setting for DEST/loop.json (an EvalConfig field; the value is JSON), "
                        "e.g. gripper_from_keyposes=true; repeatable")
    p.add_argument("--loop-chosen-on", default="", help="how the loop settings were chosen (validation seeds, figures)")
    a = p.parse_args(argv)
    if len(a.data) < 2:
        p.error("need at least one DATA_DIR and DEST")
    *data, dest = a.data
    if len(a.data_cmd) != len(data):
        p.error(f"{len(data)} data directories but {len(a.data_cmd)} --data-cmd")
    data_cmd = a.data_cmd[0] if len(data) == 1 else a.data_cmd
    convert_cmd = a.convert_cmd[0] if len(a.convert_cmd) == 1 else a.convert_cmd
    loop = parse_loop(a.loop, p.error)
    rec = ship(a.run, data, dest, {"data": data_cmd, "convert": convert_cmd, "train": a.train_cmd}, a.notes,
               loop, a.loop_chosen_on)
    print(json.dumps({k: rec[k] for k in ("step", "best_val", "bytes", "train_seed")}))
    return 0


if __name__ == "__main__":
    set_only = any(a == "--set-loop" or a.startswith("--set-loop=") for a in sys.argv[1:])
    raise SystemExit(main_set_loop() if set_only else main())
