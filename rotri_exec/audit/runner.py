"""Run an audit over many episodes: in process, on a local process pool, or on Ray.

``AuditRunner(config, workers=N, ray_address=None).run(paths, out_dir)`` lists the
episodes lazily, skips those already in ``out_dir/results.jsonl`` (resume), sends the
rest in small chunks to the workers with a bounded number in flight, and appends each
result to disk as it arrives: memory does not grow with the number of episodes. Each
worker loads its episodes itself (only the small :class:`~rotri_exec.episodes.EpisodeRef`
travels). Results are written in completion order; the report sorts them.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import sys
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path

from tqdm import tqdm

from rotri_exec import episodes
from rotri_exec.audit.chunks import chunks
from rotri_exec.audit.episode import AuditConfig, EpisodeAuditor
from rotri_exec.audit.ray_runner import ray_results
from rotri_exec.audit.state import ResultStore
from rotri_exec.validation import require

log = logging.getLogger(__name__)

_AUDITOR: EpisodeAuditor | None = None  # one per worker process


def _init_worker(config: AuditConfig, checker_factory) -> None:
    """Keep an auditor inherited through fork (already warm), else build one."""
    global _AUDITOR
    if _AUDITOR is None or _AUDITOR.config != config:
        _AUDITOR = EpisodeAuditor(config, checker_factory)
    else:
        _AUDITOR.forked()


def _audit_chunk(refs: list[episodes.EpisodeRef]) -> list[dict]:
    return [_AUDITOR.audit(r).to_dict(series=False) for r in refs]


@dataclass
class RunStats:
    """What one run did (the report has the findings)."""

    total: int = 0  # episodes listed
    resumed: int = 0  # already done before this run
    audited: int = 0  # audited in this run
    wall_s: float = 0.0
    backend: str = "local"
    workers: int = 1
    timings_ms: dict = field(default_factory=dict)
    startup_s: float = 0.0  # of wall_s: until the workers were ready (Ray start, actors' models and checkers)

    @property
    def episodes_per_s(self) -> float:
        return self.audited / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def steady_episodes_per_s(self) -> float:
        """Episodes per second once the workers were ready (start-up excluded)."""
        busy = self.wall_s - self.startup_s
        return self.audited / busy if busy > 0 else 0.0


class AuditRunner:
    """Audits episodes in parallel and streams the results to a report folder.

    Args:
        config: the audit configuration.
        workers: local worker processes (1: in this process).
        ray_address: a Ray cluster address (``auto``, ``ray://host:port``, ``host:port``)
            or ``local`` to start a local Ray; None: local processes.
        chunk: episodes per task.
        progress: show a tqdm progress bar on stderr.
        checker_factory: see :class:`EpisodeAuditor` (must be picklable for workers).
        limit: stop after auditing this many episodes in this run (None: all); used to
            interrupt runs deliberately (tests, budgets).
    """

    def __init__(self, config: AuditConfig | None = None, workers: int = 1, ray_address: str | None = None,
                 chunk: int = 4, progress: bool = True, checker_factory=None, limit: int | None = None):
        self.config = config or AuditConfig()
        self.workers = workers
        self.ray_address = ray_address
        self.chunk = chunk
        require(self, at_least_one=("workers", "chunk"))
        self.progress = progress
        self.checker_factory = checker_factory
        self.limit = limit

    def run(self, paths, out_dir: str | Path, restart: bool = False) -> RunStats:
        """Audit every episode of ``paths`` into ``out_dir`` (resuming what is done)."""
        t0 = time.perf_counter()
        total = sum(1 for _ in episodes.list_refs(paths))  # cheap: names only
        stats = RunStats(total=total, workers=self.workers,
                         backend="ray" if self.ray_address else ("local" if self.workers > 1 else "inline"))
        with ResultStore(out_dir, self.config.to_dict(), restart=restart) as store:
            stats.resumed = store.n_resumed
            todo = (r for r in episodes.list_refs(paths) if r.id not in store.done)
            if self.limit is not None:
                todo = islice(todo, self.limit)
            bar = _progress(total, store.n_resumed, self.progress)
            try:
                def ready():
                    stats.startup_s = time.perf_counter() - t0

                for result in self._results(todo, ready):
                    store.append(result)
                    stats.audited += 1
                    for k, v in result.get("timings_ms", {}).items():
                        stats.timings_ms[k] = stats.timings_ms.get(k, 0.0) + v
                    bar.update(1)
            finally:
                bar.close()
        stats.wall_s = time.perf_counter() - t0
        return stats

    def _results(self, refs: Iterator[episodes.EpisodeRef], on_ready=None) -> Iterator[dict]:
        if self.ray_address:
            yield from ray_results(refs, self.config, self.ray_address, self.workers, self.chunk,
                                   self.checker_factory, on_ready)
        elif self.workers == 1:
            auditor = EpisodeAuditor(self.config, self.checker_factory)
            if not self.config.plan:  # the default scene's model and checker, before the first episode
                auditor.tools(None)
            if on_ready is not None:
                on_ready()
            for r in refs:
                yield auditor.audit(r).to_dict(series=False)
        else:
            yield from self._pool_results(refs, on_ready)

    def _pool_results(self, refs: Iterator[episodes.EpisodeRef], on_ready=None) -> Iterator[dict]:
        global _AUDITOR
        fork = sys.platform.startswith("linux")
        work = chunks(refs, self.chunk)
        if fork:
            # audit the first chunk here: models, checker and its JIT are then warm in
            # this process, and every forked worker inherits them instead of rebuilding
            _AUDITOR = EpisodeAuditor(self.config, self.checker_factory)
            if not self.config.plan:
                _AUDITOR.tools(None)
            if on_ready is not None:
                on_ready()
            first = next(work, None)
            if first is None:
                return
            yield from _audit_chunk(first)
        ctx = mp.get_context("fork" if fork else None)
        max_in_flight = 2 * self.workers
        try:
            with ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_init_worker,
                                     initargs=(self.config, self.checker_factory)) as pool:
                pending = {pool.submit(_audit_chunk, c) for c in islice(work, max_in_flight)}
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        yield from fut.result()
                        nxt = next(work, None)
                        if nxt is not None:
                            pending.add(pool.submit(_audit_chunk, nxt))
        finally:
            _AUDITOR = None


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


def _progress(total: int, initial: int, enabled: bool):
    if not enabled:
        return _NoBar()
    return tqdm(total=total, initial=initial, unit="ep", desc="audit", file=sys.stderr, dynamic_ncols=True)
