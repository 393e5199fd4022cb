"""Generate a demonstration dataset: episodes in parallel workers, one seed each, and a card.

``generate(task, n, out_dir, seed=0, workers=1)`` runs the task's expert on seeds
``seed .. seed + n - 1`` (episode i always gets seed ``seed + i``, so a dataset does not
depend on the number of workers or their scheduling), writes ``episode_<seed>.hdf5`` for
every rollout (failed ones too, with ``success = False``, unless ``keep_failed`` is off),
and a dataset card ``dataset.json`` next to them.
"""

from __future__ import annotations

import json
import logging
import multiprocessing as mp
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rotri_exec.exceptions import ConfigError
from rotri_exec.model import DualArmModel
from rotri_exec.tasks.base import WORLDS
from rotri_exec.tasks.camera import default_cameras
from rotri_exec.tasks.expert import make_planner, run_expert
from rotri_exec.tasks.keyposes import match_keyposes
from rotri_exec.tasks.perturb import Perturbation
from rotri_exec.tasks.physics_world import world_identity
from rotri_exec.tasks.recording import RecordConfig, build_episode, write
from rotri_exec.tasks.recovery import MissedGrasp
from rotri_exec.tasks.registry import get_task
from rotri_exec.tasks.render import SceneRenderer
from rotri_exec.validation import require

log = logging.getLogger(__name__)
CARD_FORMAT = "rotri-dataset-card/1"

_WORKER: dict = {}


@dataclass(frozen=True)
class GenerateConfig:
    """Attributes:
        workers: processes (1: in this process).
        keep_failed: also write the episodes whose expert failed (flagged success = False).
        obs_every: render every n-th step besides the first and the keyposes (0: none).
        image_size: camera resolution [px] (square).
        backend: segment planner, ``executor`` (the project's Executor) or ``chain``.
        perturb_pos, perturb_rot: DART-style noise on the expert's free-space approach
            waypoints, per-axis standard deviations [m] / [rad] (0: the exact script;
            :mod:`rotri_exec.tasks.perturb`).
        miss_rate: fraction of episodes whose first grasp misses on purpose and is recovered
            (open, back off, grasp again; :mod:`rotri_exec.tasks.recovery`; 0: none).
        world: where the expert's motions run: ``kinematic`` (the task's rules) or ``mujoco``
            (contact physics; the recorded bodies are the physics state).
    """

    workers: int = 1
    keep_failed: bool = False
    obs_every: int = 0
    image_size: int = 128
    backend: str = "executor"
    perturb_pos: float = 0.0
    perturb_rot: float = 0.0
    miss_rate: float = 0.0
    world: str = "kinematic"

    def __post_init__(self):
        Perturbation(self.perturb_pos, self.perturb_rot)  # ConfigError on bad noise levels
        if not (np.isfinite(self.miss_rate) and 0.0 <= self.miss_rate <= 1.0):
            raise ConfigError(f"`miss_rate` must be in [0, 1]. Got {self.miss_rate}")
        if self.world not in WORLDS:
            raise ConfigError(f"`world` must be one of {WORLDS}. Got {self.world!r}")
        if self.backend not in ("executor", "chain"):
            raise ConfigError(f"`backend` must be 'executor' or 'chain'. Got {self.backend!r}")
        require(self, at_least_one=("workers",), non_negative=("obs_every",))
        if self.image_size < 8:
            raise ConfigError(f"`image_size` must be >= 8. Got {self.image_size}")

    @property
    def perturbation(self):
        return Perturbation(self.perturb_pos, self.perturb_rot)

    @property
    def recovery(self):
        return MissedGrasp(self.miss_rate)


@dataclass
class EpisodeSummary:
    seed: int
    success: bool
    status: str
    reason: str
    path: str | None
    steps: int
    keyposes: int
    precision: float
    recall: float
    bytes: int
    seconds: float
    segments: list[str] = field(default_factory=list)


def _tools(task_name: str, cfg: GenerateConfig):
    key = (task_name, cfg.image_size, cfg.obs_every, cfg.backend)
    if _WORKER.get("key") != key:
        model = DualArmModel.load()
        _WORKER.update(key=key, model=model, task=get_task(task_name), planner=make_planner(model, cfg.backend),
                       record=RecordConfig(cameras=default_cameras(cfg.image_size), obs_every=cfg.obs_every),
                       renderers={})
    return _WORKER


def episode(task_name: str, seed: int, out_dir: str | None, cfg: GenerateConfig = GenerateConfig()) -> EpisodeSummary:
    """Run, record and (if out_dir) write one episode."""
    t0 = time.perf_counter()
    w = _tools(task_name, cfg)
    task, model = w["task"], w["model"]
    inst = task.sample(seed)
    roll = run_expert(task, inst, model, w["planner"], perturb=cfg.perturbation, recovery=cfg.recovery,
                      world=cfg.world)
    path, size, k, m = None, 0, 0, None
    if roll.success or cfg.keep_failed:
        names = tuple(sorted(p.name for b in inst.bodies.values() for p in b.parts))
        if names not in w["renderers"]:
            w["renderers"][names] = SceneRenderer(model, names)
        ep, gt = build_episode(roll, w["renderers"][names], task, w["record"])
        m = match_keyposes(ep.keyposes, roll.script_keyposes, tol=0)
        k = len(ep.keyposes)
        if out_dir is not None:
            p = write(Path(out_dir) / f"episode_{seed:06d}.hdf5", ep, gt)
            path, size = str(p), p.stat().st_size
    return EpisodeSummary(seed, roll.success, roll.status.value, roll.reason, path, roll.T, k,
                          m.precision if m else float("nan"), m.recall if m else float("nan"), size,
                          time.perf_counter() - t0, roll.segment_names)


def _job(args):
    return episode(*args)


def generate(task_name: str, n: int, out_dir: str | Path, seed: int = 0, cfg: GenerateConfig = GenerateConfig(),
             progress: Callable[[EpisodeSummary], None] | None = None) -> dict:
    """Generate n episodes; returns the dataset card (also written to ``out_dir/dataset.json``)."""
    task = get_task(task_name)  # fails early on an unknown name
    if n < 1:
        raise ConfigError(f"`episodes` must be >= 1. Got {n}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = [seed + i for i in range(n)]
    jobs = [(task_name, s, str(out), cfg) for s in seeds]
    t0 = time.perf_counter()
    results: list[EpisodeSummary] = []
    if cfg.workers == 1:
        for j in jobs:
            results.append(_job(j))
            if progress:
                progress(results[-1])
    else:
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        with ctx.Pool(cfg.workers) as pool:
            for r in pool.imap_unordered(_job, jobs):
                results.append(r)
                if progress:
                    progress(r)
    results.sort(key=lambda r: r.seed)
    wall = time.perf_counter() - t0
    card = make_card(task, results, wall, cfg)
    (out / "dataset.json").write_text(json.dumps(card, indent=2, sort_keys=True) + "\n")
    return card


def make_card(task, results: list[EpisodeSummary], wall_s: float, cfg: GenerateConfig) -> dict:
    ok = [r for r in results if r.success]
    written = [r for r in results if r.path]
    prec = [r.precision for r in written]
    rec = [r.recall for r in written]
    return {
        "format": CARD_FORMAT,
        "task": task.name,
        "coordination": task.coordination.value,
        "instructions": list(task.phrasings),
        "count": len(results),
        "written": len(written),
        "seeds": [r.seed for r in results],
        "expert_success": {"rate": len(ok) / len(results), "succeeded": len(ok),
                           "failed": {str(r.seed): r.reason for r in results if not r.success}},
        "episodes": [{"seed": r.seed, "file": os.path.basename(r.path) if r.path else None, "success": r.success,
                      "steps": r.steps, "keyposes": r.keyposes, "bytes": r.bytes} for r in results],
        "sizes": {"bytes_total": int(sum(r.bytes for r in written)),
                  "steps_mean": float(np.mean([r.steps for r in results])),
                  "keyposes_mean": float(np.mean([r.keyposes for r in written])) if written else 0.0,
                  "image_size": cfg.image_size, "cameras": ["front", "wrist_left", "wrist_right"]},
        "keypose_heuristic": {"precision_mean": float(np.mean(prec)) if prec else None,
                              "recall_mean": float(np.mean(rec)) if rec else None, "tolerance_steps": 0},
        "rate_hz": 20.0,
        "generation": {"wall_s": wall_s, "workers": cfg.workers, "obs_every": cfg.obs_every, "planner": cfg.backend,
                       "world": world_identity(cfg.world),
                       "perturbation": cfg.perturbation.as_dict(), "recovery": cfg.recovery.as_dict(),
                       "episodes_per_s": len(results) / wall_s if wall_s > 0 else None},
    }
