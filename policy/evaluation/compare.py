"""The paper's comparison table (Table II form) from ``rotri-eval/1`` results files.

Each results file is one evaluation of one checkpoint on one task. The checkpoint's own
``config.json`` and ``meta.json`` say which variant it is (full RoTri-Diff or one of the
paper's ablations, :func:`policy.evaluation.checkpoints.variant_of`) and which training seed
made it; ``rotri-exec eval`` copies both into the results file (key ``policy``), so nothing
about the table is typed by hand and the table does not need the checkpoint. Files of the
same checkpoint, task and mode are merged (an evaluation split over several processes, e.g. seeds 1000-1004 and 1005-1009); a merged
evaluation gives one success rate per training seed, and a table cell is the mean and
standard deviation over training seeds (population std; 0 with one seed, shown with n).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from policy.evaluation.checkpoints import checkpoint_identity
from rotri_exec.exceptions import InvalidInput, RotriError


@dataclass
class Evaluation:
    """One checkpoint on one task in one mode, merged over results files."""

    checkpoint: str
    variant: str
    train_seed: int | None
    task: str
    mode: str
    episodes: int = 0
    successes: int = 0
    decisions: int = 0
    executed_collisions: int = 0
    raw_checked: int = 0
    raw_collisions: float = 0.0
    eval_seeds: list[int] = field(default_factory=list)
    files: list[str] = field(default_factory=list)

    @property
    def success_rate(self) -> float:
        return self.successes / self.episodes

    @property
    def raw_collision_rate(self) -> float | None:
        return self.raw_collisions / self.raw_checked if self.raw_checked else None


def _identity_of(d: dict, path: Path) -> tuple[str, int | None, str]:
    """(variant, training seed, folder) from the results file's own record, or, for a file
    written before eval recorded it, from the checkpoint folder it names."""
    ident = d.get("policy")
    if ident is None:
        try:
            ident = checkpoint_identity(str(d["checkpoint"]))
        except RotriError as e:
            raise InvalidInput("results", f"{path}: records no policy identity (written before rotri-exec eval "
                                          f"recorded one) and its checkpoint {d['checkpoint']!r} cannot be read "
                                          f"({e}); re-run the evaluation or restore the checkpoint") from e
    if not (isinstance(ident, dict) and {"variant", "folder"} <= set(ident)):
        raise InvalidInput("results", f"{path}: `policy` must be {{'variant', 'train_seed', 'folder'}}. Got {ident!r}")
    return str(ident["variant"]), ident.get("train_seed"), str(ident["folder"])


def load(paths: list[str | Path]) -> list[Evaluation]:
    """Merge results files into evaluations (one per checkpoint, task and mode); a seed
    evaluated twice for the same key is an error (it would count twice)."""
    merged: dict[tuple, Evaluation] = {}
    if not paths:
        raise InvalidInput("results", "no results files given")
    for path in map(Path, paths):
        if not path.is_file():
            raise InvalidInput("results", f"{path}: no such file (expected eval_<task>_<mode>.json from rotri-exec eval --out)")
        d = json.loads(path.read_text())
        if d.get("format") != "rotri-eval/1":
            raise InvalidInput("results", f"{path}: format {d.get('format')!r}, expected 'rotri-eval/1'")
        ckpt, mode = str(d["checkpoint"]), d["config"]["mode"]
        variant, seed, folder = _identity_of(d, path)
        key = (folder, d["task"], mode)
        ev = merged.setdefault(key, Evaluation(ckpt, variant, seed, d["task"], mode))
        seeds = [int(e["seed"]) for e in d["episodes"]]
        dup = sorted(set(seeds) & set(ev.eval_seeds))
        if dup:
            raise InvalidInput("results", f"{path}: seeds {dup} of {ckpt} / {d['task']} / {mode} already counted")
        m = d["metrics"]
        ev.episodes += int(m["episodes"])
        ev.successes += int(m["successes"])
        ev.decisions += int(m["decisions"])
        ev.executed_collisions += int(m["executed_collisions"])
        ev.raw_checked += int(m["raw_checked"])
        ev.raw_collisions += (m["raw_collision_rate"] or 0.0) * int(m["raw_checked"])
        ev.eval_seeds += seeds
        ev.files.append(str(path))
    return list(merged.values())


@dataclass(frozen=True)
class Cell:
    """Success over training seeds: mean, population std, the per-seed rates."""

    mean: float
    std: float
    rates: tuple[float, ...]
    executed_collisions: int

    def text(self) -> str:
        return f"{100 * self.mean:.0f} ± {100 * self.std:.0f} (n={len(self.rates)})"


def cells(evals: list[Evaluation]) -> dict[tuple[str, str, str], Cell]:
    """(variant, mode, task) -> :class:`Cell`. Every training seed of a cell must have been
    evaluated on the same episode seeds (otherwise the mean mixes different tests)."""
    groups: dict[tuple[str, str, str], list[Evaluation]] = {}
    for ev in evals:
        groups.setdefault((ev.variant, ev.mode, ev.task), []).append(ev)
    out = {}
    for key, evs in groups.items():
        seed_sets = {tuple(sorted(e.eval_seeds)) for e in evs}
        if len(seed_sets) > 1:
            raise InvalidInput("results", f"{key}: checkpoints evaluated on different episode seeds "
                                          f"({[(e.checkpoint, min(e.eval_seeds), max(e.eval_seeds)) for e in evs]})")
        train_seeds = [e.train_seed for e in evs]
        if len(set(train_seeds)) < len(train_seeds):
            raise InvalidInput("results", f"{key}: two checkpoints with the same training seed {train_seeds} "
                                          f"({[e.checkpoint for e in evs]}): one table compares one recipe's "
                                          "variants; pass the others' files to a separate call")
        rates = np.array([e.success_rate for e in evs])
        out[key] = Cell(float(rates.mean()), float(rates.std()), tuple(float(r) for r in rates),
                        sum(e.executed_collisions for e in evs))
    return out


def markdown(evals: list[Evaluation]) -> str:
    """Rows: variant (and mode); columns: tasks and their mean; cells: success mean ± std over
    training seeds, then the executed collisions summed over all rows' episodes."""
    cs = cells(evals)
    tasks = sorted({t for _, _, t in cs})
    rows = sorted({(v, m) for v, m, _ in cs}, key=lambda r: (r[0] != "full", r[0], r[1]))
    head = "| variant | mode | " + " | ".join(tasks) + " | mean | executed collisions |"
    lines = [head, "|" + "---|" * (len(tasks) + 4)]
    for v, m in rows:
        row = [cs.get((v, m, t)) for t in tasks]
        present = [c.mean for c in row if c is not None]
        mean = f"{100 * np.mean(present):.0f}" if len(present) == len(tasks) else "-"
        col = sum(c.executed_collisions for c in row if c is not None)
        lines.append(f"| {v} | {m} | " + " | ".join(c.text() if c else "-" for c in row) + f" | {mean} | {col} |")
    seeds = sorted({(e.task, min(e.eval_seeds), max(e.eval_seeds), e.episodes) for e in evals})
    lines.append("")
    lines.append("episode seeds: " + "; ".join(f"{t} {a}-{b} ({n} episodes)" for t, a, b, n in seeds))
    return "\n".join(lines)
