"""A small pool of planning processes, each of which can be killed and replaced on its own.

Each worker is a spawned process (:func:`rotri_exec.service.worker.worker_main`) with its
own Executor, reached over a pipe. A thread of the server process drives it: it sends one
job, then waits for whichever comes first of the answer, the process's death, the job's
kill time and the memory limit. A worker still running at its kill time, or above the
memory limit, is killed and a fresh one started in its place; every job has its own
future, so a late answer can never reach another request. Requests wait for a free worker
(:meth:`WorkerPool.acquire`) in the event loop; health reads :meth:`WorkerPool.counts`.
"""

from __future__ import annotations

import asyncio
import atexit
import importlib
import logging
import multiprocessing
import os
import queue
import signal
import threading
import time
from dataclasses import dataclass, field
from multiprocessing.connection import wait as mp_wait

log = logging.getLogger(__name__)

STARTING, IDLE, BUSY, STOPPED = "starting", "idle", "busy", "stopped"
POLL_S = 0.25  # how often a waiting worker thread looks at memory, liveness and shutdown
# the planning process's module: it loads the Executor and its kernels, so only the spawned
# process imports it (by name, in planning_process); the server process stays small and starts fast
WORKER_MODULE = "rotri_exec.service.worker"


def planning_process(*args) -> None:
    """The spawned process's target: :func:`rotri_exec.service.worker.worker_main` (``args``
    are its arguments). Ctrl-C reaches the whole process group and the server ends its workers
    itself, so it is ignored from the start (the worker module takes seconds to load)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    importlib.import_module(WORKER_MODULE).worker_main(*args)


class WorkerLost(RuntimeError):
    """A job got no answer from its worker.

    Attributes:
        why: ``"died"`` (the process ended: a crash, the kernel's OOM killer), ``"late"``
            (killed at the job's kill time), ``"memory"`` (killed above the memory limit) or
            ``"shutdown"``.
    """

    def __init__(self, why: str, message: str):
        super().__init__(message)
        self.why = why


@dataclass
class Job:
    kind: str
    payload: dict
    budget_s: float
    kill_at: float  # time.monotonic() past which the worker is killed
    loop: asyncio.AbstractEventLoop
    future: asyncio.Future
    abandoned: bool = False  # nobody waits for the answer any more (answered budget_exceeded)
    started: float = field(default_factory=time.monotonic)

    def settle(self, result=None, error: BaseException | None = None) -> None:
        def apply():
            if self.future.done():
                return
            if error is not None:
                self.future.set_exception(error)
            else:
                self.future.set_result(result)
        try:
            self.loop.call_soon_threadsafe(apply)
        except RuntimeError:  # the event loop is closed: the server is gone
            pass


def rss_mb(pid: int) -> float:
    """Resident memory of a process [MiB] (0 where it cannot be read)."""
    try:
        with open(f"/proc/{pid}/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


class _Worker:
    def __init__(self, pool: WorkerPool, index: int):
        self.pool = pool
        self.index = index
        self.state = STARTING
        self.lock = threading.Lock()
        self.jobs: queue.Queue = queue.Queue()
        self.proc = None
        self.conn = None
        self.job: Job | None = None
        self._counted = False  # this process's replacement is already counted in pool.restarts
        self.thread = threading.Thread(target=self._run, name=f"rotri-worker-{index}", daemon=True)

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    # ---- the driving thread ---------------------------------------------------------
    def _run(self) -> None:
        backoff = 1.0
        try:
            while not self.pool.closing:
                if not self._start():
                    self._reap("failed")
                    if self.index not in self.pool._ever_ready:
                        return  # the first start failed: the pool refuses to start
                    # a replacement failed to start: try again, less and less often
                    time.sleep(backoff)
                    backoff = min(30.0, 2 * backoff)
                    continue
                backoff = 1.0
                why = self._serve()
                self._reap(why)
        finally:
            self._reap("shutdown")
            with self.lock:
                self.state = STOPPED

    def _start(self) -> bool:
        ctx = multiprocessing.get_context("spawn")
        parent, child = ctx.Pipe(duplex=True)
        p = self.pool
        proc = ctx.Process(target=planning_process, args=(child, p.config_path, p.max_steps, os.getpid(), p.warm),
                           name=f"rotri-planner-{self.index}", daemon=True)
        with self.lock:
            self.state = STARTING
            self.proc, self.conn = proc, parent
        proc.start()
        child.close()
        while True:
            ready = mp_wait([parent, proc.sentinel], timeout=POLL_S)
            if self.pool.closing:
                return False
            if parent in ready:
                try:
                    kind, info = parent.recv()
                except (EOFError, OSError):
                    kind, info = "error", f"exit code {proc.exitcode}"
                break
            if proc.sentinel in ready:
                kind, info = "error", f"exit code {proc.exitcode}"
                break
        if kind != "ready":
            log.error("planning worker %d failed to start: %s", self.index, info)
            self.pool._failed(self, info)
            return False
        log.info("planning worker %d ready (pid %d)", self.index, proc.pid)
        self._idle()
        self.pool._started(self)
        return True

    def _idle(self) -> None:
        with self.lock:
            self.job = None
            if not self.jobs.empty():  # claimed while it was being replaced: that job comes next
                self.state = BUSY
                return
            self.state = IDLE
        self.pool._release(self)

    def _serve(self) -> str:
        """Jobs until the process must go: why (``died``, ``late``, ``memory``, ``shutdown``)."""
        while True:
            try:
                job = self.jobs.get(timeout=POLL_S)
            except queue.Empty:
                if self.pool.closing:
                    return "shutdown"
                if not self.proc.is_alive():
                    return "died"
                continue
            if job is None:
                return "shutdown"
            try:
                self.conn.send((job.kind, job.payload, job.budget_s))
            except (OSError, ValueError):
                job.settle(error=WorkerLost("died", "a planning worker died; it was restarted: retry"))
                return "died"
            why = self._await(job)
            if why != "ok":
                return why

    def _await(self, job: Job) -> str:
        limit = self.pool.memory_mb
        while True:
            left = job.kill_at - time.monotonic()
            if left <= 0:
                log.warning("planning worker %d still running %.1f s after its %s job began: killed and "
                            "replaced", self.index, time.monotonic() - job.started, job.kind)
                self._kill()
                job.settle(error=WorkerLost("late", "the worker outlasted the budget"))
                return "late"
            ready = mp_wait([self.conn, self.proc.sentinel], timeout=min(left, POLL_S))
            if self.conn in ready:
                try:
                    result = self.conn.recv()
                except (EOFError, OSError):
                    ready = [self.proc.sentinel]
                else:
                    if job.abandoned:
                        log.info("planning worker %d answered after its request was answered: discarded",
                                 self.index)
                    self._idle()  # free before the answer is seen, so health never lags behind it
                    job.settle(result)
                    return "ok"
            if self.proc.sentinel in ready or not self.proc.is_alive():
                log.error("planning worker %d died during a %s job (exit code %s); restarting it", self.index,
                          job.kind, self.proc.exitcode)
                self._kill()
                job.settle(error=WorkerLost("died", "a planning worker died; it was restarted: retry"))
                return "died"
            if self.pool.closing:
                job.settle(error=WorkerLost("shutdown", "the service is shutting down"))
                return "shutdown"
            if limit and rss_mb(self.proc.pid) > limit:
                log.warning("planning worker %d above %d MiB during a %s job: killed and replaced", self.index,
                            limit, job.kind)
                self._kill()
                job.settle(error=WorkerLost("memory", f"the plan exceeded the worker memory limit of {limit} MiB"))
                return "memory"

    def _kill(self) -> None:
        """End the process now (it is replaced): before its job is settled, so that whoever
        waits for the job sees the pool as it is after the kill."""
        proc = self.proc
        with self.lock:
            self.state = STARTING
        if proc.is_alive():
            proc.kill()
            proc.join(2.0)
        if not self._counted:
            self._counted = True
            self.pool.restarts += 1

    def _reap(self, why: str) -> None:
        proc, conn = self.proc, self.conn
        if proc is None:
            return
        with self.lock:
            self.state = STARTING if not self.pool.closing else STOPPED
            self.job = None
        if why == "shutdown" and proc.is_alive() and conn is not None:
            try:
                conn.send(None)  # an idle worker ends by itself
            except (OSError, ValueError):
                pass
            proc.join(0.5)
        if proc.is_alive():
            proc.terminate()
            proc.join(1.0)
        if proc.is_alive():
            proc.kill()
            proc.join(2.0)
        if conn is not None:
            conn.close()
        self.proc = self.conn = None
        if why not in ("shutdown", "failed") and not self._counted:
            self.pool.restarts += 1
        self._counted = False

    # ---- called from the event loop ---------------------------------------------------
    def claim(self) -> bool:
        with self.lock:
            if self.state == IDLE and self.proc is not None:
                self.state = BUSY
                return True
            return False


class WorkerPool:
    """``workers`` planning processes. Use from one asyncio event loop:
    ``await start()``, ``await acquire(timeout)``, ``submit(...)``, ``close()``."""

    def __init__(self, workers: int, config_path: str | None = None, max_steps: int = 2000,
                 memory_mb: int | None = None, warm: bool = True):
        self.n = workers
        self.config_path = config_path
        self.max_steps = max_steps
        self.memory_mb = memory_mb
        self.warm = warm
        self.closing = False
        self.restarts = 0
        self.waiting = 0
        self.workers = [_Worker(self, i) for i in range(workers)]
        self._loop: asyncio.AbstractEventLoop | None = None
        self._free: asyncio.Queue | None = None
        self._ever_ready: set[int] = set()
        self._failure: str | None = None
        atexit.register(self.close)

    async def start(self, timeout: float = 600.0) -> None:
        """Start every worker and wait until each has been ready once."""
        self._loop = asyncio.get_running_loop()
        self._free = asyncio.Queue()
        for w in self.workers:
            w.thread.start()
        t_end = time.monotonic() + timeout
        while len(self._ever_ready) < self.n:
            if self._failure is not None:
                raise RuntimeError(f"a planning worker failed to start: {self._failure}")
            if time.monotonic() > t_end:
                raise RuntimeError(f"the planning workers did not start within {timeout:.0f} s")
            await asyncio.sleep(0.05)

    def _started(self, w: _Worker) -> None:
        self._ever_ready.add(w.index)

    def _failed(self, w: _Worker, info: str) -> None:
        self._failure = info

    def _release(self, w: _Worker) -> None:
        if self._loop is None:
            return
        try:
            self._loop.call_soon_threadsafe(self._free.put_nowait, w)
        except RuntimeError:
            pass

    async def acquire(self, timeout: float) -> _Worker:
        """A free worker, claimed for one job. Raises asyncio.TimeoutError after ``timeout`` s."""
        t_end = time.monotonic() + timeout
        self.waiting += 1
        try:
            while True:
                left = t_end - time.monotonic()
                if left <= 0:
                    raise asyncio.TimeoutError
                w = await asyncio.wait_for(self._free.get(), left)
                if w.claim():  # a stale entry (the worker died idle, or is busy again) is skipped
                    return w
        finally:
            self.waiting -= 1

    def submit(self, w: _Worker, kind: str, payload: dict, budget_s: float, kill_at: float) -> Job:
        job = Job(kind, payload, budget_s, kill_at, self._loop, self._loop.create_future())
        w.job = job
        w.jobs.put(job)
        return job

    def counts(self) -> dict:
        states = [w.state for w in self.workers]
        return {"workers": self.n, "busy": states.count(BUSY), "idle": states.count(IDLE),
                "starting": states.count(STARTING), "waiting": self.waiting, "restarts": self.restarts}

    def pids(self) -> list[int]:
        return [w.pid for w in self.workers if w.pid is not None]

    def close(self, timeout: float = 5.0) -> None:
        """End every worker process (idle ones are asked, busy ones terminated, then killed)."""
        if self.closing:
            return
        self.closing = True
        for w in self.workers:
            w.jobs.put(None)
        t_end = time.monotonic() + timeout
        for w in self.workers:
            if w.thread.is_alive():
                w.thread.join(max(0.1, t_end - time.monotonic()))
        for w in self.workers:  # a thread that did not finish in time: end its process here
            proc = w.proc
            if proc is not None and proc.is_alive():
                proc.kill()
                proc.join(1.0)
        atexit.unregister(self.close)
