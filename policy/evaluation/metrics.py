"""Per-task metrics of closed-loop episodes, the results JSON and the stdout table.

Rates are over decisions that have the quantity: ``raw_*`` over decisions whose raw IK
path was checked (an unreachable or rejected proposal has none; ``raw_drop``: the path lets
go of an object in mid-air, check ``release_support``); ``executed_*`` over
decisions that executed something (the checker's view of the executed path); ``world_drops``:
executed decisions in which the world let an object fall farther than ``release_drop``. Outcome shares are over all decisions and add up to 1.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from policy.evaluation.loop import EpisodeResult, Outcome


def _rate(flags: list) -> float | None:
    v = [bool(f) for f in flags if f is not None]
    return (sum(v) / len(v)) if v else None


def _mean(x: list[float]) -> float | None:
    return float(np.mean(x)) if x else None


def summarize(results: list[EpisodeResult]) -> dict:
    """The metrics of one task's episodes (counts add up: see the module docstring)."""
    ds = [d for r in results for d in r.decisions]
    ran = [d for d in ds if d.executed_samples > 0]
    counts = {o.value: sum(d.outcome is o for d in ds) for o in Outcome}
    n = len(ds)
    return {
        "episodes": len(results),
        "successes": sum(r.success for r in results),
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


def table(rows: dict[str, dict]) -> str:
    """A short fixed-width table: one row per (task / mode) key."""
    head = (f"{'run':<28} {'succ':>7} {'eps':>4} {'dec':>4} {'unch':>6} {'proj':>6} {'repl':>6} {'infs':>6} "
            f"{'rawcol':>7} {'rawclo':>7} {'rawdrp':>7} {'execol':>7} {'execlo':>7} {'exedrp':>7} {'wdrops':>6} {'pol ms':>7} "
            f"{'plan ms':>8}")
    lines = [head, "-" * len(head)]
    for name, m in rows.items():
        sh = m["outcome_shares"]
        inf = None if sh["infeasible"] is None else sh["infeasible"] + sh["rejected"]
        lines.append(f"{name:<28} {fmt(m['success_rate'], True):>7} {m['episodes']:>4} {m['decisions']:>4} "
                     f"{fmt(sh['unchanged'], True):>6} {fmt(sh['projected'], True):>6} {fmt(sh['replanned'], True):>6} "
                     f"{fmt(inf, True):>6} {fmt(m['raw_collision_rate'], True):>7} "
                     f"{fmt(m['raw_closure_drift_rate'], True):>7} {fmt(m.get('raw_drop_rate'), True):>7} "
                     f"{fmt(m['executed_collision_rate'], True):>7} {fmt(m['executed_closure_drift_rate'], True):>7} "
                     f"{fmt(m.get('executed_drop_rate'), True):>7} {fmt(m.get('world_drops')):>6} {fmt(m['policy_ms_mean']):>7} "
                     f"{fmt(m['planning_ms_mean']):>8}")
    return "\n".join(lines)


def write_results(path: str | Path, meta: dict, summary: dict, results: list[EpisodeResult]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"format": "rotri-eval/1", **meta, "metrics": summary,
                                "episodes": [r.to_dict() for r in results]}, indent=1, default=float))
    return path
