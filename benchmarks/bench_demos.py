"""Demonstration generation: episodes per second per task on one core.

For each task, N seeded episodes are generated in this process (one core: BLAS/OpenMP
threads pinned to 1) and written as HDF5 to a temporary folder, with the default
recording (3 cameras at 128 x 128, observations at the first step and every keypose).
Figure: episodes/s with the project's Executor planning the segments. Baseline, same run:
the plain chain (IK + TOPPRA + checks, no projection / fallback / final check).
Breakdown: expert rollout (planning + world) vs rendering + writing.
Goal: 100 episodes of any task in under 5 minutes (>= 0.33 episodes/s).

Usage: python benchmarks/bench_demos.py [--episodes 5] [--tasks lift_tray handover_item ...]
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import row

from rotri_exec.tasks import dataset, expert
from rotri_exec.tasks.registry import task_names


def measure(task: str, n: int, backend: str, out: str) -> tuple[float, float, int]:
    """(episodes/s, share of time in the rollout, successes) for n episodes after one warm-up."""
    cfg = dataset.GenerateConfig(backend=backend)
    dataset.episode(task, 1000, None, cfg)  # warm-up: model, planner, numba kernels
    spent = {"roll": 0.0}
    original = expert.run_expert

    def timed(*a, **k):
        t0 = time.perf_counter()
        r = original(*a, **k)
        spent["roll"] += time.perf_counter() - t0
        return r

    expert.run_expert = timed
    try:
        t0 = time.perf_counter()
        ok = sum(dataset.episode(task, s, out, cfg).success for s in range(n))
        wall = time.perf_counter() - t0
    finally:
        expert.run_expert = original
    return n / wall, spent["roll"] / wall, ok


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=5)
    ap.add_argument("--tasks", nargs="*", default=list(task_names()))
    args = ap.parse_args()
    print(f"Demo generation, {args.episodes} episodes per task, one process, one thread "
          f"(2 shared cores: figures are noisy; baseline measured in the same run)")
    with tempfile.TemporaryDirectory() as tmp:
        for task in args.tasks:
            eps, roll, ok = measure(task, args.episodes, "executor", tmp)
            eps_b, _, ok_b = measure(task, args.episodes, "chain", tmp)
            row(f"{task}: executor-planned", f"{eps:.2f} ep/s",
                f"100 episodes in {100 / eps / 60:.1f} min; rollout {100 * roll:.0f}% of the time; "
                f"{ok}/{args.episodes} succeeded")
            row(f"{task}: baseline IK+TOPPRA+checks chain", f"{eps_b:.2f} ep/s",
                f"100 episodes in {100 / eps_b / 60:.1f} min; {ok_b}/{args.episodes} succeeded")
    row("goal", ">= 0.33 ep/s", "100 episodes of any task in < 5 min on this machine")


if __name__ == "__main__":
    main()
