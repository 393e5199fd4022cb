"""The service's pool of planning processes: a late or over-memory worker is killed and replaced,
its late answer reaches nobody, and closing the pool leaves no process."""

import asyncio
import os
import time

import pytest

from rotri_exec import hostile
from rotri_exec.service.pool import WorkerLost, WorkerPool

EXAMPLE = hostile.tiny_dt(0.05)  # the bundled proposal as it ships (dt 0.05 s)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is not a live process
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


async def _job(pool, kind, payload, budget_s=30.0, kill_in=60.0):
    w = await pool.acquire(30.0)
    job = pool.submit(w, kind, payload, budget_s=budget_s, kill_at=time.monotonic() + kill_in)
    return w, await job.future


async def _scenario(memory_mb=None):
    pool = WorkerPool(1, memory_mb=memory_mb, warm=False)
    await pool.start()
    seen = set(pool.pids())
    out = {"first_pid": pool.pids()[0]}
    try:
        # a 100-step zigzag takes the planner most of a second: killed 0.2 s in
        try:
            await _job(pool, "plan", hostile.zigzag(100), kill_in=0.2)
            out["late"] = None
        except WorkerLost as exc:
            out["late"] = exc.why
        out["counts_after_kill"] = pool.counts()
        _, result = await _job(pool, "check", EXAMPLE)
        out["next"] = result
        seen |= set(pool.pids())
        out["second_pid"] = pool.pids()[0]
        out["counts"] = pool.counts()
    finally:
        pool.close()
    out["seen"] = seen
    return out


def test_a_late_worker_is_killed_and_replaced():
    out = asyncio.run(_scenario())
    assert out["late"] == "late"
    assert out["counts_after_kill"]["restarts"] == 1
    assert out["second_pid"] != out["first_pid"] and not _alive(out["first_pid"])
    assert '"rotri-report/1"' in out["next"]["text"]  # the fresh worker answers the next job
    assert out["counts"]["busy"] == 0
    time.sleep(0.2)
    assert not any(_alive(p) for p in out["seen"]), "closing the pool left a planning process"


def test_a_worker_over_the_memory_limit_is_killed():
    async def run():
        pool = WorkerPool(1, memory_mb=50, warm=False)  # a planning process holds ~300 MiB
        await pool.start()
        pid = pool.pids()[0]
        try:
            with pytest.raises(WorkerLost) as info:
                await _job(pool, "plan", hostile.zigzag(100))
            return info.value.why, pid, pool.counts()["restarts"]
        finally:
            pool.close()

    why, pid, restarts = asyncio.run(run())
    assert why == "memory" and restarts == 1 and not _alive(pid)


def test_a_waiting_request_times_out_when_no_worker_frees_up():
    async def run():
        pool = WorkerPool(1, warm=False)
        await pool.start()
        try:
            w = await pool.acquire(1.0)
            busy = pool.counts()["busy"]
            with pytest.raises(asyncio.TimeoutError):
                await pool.acquire(0.3)  # the only worker is claimed
            job = pool.submit(w, "check", EXAMPLE, budget_s=30.0, kill_at=time.monotonic() + 60)
            await job.future
            await asyncio.sleep(0.05)
            return busy, pool.counts()["busy"]
        finally:
            pool.close()

    assert asyncio.run(run()) == (1, 0)
