"""Helpers shared by the benchmark scripts (timing and printing)."""

from __future__ import annotations

import statistics
import time


def median_ms(fn, runs: int = 50, warmup: int = 3) -> tuple[float, float]:
    """Median and p95 wall time of fn() in milliseconds."""
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        ts.append(1e3 * (time.perf_counter() - t0))
    ts.sort()
    return statistics.median(ts), ts[min(len(ts) - 1, int(0.95 * len(ts)))]


def row(name: str, value: str, note: str = "") -> None:
    print(f"  {name:<48s} {value:>16s}  {note}")
