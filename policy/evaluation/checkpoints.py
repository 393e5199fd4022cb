"""Checkpoint folders by name: the shipped ones, the expert, a training run's best, and the
identity (variant, training seed, folder) an evaluation records of one.

Read by the evaluation (:mod:`policy.evaluation.run`), the comparison table
(:mod:`policy.evaluation.compare`) and training's ``--init-from`` (:mod:`policy.train`), and the
demonstration episodes ``rotri-exec policy-demo`` offers; it needs no torch and no executor.
"""

from __future__ import annotations

import json
from pathlib import Path

from rotri_exec.exceptions import NotFound

CHECKPOINTS = Path(__file__).resolve().parent.parent / "checkpoints"
SHIPPED = CHECKPOINTS / "tiny"  # the default scene's task (lift_tray)
EXPERT = "expert"  # the checkpoint name that replays the scripted expert
SHIPPED_NAME = "shipped"  # the checkpoint name that picks the shipped checkpoint of the task
LOOP_FILE = "loop.json"  # a checkpoint's closed-loop settings (EvalConfig fields), chosen on validation
# the EvalConfig fields a checkpoint's loop.json may set: how its proposals are decoded (not the world's
# timing, the executor's budget or the evaluation's own mode and budget), with their types
LOOP_FIELDS = {"min_keypose_step": int, "gripper_window": int, "gripper_events": bool, "gripper_debounce": int,
               "gripper_from_keyposes": bool, "snap_to_keypose": bool, "binary_gripper": bool}

# the episodes ``rotri-exec policy-demo`` shows of the shipped checkpoint: a held-out seed of its task
# that it solves, and one of its test seeds that it fails (the tray ends up held by the left gripper
# alone and the executor refuses the infeasible proposals that follow), the instructive example
DEMO_TASK = "lift_tray"
DEMO_SEED = 1001
FAILING_SEED = 1000


def shipped_checkpoints() -> dict[str, Path]:
    """task -> the shipped checkpoint trained on it (the tasks of each folder's provenance data
    cards; ``tiny`` first, then by name)."""
    found: dict[str, Path] = {}
    dirs = sorted((d for d in CHECKPOINTS.iterdir() if d.is_dir()), key=lambda d: (d != SHIPPED, d.name))
    for d in dirs:
        prov = d / "provenance.json"
        if not (prov.is_file() and (d / "config.json").is_file()):
            continue
        cards = json.loads(prov.read_text()).get("data_card") or []
        for card in [cards] if isinstance(cards, dict) else cards:  # one card, or one per demos call
            found.setdefault(str(card.get("task")), d)
    return found


def checkpoint_for(checkpoint, task: str):
    """``checkpoint`` as given, or the task's shipped folder for the name ``'shipped'``."""
    return shipped_for(task) if str(checkpoint) == SHIPPED_NAME else checkpoint


def shipped_for(task: str) -> Path:
    """The shipped checkpoint trained on ``task``; NotFound lists the tasks that have one."""
    ships = shipped_checkpoints()
    if task not in ships:
        raise NotFound("shipped checkpoint for task", task, sorted(ships))
    return ships[task]


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint folder (config.json + weights): RUN/best when RUN is a training run."""
    p = Path(path)
    for c in (p, p / "best", p / "last"):
        if (c / "config.json").is_file():
            return c
    raise NotFound("checkpoint", str(path), ["a folder with config.json", "a training run with best/"])


def variant_of(cfg: dict) -> str:
    """The :data:`policy.configs.ABLATIONS` name of a checkpoint's config dict (inverse of
    :func:`policy.configs.ablation`)."""
    if not cfg.get("keypose_module", True):
        return "continuous_only"
    rotri = cfg.get("rotri", "full")
    if rotri == "off":
        return "rotri_off"
    if rotri == "keypose_only":
        return "rotri_keypose_only"
    stride = int(cfg.get("rotri_stride", 1))
    return "full" if stride == 1 else f"sparse{stride}"


def checkpoint_identity(ckpt: str) -> dict:
    """``{"variant", "train_seed", "folder"}`` of a checkpoint as an evaluation names it: the
    variant and training seed from its own ``config.json`` / ``meta.json``, and the folder's
    absolute path (one checkpoint however it was spelled, e.g. a relative path or the
    ``shipped`` default's absolute one). ``rotri-exec eval`` records it in the results file
    (key ``policy``), so the table can be made after the checkpoint has moved or gone."""
    if str(ckpt) == EXPERT:
        return {"variant": EXPERT, "train_seed": None, "folder": EXPERT}
    folder = resolve_checkpoint(ckpt)
    cfg = json.loads((folder / "config.json").read_text())
    meta_file = folder / "meta.json"
    seed = json.loads(meta_file.read_text()).get("train", {}).get("seed") if meta_file.is_file() else None
    return {"variant": variant_of(cfg), "train_seed": seed, "folder": str(folder.resolve())}
