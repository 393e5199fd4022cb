"""Per-task metrics of closed-loop episodes, the results JSON and the stdout table.

Rates are over decisions that have the quantity: ``raw_*`` over decisions whose raw IK
path was checked (an unreachable or rejected proposal has none; ``raw_drop``: the path lets
go of an object in mid-air, check ``release_support``); ``executed_*`` over decisions that
executed something: the checker's view of the executed path for collisions and drops, the
world's for closure (a bimanual hold broke); ``world_drops``: executed decisions in which the
world let an object fall farther than ``release_drop``. Outcome shares are over all decisions
and add up to 1. :func:`table` prints them; :func:`legend` says what each column is.
"""

from __future__ import annotations

import json
import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from policy.evaluation.loop import EpisodeResult, Outcome


def _rate(flags: list) -> float | None:
    v = [bool(f) for f in flags if f is not None]
    return (sum(v) / len(v)) if v else None


def _mean(x: list[float]) -> float | None:
    return float(np.mean(x)) if x else None


def _twin(results: list[EpisodeResult]) -> dict:
    """With a MuJoCo twin (``EvalConfig.twin_mujoco``): its successes on the same plans and the
    episodes where the two worlds disagree."""
    twins = [r for r in results if r.twin is not None]
    if not twins:
        return {}
    differ = [r.seed for r in twins if r.twin["success"] != r.success]
    return {"twin_successes": sum(r.twin["success"] for r in twins), "twin_disagreements": len(differ),
            "twin_disagreement_rate": len(differ) / len(twins), "twin_disagreeing_seeds": differ}


def summarize(results: list[EpisodeResult]) -> dict:
    """The metrics of one task's episodes (counts add up: see the module docstring)."""
    ds = [d for r in results for d in r.decisions]
    ran = [d for d in ds if d.executed_samples > 0]
    counts = {o.value: sum(d.outcome is o for d in ds) for o in Outcome}
    n = len(ds)
    return {
        "episodes": len(results),
        "successes": sum(r.success for r in results),
        **_twin(results),
        "success_rate": (sum(r.success for r in results) / len(results)) if results else None,
        "status_counts": {s: sum(r.status.value == s for r in results) for s in sorted({r.status.value for r in results})},
        "decisions": n,
        "outcome_counts": counts,
        "outcome_shares": {k: (v / n if n else None) for k, v in counts.items()},
        "raw_checked": sum(d.raw_collision is not None for d in ds),
        "raw_collision_rate": _rate([d.raw_collision for d in ds]),
        "raw_closure_drift_rate": _rate([d.raw_closure for d in ds]),
        "raw_drop_rate": _rate([d.raw_drop for d in ds]),
        "executed_decisions": len(ran),
        "executed_collision_rate": _rate([d.executed_collision for d in ran]),
        "executed_closure_drift_rate": _rate([d.executed_closure for d in ran]),
        "executed_collisions": sum(d.executed_collision for d in ran),
        "executed_drop_rate": _rate([d.executed_drop for d in ran]),
        "executed_drops": sum(d.executed_drop for d in ran),
        # what the world did: an object fell farther than release_drop (e.g. let go into a grasp the
        # checker saw and the world did not make)
        "world_drops": sum(getattr(d, "world_drop", False) for d in ran),
        # the checker's allowed touch before a grasp (CheckConfig.grasp_approach_depth): not a collision
        "executed_touch_mm_max": max((getattr(d, "executed_touch_mm", 0.0) for d in ran), default=0.0),
        # executed paths that started in a shallow contact and left it (collision group start_contact)
        "executed_start_contacts": sum(getattr(d, "executed_start_contact_mm", 0.0) > 0 for d in ran),
        "executed_start_contact_mm_max": max((getattr(d, "executed_start_contact_mm", 0.0) for d in ran), default=0.0),
        "policy_ms_mean": _mean([d.policy_ms for d in ds]),
        "observe_ms_mean": _mean([d.observe_ms for d in ds]),
        "planning_ms_mean": _mean([d.planning_ms for d in ds]),
        "episode_s_mean": _mean([r.time_s for r in results]),
    }


def fmt(v, pct: bool = False) -> str:
    if v is None:
        return "-"
    return f"{100 * v:.1f}%" if pct else f"{v:.0f}"


def _infeasible_share(m: dict) -> float | None:
    sh = m["outcome_shares"]
    return None if sh["infeasible"] is None else sh["infeasible"] + sh["rejected"]


@dataclass(frozen=True)
class Column:
    """One column of :func:`table`: header, width, what it is (the legend), its cell."""

    header: str
    width: int
    meaning: str
    cell: Callable[[str, dict], str]


def _pct(key: str) -> Callable[[str, dict], str]:
    return lambda _name, m: fmt(m.get(key), True)


def _share(outcome: str) -> Callable[[str, dict], str]:
    return lambda _name, m: fmt(m["outcome_shares"][outcome], True)


COLUMNS = (
    Column("run", -28, "task/mode (mode: executor, or ik_only with --no-executor)", lambda name, _m: name),
    Column("succ", 7, "% of episodes that reached the task's success", _pct("success_rate")),
    Column("eps", 4, "episodes run", lambda _n, m: str(m["episodes"])),
    Column("dec", 4, "decisions: proposals asked of the policy, over all episodes", lambda _n, m: str(m["decisions"])),
    Column("unch", 6, "% of decisions planned `unchanged` (the proposal passed the checks as it was)",
           _share("unchanged")),
    Column("proj", 6, "% of decisions planned `projected` (the QP moved it onto a feasible path)", _share("projected")),
    Column("repl", 6, "% of decisions planned `replanned` (the OMPL fallback)", _share("replanned")),
    Column("infs", 6, "% of decisions that executed nothing: plan `infeasible`, or rejected as bad input "
           "(unch + proj + repl + infs = 100%; all four 0% with --no-executor)",
           lambda _n, m: fmt(_infeasible_share(m), True)),
    Column("rawcol", 7, "% of raw proposals (the proposal's own IK path, checked) that collide: what would run "
           "without the executor", _pct("raw_collision_rate")),
    Column("rawclo", 7, "% of raw proposals whose RoTri closure drifts (a rigid grasp does not stay rigid)",
           _pct("raw_closure_drift_rate")),
    Column("rawdrp", 7, "% of raw proposals that let go of an object in mid-air (check release_support)",
           _pct("raw_drop_rate")),
    Column("execol", 7, "% of executed decisions whose path collides (the checker on what ran)",
           _pct("executed_collision_rate")),
    Column("execlo", 7, "% of executed decisions in which a bimanual hold broke in the world",
           _pct("executed_closure_drift_rate")),
    Column("exedrp", 7, "% of executed decisions whose path lets go of an object in mid-air (the checker's view)",
           _pct("executed_drop_rate")),
    Column("wdrops", 6, "executed decisions in which the world let an object fall farther than release_drop "
           "(CheckConfig, 3 cm by default)", lambda _n, m: fmt(m.get("world_drops"))),
    Column("pol ms", 7, "mean policy time per decision [ms]", lambda _n, m: fmt(m["policy_ms_mean"])),
    Column("plan ms", 8, "mean planning time per decision [ms] (the executor, or IK and timing)",
           lambda _n, m: fmt(m["planning_ms_mean"])),
)


def _cell(text: str, width: int) -> str:
    return f"{text:<{-width}}" if width < 0 else f"{text:>{width}}"


def table(rows: dict[str, dict]) -> str:
    """A fixed-width table, one row per (task / mode) key of ``rows`` (:func:`summarize` dicts).

    Columns (:data:`COLUMNS`; :func:`legend` prints the same under the table):

    - ``run``: task/mode (mode: ``executor``, or ``ik_only`` with ``--no-executor``).
    - ``succ``: % of episodes that reached the task's success.
    - ``eps``: episodes run.
    - ``dec``: decisions, the proposals asked of the policy, over all episodes.
    - ``unch``, ``proj``, ``repl``: % of decisions planned ``unchanged`` (the proposal passed
      the checks as it was), ``projected`` (the QP moved it onto a feasible path),
      ``replanned`` (the OMPL fallback).
    - ``infs``: % of decisions that executed nothing: plan ``infeasible``, or rejected as bad
      input. The four outcome columns add up to 100 %; with ``--no-executor`` all four are 0 %.
    - ``rawcol``, ``rawclo``, ``rawdrp``: % of raw proposals (the proposal's own IK path,
      checked; over the decisions that have one) that collide, whose RoTri closure drifts (a
      rigid grasp does not stay rigid), that let go of an object in mid-air (check
      ``release_support``): what would run without the executor.
    - ``execol``, ``exedrp``: % of executed decisions (those that ran something) whose path
      collides, lets go of an object in mid-air: the checker on what ran.
    - ``execlo``: % of executed decisions in which a bimanual hold broke in the world.
    - ``wdrops``: executed decisions in which the world let an object fall farther than
      ``release_drop`` (CheckConfig, 3 cm by default): the world's view of drops.
    - ``pol ms``, ``plan ms``: mean policy and planning (the executor, or IK and timing) time
      per decision [ms].

    "-" marks a rate with no decision to count.
    """
    head = " ".join(_cell(c.header, c.width) for c in COLUMNS)
    lines = [head, "-" * len(head)]
    for name, m in rows.items():
        lines.append(" ".join(_cell(c.cell(name, m), c.width) for c in COLUMNS))
    return "\n".join(lines)


def legend(width: int = 100) -> str:
    """What each column of :func:`table` is: one entry per column, wrapped to ``width``."""
    w = max(len(c.header) for c in COLUMNS)
    lines = []
    for c in COLUMNS:
        lines += textwrap.wrap(c.meaning, width, initial_indent=f"  {c.header:<{w}}  ",
                               subsequent_indent=" " * (w + 4))
    return "\n".join([*lines, f"  {'-':<{w}}  no decision to count"])


def write_results(path: str | Path, meta: dict, summary: dict, results: list[EpisodeResult]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"format": "rotri-eval/1", **meta, "metrics": summary,
                                "episodes": [r.to_dict() for r in results]}, indent=1, default=float))
    return path
