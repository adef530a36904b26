"""The local engine of a batch: a pool of processes (concurrent.futures.ProcessPoolExecutor,
forkserver start, `max_tasks_per_child=1`), each of which designs one model and is replaced, so
that the peak resident memory of a process is that model's.

A pool breaks when one of its processes dies; the models that were running then are designed
again, each alone, and the one whose process dies again is recorded as failed.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from multiprocessing.context import BaseContext
from multiprocessing.queues import SimpleQueue

from vdbmold.batch.child import remove_leftovers, run_isolated
from vdbmold.batch.events import Events
from vdbmold.batch.task import failed_result, run_model
from vdbmold.errors import one_line

#: What the pool's processes have imported when they fork from the forkserver: the pipeline (not
#: numba's compiled kernels: each process loads those from numba's cache).
PRELOAD = ["vdbmold.batch.pool", "vdbmold.batch.task", "vdbmold.cli", "vdbmold.pipeline"]

_STARTS = None  # in a pool process: the queue its start events go to (_init_worker)


def _init_worker(queue: SimpleQueue) -> None:
    global _STARTS
    _STARTS = queue


def _pool_task(task: Callable[[dict], dict], job: dict) -> dict:
    """What a pool process runs for one job: a start event, then `task(job)` here, or in a child
    of this process when the job has a time limit (so that it can be stopped)."""
    if _STARTS is not None:
        _STARTS.put((job["model"], os.getpid()))  # a SimpleQueue: written before the model starts
    if job.get("timeout_s"):
        name = task.__module__
        # a task from outside the package (the tests'): where its module is, for the child to import it
        where = (
            None
            if name.split(".")[0] == "vdbmold"
            else os.path.dirname(getattr(sys.modules.get(name), "__file__", "") or "")
        )
        return run_isolated(dict(job, task=f"{name}:{task.__name__}", task_path=where or None))
    return task(job)


def _pool_round(
    ctx: BaseContext, queue: SimpleQueue, jobs: list[dict], n: int, task: Callable, events: Events
) -> tuple[list[dict], list[dict]]:
    """The jobs in a pool of n processes: (jobs that had started when the pool broke, jobs that
    had not), both empty when it did not break."""
    started, done = set(), set()

    def drain() -> None:
        while not queue.empty():
            model, pid = queue.get()
            if model not in started and model not in done:
                started.add(model)
                events.started(model, f"pid {pid}")

    with cf.ProcessPoolExecutor(
        max_workers=n, mp_context=ctx, max_tasks_per_child=1, initializer=_init_worker, initargs=(queue,)
    ) as pool:
        futs = {pool.submit(_pool_task, task, job): job for job in jobs}
        pending = set(futs)
        while pending:
            finished, pending = cf.wait(pending, timeout=0.25, return_when=cf.FIRST_COMPLETED)
            drain()
            for fut in finished:
                job = futs[fut]
                try:
                    res = fut.result()
                except BrokenProcessPool:
                    continue
                except Exception as exc:
                    res = failed_result(job, f"could not run it in the pool: {type(exc).__name__}: {one_line(exc)}")
                done.add(job["model"])
                events.finished(res)
    lost = [j for j in jobs if j["model"] not in done]
    return [j for j in lost if j["model"] in started], [j for j in lost if j["model"] not in started]


def run_local(jobs: list[dict], workers: int, events: Events, task: Callable[[dict], dict] = run_model) -> None:
    """Design `jobs` in a local process pool of `workers` processes, one model per process;
    `events` hears of each model's start and result (the progress lines and the record).

    When a process dies, the pool breaks: the jobs that had not started go to a new pool, and the
    ones that were running are designed again, each alone in a pool of one; a job whose process
    dies there is the one that failed."""
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    queue = ctx.SimpleQueue()
    todo, alone = list(jobs), []
    while todo or alone:
        if todo:
            started, not_started = _pool_round(ctx, queue, todo, min(workers, len(todo)), task, events)
            for job in started:  # the broken pool's processes are gone: what they were writing goes too
                remove_leftovers(job)
            if started:
                alone += started
                todo = not_started
            else:  # it did not break (both empty), or it broke before any job started: those each alone
                alone += not_started
                todo = []
        else:
            _alone(ctx, queue, alone.pop(0), task, events)


def _alone(ctx: BaseContext, queue: SimpleQueue, job: dict, task: Callable, events: Events) -> None:
    """A job whose pool broke while it ran, again in a pool of one: failed if it breaks again."""
    t0 = time.perf_counter()
    started, not_started = _pool_round(ctx, queue, [job], 1, task, events)
    if started or not_started:
        remove_leftovers(job)
        events.finished(
            failed_result(
                job,
                "the process designing it died (a crash, or killed: out of memory?), also when it ran alone",
                seconds=round(time.perf_counter() - t0, 2),
            )
        )
