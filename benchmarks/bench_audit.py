"""Audit throughput: episodes per second for 200-step episodes, 1 worker vs 2 workers vs Ray.

Check-only audits (no --plan) of a generated dataset (rotri_exec.audit.synthetic: smooth
joint paths, a bimanual hold, planted faults, unreadable files) of N episodes with
T = 200 steps at 20 Hz. Baseline: the same audit with 1 worker in this process, in the
same run. Goal: >= 100 episodes/s per core for check-only audits, and near-linear
speed-up with workers (Ray local with 2 actors >= 1.6x the inline worker). The rates and
speed-ups are those once the workers are ready (RunStats.steady_episodes_per_s: Ray's start
and each actor's model, checker and kernels excluded); the rate with the start-up and the
start-up itself are printed beside them. The per-episode CPU time (sum of the auditor's own
stage timings) gives the per-core rate. This machine's 2 cores are shared
with other engineers: figures are noisy.

Usage: .venv/bin/python benchmarks/bench_audit.py [N]
"""

from __future__ import annotations

import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import row

from rotri_exec.audit import AuditConfig, AuditRunner
from rotri_exec.audit.episode import EpisodeAuditor
from rotri_exec.audit.report import build_report
from rotri_exec.audit.synthetic import Generator
from rotri_exec.episodes import write_episode
from rotri_exec.model import DualArmModel


def make_dataset(root: Path, n: int, T: int = 200) -> None:
    model = DualArmModel.load()
    gen = Generator(model, T=T)
    base = Path(root)
    gen.write(base / "faults", n_clean=2)  # 11 mixed episodes
    k = 0
    while k < n - 11:
        write_episode(base / f"clean_{k:05d}.h5", gen.clean(k))
        k += 1


def checker_name(factory) -> str:
    return "rotri_exec.checks.FeasibilityChecker" if factory is None else repr(factory)


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    factory = None  # the real checker (rotri_exec.checks.FeasibilityChecker)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        make_dataset(tmp / "data", n)
        gen_s = time.perf_counter() - t0
        # warm-up: imports and the checker's numba JIT in this process (the inline baseline
        # then measures steady state; pool workers and Ray actors pay their own start-up)
        AuditRunner(AuditConfig(), progress=False, checker_factory=factory).run(
            sorted((tmp / "data").glob("clean_*.h5"))[:2], tmp / "warmup")
        runs = []
        for name, kw in (("1 worker (inline)  [baseline]", dict(workers=1)),
                         ("2 worker processes", dict(workers=2)),
                         ("Ray, local, 2 actors", dict(workers=2, ray_address="local"))):
            try:
                stats = AuditRunner(AuditConfig(), progress=False, checker_factory=factory, chunk=4, **kw).run(
                    [tmp / "data"], tmp / f"out_{len(runs)}")
            except Exception as exc:  # e.g. Ray not installed
                row(name, "n/a", f"{type(exc).__name__}: {exc}")
                continue
            cpu_ms = sum(stats.timings_ms.values()) / max(stats.audited, 1)
            runs.append((name, stats, cpu_ms))
    print(f"Audit throughput, {n} episodes x 200 steps at 20 Hz, check-only; checker: {checker_name(factory)}")
    print(f"  (dataset generated in {gen_s:.1f} s; 2 shared cores, noisy)")
    base = runs[0][1].steady_episodes_per_s if runs else 0.0
    for name, stats, cpu_ms in runs:
        stages = ", ".join(f"{k} {v / stats.audited:.2f}" for k, v in sorted(stats.timings_ms.items()))
        row(name, f"{stats.steady_episodes_per_s:.1f} ep/s",
            f"speed-up x{stats.steady_episodes_per_s / base:.2f} (workers ready); with start-up "
            f"{stats.episodes_per_s:.1f} ep/s (wall {stats.wall_s:.2f} s, start-up {stats.startup_s:.2f} s); "
            f"CPU {cpu_ms:.2f} ms/ep = {1e3 / cpu_ms:.0f} ep/s per core ({stages} ms/ep)")
    row("goal", ">= 100 ep/s/core", "Ray local, 2 actors >= 1.6x the inline worker (workers ready)")
    print("Memory of an inline audit (tracemalloc peak of Python allocations, report building included)")
    for m_eps, peak, base_peak in memory_rows(factory, sizes=(20, 80)):
        row(f"{m_eps} episodes", f"{peak / 1e6:.2f} MB", f"model + checker alone: {base_peak / 1e6:.2f} MB")
    row("goal", "flat", "does not grow with the number of episodes")


def memory_rows(factory, sizes=(20, 80)):
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        model = DualArmModel.load()
        gen = Generator(model, T=200)
        ep = gen.clean(0)
        (tmp / "data").mkdir()
        for k in range(max(sizes)):
            write_episode(tmp / "data" / f"e{k:05d}.h5", ep)
        AuditRunner(AuditConfig(), progress=False, checker_factory=factory).run(
            sorted((tmp / "data").glob("*.h5"))[:2], tmp / "warmup")  # imports, JIT
        build_report(tmp / "warmup", meshcat=False, worst_k=0)  # the first figures (font cache)
        for n in sizes:
            paths = sorted((tmp / "data").glob("*.h5"))[:n]
            auditor = EpisodeAuditor(checker_factory=factory)
            tracemalloc.start()
            auditor.tools(None)
            base_peak = tracemalloc.get_traced_memory()[1]
            AuditRunner(AuditConfig(), progress=False, checker_factory=factory).run(paths, tmp / f"m{n}")
            build_report(tmp / f"m{n}", auditor=auditor, meshcat=False, worst_k=0)
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            out.append((n, peak, base_peak))
    return out


if __name__ == "__main__":
    main()
