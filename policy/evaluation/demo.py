"""The shipped policy on one task episode: observation -> RoTri-Diff proposal -> executor ->
simulation, decision by decision; a printable report and the meshcat HTML of the last plan.

``rotri-exec policy-demo`` (the second half of ``make demo``) prints this report::

    from policy.evaluation.demo import run_policy_demo
    report = run_policy_demo(task="lift_tray", seed=DEMO_SEED, out="out/demo")
    print(report["text"])          # its last line: "... SUCCESS" or "... FAILURE"

``DEMO_SEED`` is a held-out lift_tray seed the shipped checkpoint solves; ``FAILING_SEED`` is
one of its test seeds it fails (both in :mod:`policy.evaluation.checkpoints`).
"""

from __future__ import annotations

from pathlib import Path

from policy.evaluation.checkpoints import (
    DEMO_SEED,
    DEMO_TASK,
    FAILING_SEED,
    SHIPPED_NAME,
    checkpoint_for,
)
from policy.evaluation.loop import ClosedLoop, EvalConfig
from policy.evaluation.run import failure_html, make_policy, with_checkpoint_loop
from rotri_exec.tasks.registry import get_task

__all__ = ["DEMO_SEED", "DEMO_TASK", "FAILING_SEED", "report_lines", "run_policy_demo", "verdict"]


def verdict(res) -> str:
    """The report's last line: the episode's outcome in words."""
    word = "SUCCESS" if res.success else "FAILURE"
    return f"policy demo {res.task}, seed {res.seed}: {res.reason}: {word}"


def report_lines(res) -> list[str]:
    lines = [(f"policy demo: {res.task}, seed {res.seed}: {res.status.value} after {len(res.decisions)} decisions "
             f"({res.time_s:.1f} s): {res.reason}")]
    for k, d in enumerate(res.decisions):
        raw = "?" if d.raw_collision is None else ("collides" if d.raw_collision else "free")
        lines.append(f"  decision {k}: {d.steps} dense steps, raw proposal {raw}, executor: {d.outcome.value}, "
                     f"executed {d.executed_samples} samples, collision {'yes' if d.executed_collision else 'no'}; "
                     f"policy {d.policy_ms:.0f} ms, planning {d.planning_ms:.0f} ms"
                     + (f" ({d.reason})" if d.reason and d.outcome.value in ("infeasible", "rejected") else ""))
    return lines


def run_policy_demo(task: str = DEMO_TASK, seed: int = DEMO_SEED, checkpoint: str | Path | None = None,
                    out: str | Path | None = "out/demo", max_decisions: int | None = None,
                    checkpoint_settings: bool = True) -> dict:
    """One episode of the task's shipped (or the given) checkpoint; returns {"result", "text", "html"}.

    ``text`` ends with :func:`verdict`'s line (SUCCESS or FAILURE)."""
    checkpoint = checkpoint_for(checkpoint or SHIPPED_NAME, task)
    config = EvalConfig(max_decisions=max_decisions)
    if checkpoint_settings:  # the checkpoint's loop.json (its loop settings chosen on validation)
        config, _ = with_checkpoint_loop(config, checkpoint)
    loop = ClosedLoop(get_task(task), config=config)
    res = loop.run_episode(make_policy(checkpoint), seed)
    html = None
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        html = failure_html(loop, res, Path(out) / "policy_demo.html")
    lines = report_lines(res) + ([f"  last plan: {html}"] if html else []) + [verdict(res)]
    return {"result": res, "text": "\n".join(lines), "html": html}
