"""Helpers shared by the benchmark scripts (timing and printing)."""

from __future__ import annotations

import statistics
import time


def samples_ms(fn, runs: int = 50, warmup: int = 3, clock=time.perf_counter) -> list[float]:
    """``runs`` timings of fn() in milliseconds on ``clock`` (wall time by default;
    ``time.process_time`` for this process's CPU time), after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(runs):
        t0 = clock()
        fn()
        ts.append(1e3 * (clock() - t0))
    return ts


def median_ms(fn, runs: int = 50, warmup: int = 3) -> tuple[float, float]:
    """Median and p95 wall time of fn() in milliseconds."""
    ts = sorted(samples_ms(fn, runs, warmup))
    return statistics.median(ts), ts[min(len(ts) - 1, int(0.95 * len(ts)))]


def cpu_ms(fn, runs: int = 30, warmup: int = 3) -> float:
    """Median process CPU time of fn() [ms]: less sensitive than wall time to the other
    processes competing for the cores."""
    return statistics.median(samples_ms(fn, runs, warmup, time.process_time))


def row(name: str, value: str, note: str = "") -> None:
    print(f"  {name:<48s} {value:>16s}  {note}")
