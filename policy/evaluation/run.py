"""Evaluate a policy on a task: episodes on consecutive seeds, metrics, results JSON, failure HTML."""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path

from policy.evaluation.checkpoints import (
    EXPERT,
    LOOP_FIELDS,
    LOOP_FILE,
    checkpoint_for,
    checkpoint_identity,
    resolve_checkpoint,
)
from policy.evaluation.loop import ClosedLoop, EpisodeResult, EvalConfig
from policy.evaluation.metrics import summarize, table, write_results
from policy.evaluation.policies import ExpertReplayPolicy, RoTriDiffLoopPolicy
from rotri_exec.exceptions import ConfigError, RotriError
from rotri_exec.tasks.physics_world import world_identity
from rotri_exec.tasks.registry import get_task
from rotri_exec.viz import export_plan_html

log = logging.getLogger(__name__)


def checkpoint_loop(checkpoint) -> dict:
    """The closed-loop settings a checkpoint folder asks for: ``loop.json`` beside its weights,
    ``{"config": {EvalConfig field: value}, "chosen_on": "..."}`` (how its proposals are decoded,
    chosen on validation seeds); {} when it has none (and for the expert)."""
    if checkpoint is None or str(checkpoint) == EXPERT:
        return {}
    path = resolve_checkpoint(checkpoint) / LOOP_FILE
    if not path.is_file():
        return {}
    try:
        cfg = json.loads(path.read_text()).get("config")
    except (json.JSONDecodeError, AttributeError) as e:
        raise ConfigError(f"{path}: expected {{\"config\": {{field: value}}}}: {e}") from e
    return loop_settings(cfg, path)


def loop_settings(cfg, where) -> dict:
    """``cfg`` checked as a checkpoint's loop settings: :data:`LOOP_FIELDS` with values of their
    type that make a valid EvalConfig."""
    allowed = ", ".join(LOOP_FIELDS)
    if not isinstance(cfg, dict) or set(cfg) - set(LOOP_FIELDS):
        raise ConfigError(f"{where}: `config` must map EvalConfig fields ({allowed}) to values. Got {cfg!r}")
    for k, v in cfg.items():
        if type(v) is not LOOP_FIELDS[k]:  # exact: a bool is no int, "false" no bool
            raise ConfigError(f"{where}: `{k}` must be a JSON {LOOP_FIELDS[k].__name__}. Got {v!r}")
    try:
        EvalConfig(**cfg)
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from e
    return cfg


def with_checkpoint_loop(config: EvalConfig | None, checkpoint, explicit: set | None = None) -> tuple[EvalConfig, dict]:
    """(``config`` with the checkpoint's loop settings, the settings applied): for the fields not in
    ``explicit`` (the ones the user set), or, when None, the fields ``config`` leaves at their default."""
    c, base = config or EvalConfig(), EvalConfig()
    unset = (lambda k: k not in explicit) if explicit is not None else (lambda k: getattr(c, k) == getattr(base, k))
    applied = {k: v for k, v in checkpoint_loop(checkpoint).items() if unset(k)}
    if applied:
        log.info("%s: loop settings %s (%s)", checkpoint, applied, LOOP_FILE)
    return (dataclasses.replace(c, **applied) if applied else c), applied


def make_policy(checkpoint: str | Path | None):
    """``None`` / ``'expert'``: the scripted expert replayed; otherwise RoTri-Diff from the checkpoint."""
    if checkpoint is None or str(checkpoint) == EXPERT:
        return ExpertReplayPolicy()
    return RoTriDiffLoopPolicy.from_checkpoint(resolve_checkpoint(checkpoint))


def failure_html(loop: ClosedLoop, res: EpisodeResult, path: Path) -> Path | None:
    """The meshcat page of an episode's last plan (None when there is nothing to draw)."""
    if res.last_plan is None or (res.last_plan.timed is None and res.last_plan.path is None):
        log.info("episode %d: no plan to draw (%s)", res.seed, res.decisions[-1].outcome.value if res.decisions else "-")
        return None
    try:
        return Path(export_plan_html(loop.model, res.last_plan, res.last_proposal, res.last_scene, str(path)))
    except Exception as e:  # drawing is for debugging: never lose an evaluation's results to it
        log.warning("failure page not written: %s: %s", type(e).__name__, e, exc_info=not isinstance(e, RotriError))
        return None


def evaluate(task_name: str, checkpoint, episodes: int, seed: int, config: EvalConfig | None = None,
             out: str | Path | None = None, progress=None, checkpoint_settings: bool = True,
             explicit: set | None = None) -> dict:
    """Run ``episodes`` episodes on seeds ``seed .. seed+episodes-1``; returns the results dict.
    ``checkpoint_settings``: apply the checkpoint's ``loop.json`` to the fields not in ``explicit``
    (:func:`with_checkpoint_loop`)."""
    checkpoint = EXPERT if checkpoint is None else checkpoint_for(checkpoint, task_name)
    applied: dict = {}
    if checkpoint_settings:
        config, applied = with_checkpoint_loop(config, checkpoint, explicit)
    loop = ClosedLoop(get_task(task_name), config=config)
    identity = checkpoint_identity(str(checkpoint))  # before the episodes: a training may rewrite RUN/best
    policy = make_policy(checkpoint)
    results, html = [], None
    for s in range(seed, seed + episodes):
        r = loop.run_episode(policy, s)
        results.append(r)
        if progress is not None:
            progress(r)
        if not r.success and html is None and out is not None:
            html = failure_html(loop, r, Path(out) / f"first_failure_{task_name}_seed{s}.html")
    summary = summarize(results)
    meta = {"task": task_name, "checkpoint": str(checkpoint), "policy": identity,
            "seeds": [seed, seed + episodes - 1], "config": loop.cfg.__dict__, "checkpoint_loop": applied,
            "world": world_identity(loop.cfg.world),
            "first_failure_html": None if html is None else str(html)}
    if out is not None:
        suffix = "" if loop.cfg.world == "kinematic" else f"_{loop.cfg.world}"
        meta["results_json"] = str(write_results(Path(out) / f"eval_{task_name}_{loop.cfg.mode}{suffix}.json", meta,
                                                 summary, results))
    return {**meta, "metrics": summary, "results": results, "table": table({f"{task_name}/{loop.cfg.mode}": summary})}
