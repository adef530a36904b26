"""The Dask engine of a batch (`scheduler="tcp://HOST:PORT"`): one task per model on a Dask
distributed cluster, each designing its model in a child process of the Dask worker
(child.run_isolated), for the same measure of peak memory as locally, and so that a crash ends
the child, not the worker. The workers must see the inputs and OUT at the same paths as this
machine (the same machine, or a shared file system).
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
import uuid
from types import ModuleType
from typing import TYPE_CHECKING

from vdbmold import config
from vdbmold.batch.child import run_isolated
from vdbmold.batch.events import Events
from vdbmold.batch.task import failed_result
from vdbmold.errors import EnvironmentProblem, InputError, VdbmoldError, one_line

if TYPE_CHECKING:
    from distributed import Client


def _distributed() -> ModuleType:
    """Dask distributed, imported when a batch goes to a cluster (--scheduler) and not before:
    it takes a third of a second to import, which every other command would pay."""
    try:
        import distributed  # loaded late on purpose (the docstring)
    except ImportError as exc:
        raise EnvironmentProblem(
            f"--scheduler needs Dask distributed, which is not importable ({exc}); run: pip install distributed"
        ) from None
    return distributed


class SchedulerError(VdbmoldError):
    """The Dask scheduler given cannot be reached (exit status 1, "another failure")."""


def scheduler_address(address: str) -> str:
    """`address` as Dask takes it ("tcp://HOST:PORT"; "HOST:PORT" gets tcp://); InputError when it
    is not of that form."""
    a = address.strip()
    if "://" not in a:
        a = "tcp://" + a
    if not re.fullmatch(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[^\s/:\[\]]+):\d{1,5}", a):
        raise InputError(
            f"--scheduler must be the address of a Dask scheduler, tcp://HOST:PORT "
            f"(the one 'dask scheduler' prints), not {address!r}"
        )
    return a


def connect(address: str) -> Client:
    """A dask.distributed Client of the scheduler at `address`; SchedulerError when it does not
    answer within config.BATCH_SCHEDULER_TIMEOUT_S."""
    timeout = config.BATCH_SCHEDULER_TIMEOUT_S
    try:
        return _distributed().Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:  # not there, or not a scheduler
        raise SchedulerError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s ({one_line(exc)}); "
            f"start one ('dask scheduler') and its workers ('dask worker {address}'), or leave "
            "out --scheduler to design on this machine"
        ) from None


def _dask_task(job: dict, topic: str) -> dict:
    """One model on a Dask worker: a start event for the client's progress, then the model in a
    child process (run_isolated)."""
    with contextlib.suppress(Exception):  # the progress line only: a worker that cannot log still designs
        _distributed().get_worker().log_event(
            topic, {"model": job["model"], "host": socket.gethostname(), "pid": os.getpid()}
        )
    return run_isolated(job)


def run_dask(jobs: list[dict], client: Client, events: Events) -> None:
    """Design `jobs` on the Dask distributed cluster of `client` (connect), one task per model,
    each in a child process of its worker (run_isolated); closes the client."""
    run_id = uuid.uuid4().hex[:12]
    topic = f"vdbmold-batch-{run_id}"
    with client:
        client.subscribe_topic(
            topic, lambda event: events.started(event[1]["model"], f"{event[1]['host']} pid {event[1]['pid']}")
        )
        futs = {
            client.submit(_dask_task, job, topic, key=f"vdbmold-{job['model']}-{run_id}", pure=False): job
            for job in jobs
        }
        for fut in _distributed().as_completed(futs, loop=client.loop):
            job = futs[fut]
            try:
                res = fut.result()
            except Exception as exc:
                res = failed_result(job, f"the Dask task failed: {type(exc).__name__}: {one_line(exc)}")
            events.finished(res)
        client.unsubscribe_topic(topic)
