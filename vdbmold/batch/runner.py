"""Many molds in one run: `vdbmold batch FOLDER_OR_LIST -o OUT` (issue 15, "Batches").

Every model is designed as `vdbmold design MESH -o OUT/<stem>` designs it (the same pipeline, the
same design folder written atomically, the same report), each in a process of its own:

- locally (the default), in a pool of `workers` processes (batch.pool), so that the peak
  resident memory of a process is that model's;
- on a Dask distributed cluster (`scheduler="tcp://HOST:PORT"`, batch.cluster): one task per
  model, which designs it in a child process of the Dask worker (batch.child).

One model failing never stops the others: a mesh that cannot be read, a stage that found no
solution, a check on the parts that failed, a bug, even a process that died. Each failure is
recorded with its one-line error, as `vdbmold design` would print it.

OUT/batch.json records each model's input (path, bytes, sha256), parameters and outcome
(batch.models); a model done earlier with the same input and parameters is skipped unless
`force`. OUT/batch.csv and OUT/batch.html summarise the run, one row per model (batch.summary):
status, seconds, peak memory (MB), the release check (are both silicone pieces topological
balls, as design.json's metrics.pieces record), the membrane area (mm^2), the number of parts and
the error. Every file the batch writes into OUT is written atomically (a temporary name, then a
rename).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from vdbmold import __version__
from vdbmold import params as params_mod
from vdbmold.batch.cluster import connect, run_dask, scheduler_address
from vdbmold.batch.events import Events
from vdbmold.batch.models import done_earlier, find_models, fingerprint, prepare_out, read_record, write_record
from vdbmold.batch.pool import run_local
from vdbmold.batch.summary import COLUMNS, folder_summary, write_csv, write_html
from vdbmold.batch.task import failed_result, run_model
from vdbmold.errors import InputError, VdbmoldError
from vdbmold.io import load
from vdbmold.io.atomic import folder_lock

if TYPE_CHECKING:
    from distributed import Client


def run(
    source: str | os.PathLike,
    out: str | os.PathLike,
    params: dict,
    size: float | None = None,
    units: str | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    quiet: bool = False,
    timeout: float | None = None,
    task: Callable[[dict], dict] = run_model,
    stream: TextIO | None = None,
) -> dict:
    """Design every model of `source` (find_models) into OUT/<stem>/ with `params` (as
    `vdbmold design` takes them; `size` mm, `units` of the input), locally in `workers`
    processes (default: the CPUs this process may use) or on the Dask cluster at `scheduler`;
    skip the models done earlier unless `force`; write OUT/batch.json, OUT/batch.csv and
    OUT/batch.html. Progress lines go to `stream` (stderr) unless `quiet`.

    `timeout`: seconds a model may take; one still designing then is stopped and recorded as
    failed (each model then runs in a child process, locally too). `task` is what a local pool
    process runs per job (run_model; tests give others).

    Returns {"rows": [one dict per model, COLUMNS], "csv": Path, "html": Path, "seconds": float}.
    Raises InputError for bad inputs, parameters or OUT, SchedulerError for an unreachable scheduler.
    """
    t0 = time.perf_counter()
    workers = _check_engine(workers, scheduler, timeout)
    models = find_models(source)
    p, parameters = _parameters(params, size, units)
    if scheduler is not None:
        scheduler = scheduler_address(scheduler)
    existed = Path(out).expanduser().exists()
    out = prepare_out(out)
    with folder_lock(out):  # one batch writes OUT at a time
        record = read_record(out)
        record["source"] = str(Path(os.path.abspath(source)))
        jobs = _jobs(models, out, p, size, units, parameters, timeout)
        skipped = [] if force else [m for m, j in jobs.items() if _done(out, record, j)]
        todo = [jobs[m] for m in jobs if m not in skipped]
        client = _connect(scheduler, out, existed) if todo and scheduler is not None else None
        events = Events(out, record, jobs, quiet, stream)
        events.total = len(todo)
        _announce(events, source, out, len(models), skipped, todo, scheduler, workers)
        if todo:
            if client is not None:
                run_dask(todo, client, events)
            else:
                run_local(todo, workers, events, task=task)
        write_record(out, record)
        rows = [_row(out, model, job, model in skipped, record, events.results) for model, job in jobs.items()]
        seconds = time.perf_counter() - t0
        engine = f"the Dask cluster at {scheduler}" if scheduler else f"{workers} local process(es)"
        write_csv(out / "batch.csv", rows)
        write_html(out / "batch.html", rows, out, parameters, seconds, engine)
        n = {s: sum(r["status"] == s for r in rows) for s in ("ok", "failed", "skipped")}
        events.say(
            f"wrote {out / 'batch.csv'} and {out / 'batch.html'}: {n['ok']} ok, {n['failed']} failed, "
            f"{n['skipped']} skipped (done earlier), {seconds:.1f} s"
        )
    return {"rows": rows, "csv": out / "batch.csv", "html": out / "batch.html", "seconds": seconds}


def _check_engine(workers: int | None, scheduler: str | None, timeout: float | None) -> int:
    """The number of local processes (default: the CPUs this process may use); InputError for
    --workers with --scheduler, fewer than 1 worker or a timeout that is not above 0."""
    if scheduler is not None and workers is not None:
        raise InputError(
            "--workers is for the local pool; with --scheduler the cluster's workers design the "
            "models (start them with 'dask worker ADDR --nthreads 1')"
        )
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if workers < 1:
        raise InputError(f"--workers must be at least 1, got {workers}")
    if timeout is not None and not timeout > 0:
        raise InputError(f"--timeout must be a number of seconds above 0, got {timeout:g}")
    return workers


def _parameters(params: dict | None, size: float | None, units: str | None) -> tuple[dict, dict]:
    """(the parameters checked once, before any model; them with size and units as JSON keeps
    them, which the record compares)."""
    p = params_mod.validate(params or {})
    if size is not None or units is not None:
        load.scale_factor(1.0, size, units)
    return p, json.loads(json.dumps(dict(p, size=size, units=units)))


def _jobs(
    models: list[Path],
    out: Path,
    p: dict,
    size: float | None,
    units: str | None,
    parameters: dict,
    timeout: float | None,
) -> dict:
    """{model: job}: what a process needs to design each model (the job is JSON)."""
    jobs = {}
    for mesh in models:
        model = mesh.stem
        job = {
            "model": model,
            "mesh": str(mesh),
            "out": str(out / model),
            "params": p,
            "size": size,
            "units": units,
            "fingerprint": fingerprint(mesh) or {"path": str(mesh), "bytes": None, "sha256": None},
            "parameters": parameters,
        }
        if timeout is not None:
            job["timeout_s"] = float(timeout)
        jobs[model] = job
    return jobs


def _done(out: Path, record: dict, job: dict) -> bool:
    """The job's model was designed earlier from the same input with the same parameters (never
    when its input cannot be read)."""
    fp = job["fingerprint"] if job["fingerprint"]["sha256"] is not None else None
    return done_earlier(out, job["model"], record["models"].get(job["model"]), fp, job["parameters"])


def _connect(scheduler: str, out: Path, existed: bool) -> Client:
    """The Dask client; when the scheduler does not answer, OUT is removed again if this batch
    made it (still empty)."""
    try:
        return connect(scheduler)
    except VdbmoldError:
        if not existed:
            out.rmdir()  # made here, still empty: as it was
        raise


def _announce(
    events: Events,
    source: str | os.PathLike,
    out: Path,
    n_models: int,
    skipped: list[str],
    todo: list[dict],
    scheduler: str | None,
    workers: int,
) -> None:
    """The batch's first line, and one line per model done earlier."""
    where = (
        f"on the Dask cluster at {scheduler}"
        if scheduler is not None
        else f"in {min(workers, max(len(todo), 1))} local process(es)"
    )
    events.say(
        f"vdbmold {__version__} batch: {n_models} model(s) from {source} into {out}/"
        + (f"; {len(skipped)} done earlier" if skipped else "")
        + (f"; designing {len(todo)} {where}" if todo else "")
    )
    for m in skipped:
        events.say(f"  skipped {m:<{events.width}}  done earlier (the same input and parameters); --force redoes it")


def _row(out: Path, model: str, job: dict, skipped: bool, record: dict, results: dict) -> dict:
    """A model's row of the summary (COLUMNS): from the record for a model done earlier, else
    from its result."""
    if skipped:
        e = record["models"][model]
        row = {
            "status": "skipped",
            "note": "done earlier",
            "seconds": e.get("seconds"),
            "peak_memory_mb": e.get("peak_memory_mb"),
            "error": None,
            **folder_summary(out / model),
        }
    else:
        res = results.get(model) or failed_result(job, "no result came back")
        keys = ("seconds", "peak_memory_mb", "error", "release_check", "membrane_area_mm2", "parts", "report")
        row = {"status": res["status"], "note": None, **{k: res.get(k) for k in keys}}
    row.update(model=model, input=job["mesh"], report=f"{model}/report.html" if row.get("report") else None)
    return {k: row.get(k) for k in COLUMNS}
