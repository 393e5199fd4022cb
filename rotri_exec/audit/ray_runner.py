"""The audit on a Ray cluster (optional extra: ``pip install "ray==2.60.*"``).

One actor per worker holds an :class:`~rotri_exec.audit.episode.EpisodeAuditor` (model
and checker built once, when the actor starts); chunks of episode handles go to the actors round-robin with at
most two chunks in flight per actor, and results stream back as they finish. The actors
read the episode files themselves, so on a multi-node cluster the paths must be visible
to every node (a shared file system).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from itertools import islice

from rotri_exec.audit.chunks import chunks
from rotri_exec.audit.episode import AuditConfig, EpisodeAuditor
from rotri_exec.exceptions import ConfigError

log = logging.getLogger(__name__)


def _import_ray():
    try:
        import ray  # optional extra (rotri-exec[ray])
    except ImportError:
        raise ConfigError('--ray needs Ray: pip install "ray==2.60.*"') from None
    return ray


def ray_results(refs: Iterator, config: AuditConfig, address: str, workers: int, chunk: int,
                checker_factory=None, on_ready=None) -> Iterator[dict]:
    """Audit ``refs`` on Ray; yields result dicts in completion order.

    Args:
        address: a cluster address, ``auto``, or ``local`` (start a local Ray with
            ``workers`` CPUs, shut down afterwards).
        workers: number of actors.
        on_ready: called once every actor has built its model and checker (and loaded the
            compiled kernels), before the first chunk is sent: what came before is start-up.
    """
    ray = _import_ray()

    started_here = False
    if not ray.is_initialized():
        kw = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.WARNING}
        if address == "local":
            ray.init(num_cpus=workers, **kw)
        else:
            ray.init(address=address, **kw)
        started_here = True
    try:
        @ray.remote(num_cpus=1)
        class AuditActor:
            def __init__(self, cfg, factory):
                # the model, checker and IK of the default scene (and the checker's compiled
                # kernel) are built here, once per actor, not inside the first episode
                self.auditor = EpisodeAuditor(cfg, factory)
                if not cfg.plan:  # (a plan audit's executor process starts with its first episode)
                    self.auditor.tools(None)

            def ready(self) -> bool:
                return True

            def audit(self, refs):
                return [self.auditor.audit(r).to_dict(series=False) for r in refs]

        actors = [AuditActor.remote(config, checker_factory) for _ in range(workers)]
        ray.get([a.ready.remote() for a in actors])
        if on_ready is not None:
            on_ready()
        work = chunks(refs, chunk)
        pending = {}
        for k, c in enumerate(islice(work, 2 * workers)):
            pending[actors[k % workers].audit.remote(c)] = k % workers
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                actor = pending.pop(ref)
                yield from ray.get(ref)
                nxt = next(work, None)
                if nxt is not None:
                    pending[actors[actor].audit.remote(nxt)] = actor
        for a in actors:
            ray.kill(a)
    finally:
        if started_here:
            ray.shutdown()
