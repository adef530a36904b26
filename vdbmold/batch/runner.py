"""Many molds in one run: `vdbmold batch FOLDER_OR_LIST -o OUT` (issue 15, "Batches").

Every model is designed as `vdbmold design MESH -o OUT/<stem>` designs it (cli.design_to_folder:
the same pipeline, the same design folder written atomically, the same report), each in a
process of its own:

- locally (the default), in a pool of `workers` processes (concurrent.futures.ProcessPoolExecutor,
  forkserver start, `max_tasks_per_child=1`: each process designs one model and is replaced), so
  the peak resident memory of the process is that model's;
- on a Dask distributed cluster (`scheduler="tcp://HOST:PORT"`): one task per model, which
  designs it in a child process of the Dask worker (`python -m vdbmold.batch JOB RESULT`), for the
  same measure, and so that a crash ends the child, not the worker. The workers must see the
  inputs and OUT at the same paths as this machine (the same machine, or a shared file system).

One model failing never stops the others: a mesh that cannot be read, a stage that found no
solution, a check on the parts that failed, a bug, even a process that died. A local pool breaks
when one of its processes dies; the models that were running then are designed again, each
alone, and the one whose process dies again is recorded as failed. Each failure is recorded with
its one-line error, as `vdbmold design` would print it.

OUT/batch.json records each model's input (path, bytes, sha256), parameters and outcome. A model
recorded ok whose input and parameters are unchanged and whose folder still has its design.json
and report.html is not designed again ("done earlier", status `skipped`) unless `force`.
OUT/batch.csv and OUT/batch.html summarise the run, one row per model: status, seconds, peak
memory (MB), the release check (are both silicone pieces topological balls, as design.json's
metrics.pieces record), the membrane area (mm^2), the number of parts and the error. Every file
the batch writes into OUT is written atomically (a temporary name, then a rename).
"""

from __future__ import annotations

import csv
import hashlib
import html
import io
import json
import os
import resource
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from datetime import UTC, datetime
from pathlib import Path
from urllib.parse import quote

from vdbmold import __version__, config, pipeline
from vdbmold.errors import EnvironmentProblem, InputError, VdbmoldError
from vdbmold.io.load import SUPPORTED

#: The batch's record of what it designed (inputs, parameters, outcomes), in OUT.
RECORD = "batch.json"
RECORD_VERSION = 1
#: The summary table's columns (batch.csv; batch.html shows the same).
COLUMNS = (
    "model",
    "status",
    "note",
    "seconds",
    "peak_memory_mb",
    "release_check",
    "membrane_area_mm2",
    "parts",
    "error",
    "input",
    "report",
)
#: What a process designs in run_isolated unless the job names another function ("module:function").
DEFAULT_TASK = "vdbmold.batch.runner:run_model"


class SchedulerError(VdbmoldError):
    """The Dask scheduler given cannot be reached (exit status 1, "another failure")."""


# --- the inputs ------------------------------------------------------------------------------


def find_models(source) -> list[Path]:
    """The meshes a batch designs, as absolute paths: every file of the folder `source` whose
    suffix vdbmold reads (load.SUPPORTED; hidden files and subfolders left out), in name order,
    or the paths a text file `source` lists, one a line (blank lines and lines starting with #
    skipped; relative paths are taken from the list's folder), in its order.

    Raises InputError for a missing source, a folder without meshes, an empty list, a mesh given
    instead of a folder or list, and two models that would share a design folder (the same stem).
    A listed path that does not exist is kept: that model fails, the others go on.
    """
    src = Path(source).expanduser()
    if not src.exists():
        raise InputError(f"{src} does not exist: give a folder of meshes or a text file listing them, one a line")
    if src.is_dir():
        models = sorted(
            (p for p in src.iterdir() if p.is_file() and not p.name.startswith(".") and p.suffix.lower() in SUPPORTED),
            key=lambda p: p.name,
        )
        if not models:
            raise InputError(
                f"{src} holds no mesh file ({', '.join(SUPPORTED)}); give a folder of meshes "
                "or a text file listing them"
            )
    else:
        if src.suffix.lower() in SUPPORTED:
            raise InputError(
                f"{src} is a mesh, not a folder or a list of meshes; 'vdbmold design {src} -o OUT' designs one"
            )
        try:
            text = src.read_text()
        except UnicodeDecodeError:
            raise InputError(f"{src} is neither a folder nor a text file listing meshes (one path a line)") from None
        except OSError as exc:
            raise InputError(f"cannot read {src} ({exc.strerror or exc})") from None
        models = []
        for line in text.splitlines():
            s = line.strip()
            if s and not s.startswith("#"):
                p = Path(s).expanduser()
                models.append(p if p.is_absolute() else src.parent / p)
        if not models:
            raise InputError(f"{src} lists no mesh (one path a line; lines starting with # are comments)")
    models = [Path(os.path.abspath(p)) for p in models]
    seen = {}
    for p in models:
        if p.stem in seen:
            if seen[p.stem] == p:
                raise InputError(f"{p} is listed twice in {src}")
            raise InputError(f"{seen[p.stem]} and {p} would both be designed into OUT/{p.stem}/; rename one")
        seen[p.stem] = p
    return models


def fingerprint(path) -> dict | None:
    """{"path", "bytes", "sha256"} of an input file, or None when it cannot be read."""
    p = Path(path)
    h = hashlib.sha256()
    try:
        with open(p, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        return {"path": str(p), "bytes": p.stat().st_size, "sha256": h.hexdigest()}
    except OSError:
        return None


def prepare_out(out) -> Path:
    """OUT made if it is missing (its parent must exist) and tried for writing; InputError else."""
    out = Path(out).expanduser()
    try:
        if out.exists() and not out.is_dir():
            raise InputError(f"{out} exists and is not a folder; choose another -o")
        if not out.exists():
            parent = out.resolve().parent
            if parent.exists() and not parent.is_dir():
                raise InputError(f"{parent} is not a folder, so {out} cannot be made there; choose another -o")
            if not parent.is_dir():
                raise InputError(f"the folder {parent} does not exist; create it or choose another -o")
            out.mkdir()
        fd, probe = tempfile.mkstemp(prefix=".batch.probe-", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"cannot write in {out} ({exc.strerror or exc}); choose another -o") from None
    return Path(os.path.abspath(out))


# --- one model, in the process that designs it -------------------------------------------------


def _one_line(exc) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _failed(job, error, seconds=None, peak=None, code=1) -> dict:
    return {
        "model": job["model"],
        "status": "failed",
        "code": code,
        "error": error,
        "seconds": seconds,
        "peak_memory_mb": peak,
        "written": False,
        "host": socket.gethostname(),
        "pid": os.getpid(),
    }


def run_model(job: dict) -> dict:
    """Design one model of a batch, in this process (a fresh one: the peak memory is this
    process's): `vdbmold design job["mesh"] -o job["out"] --force --quiet` with the batch's
    parameters. Never raises for the model's sake: returns {"model", "status" ("ok" or
    "failed"), "code" (design's exit status), "error" (one line or None), "seconds",
    "peak_memory_mb", "written" (the design folder was written), "host", "pid"} and, when the
    folder was written, its summary (folder_summary)."""
    t0 = time.perf_counter()
    code, error, written = 0, None, False
    try:
        result = pipeline.design_to_folder(
            job["mesh"], job["out"], job["params"], size=job.get("size"), units=job.get("units"), force=True
        )
        code, lines = result.code, result.errors
        written = True
        if code:
            errs = [ln.removeprefix("error: ") for ln in lines if ln.startswith("error: ")]
            rest = [ln for ln in lines if not ln.startswith("error: ")]
            error = "; ".join(errs + rest) or f"design ended with exit status {code}"
    except VdbmoldError as exc:
        code, error = exc.exit_code, _one_line(exc)
    except MemoryError:
        code, error = 5, "out of memory; use a larger --voxel-size"
    except OSError as exc:
        code, error = 1, _one_line(exc)
    except Exception as exc:
        code, error = 70, f"internal error (a bug): {type(exc).__name__}: {_one_line(exc)}"
    res = {
        "model": job["model"],
        "status": "ok" if code == 0 else "failed",
        "code": code,
        "error": error,
        "seconds": round(time.perf_counter() - t0, 2),
        "peak_memory_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        "written": written,
        "host": socket.gethostname(),
        "pid": os.getpid(),
    }
    if written:
        res.update(folder_summary(job["out"]))
    return res


def folder_summary(folder) -> dict:
    """What the summary table shows of a design folder, from its design.json: release_check
    ("both balls", or "not balls: piece k Betti (b0, b1, b2)"; None before the release check),
    membrane_area_mm2, parts (the number of entries of design.json `parts`: 0 with --no-parts)
    and report (report.html is there). {} when the folder holds no design."""
    from vdbmold.io.folder import DesignFolder

    try:
        f = DesignFolder(folder)
    except InputError:
        return {}
    pieces = f.pieces()
    if not pieces:
        release = None
    else:
        bad = [p for p in pieces if p.get("betti") != [1, 0, 0]]
        if not bad:
            release = "both balls" if len(pieces) == 2 else f"all {len(pieces)} balls"
        else:
            release = "not balls: " + ", ".join(
                f"piece {p.get('side')} Betti ({', '.join(str(b) for b in p.get('betti') or [])})" for p in bad
            )
    area = f.get("metrics", "membrane_area")
    return {
        "release_check": release,
        "membrane_area_mm2": round(float(area), 1) if area is not None else None,
        "parts": len(f.parts),
        "report": f.has("report.html"),
    }


def _resolve(name: str):
    import importlib

    mod, _, fn = name.partition(":")
    return getattr(importlib.import_module(mod), fn)


def run_isolated(job: dict) -> dict:
    """run_model(job) (or the function job["task"] names, "module:function") in a child process
    (`python -m vdbmold.batch JOB RESULT`); a child that dies gives a failed result saying how,
    with the last line it printed. With job["timeout_s"], a child still running after that many
    seconds is stopped (SIGTERM, then SIGKILL after config.BATCH_STOP_GRACE_S) and the model fails
    with that said. Either way the temporary folder a dead child leaves beside its OUT is removed."""
    t0 = time.perf_counter()
    timeout = job.get("timeout_s")
    timed_out = False
    with tempfile.TemporaryDirectory(prefix="vdbmold-batch-") as tmp:
        jf, rf = Path(tmp) / "job.json", Path(tmp) / "result.json"
        jf.write_text(json.dumps(job))
        proc = subprocess.Popen(
            [sys.executable, "-m", "vdbmold.batch.runner", str(jf), str(rf)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            stdin=subprocess.DEVNULL,
        )
        try:
            _, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            proc.terminate()
            try:
                _, err = proc.communicate(timeout=config.BATCH_STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                _, err = proc.communicate()
        if not timed_out and proc.returncode == 0 and rf.is_file():
            return json.loads(rf.read_text())
    _remove_leftovers(job)
    seconds = round(time.perf_counter() - t0, 2)
    if timed_out:
        return _failed(job, f"stopped after {timeout:g} s (--timeout): it was still designing", seconds=seconds)
    rc = proc.returncode
    how = f"signal {-rc}" if rc < 0 else f"exit status {rc}"
    last = [ln.strip() for ln in (err or "").splitlines() if ln.strip()]
    return _failed(job, f"the process designing it died ({how}){': ' + last[-1] if last else ''}", seconds=seconds)


def _remove_leftovers(job: dict) -> None:
    """The temporary folders (output.atomic_folder's `.NAME.tmp-*`) a stopped or dead process left
    beside the model's OUT: never a finished design, never OUT itself."""
    import shutil

    out = Path(job["out"])
    for d in out.parent.glob(f".{out.name}.tmp-*"):
        shutil.rmtree(d, ignore_errors=True)


def _child_main(argv) -> int:
    import signal

    def stop(signum, frame):  # --timeout: unwind, so that the design's temporary folder is removed
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, stop)
    job = json.loads(Path(argv[0]).read_text())
    if job.get("task_path") and job["task_path"] not in sys.path:  # where the pool found the task
        sys.path.append(job["task_path"])
    res = _resolve(job.get("task") or DEFAULT_TASK)(job)
    tmp = Path(argv[1]).with_suffix(".tmp")
    tmp.write_text(json.dumps(res))
    os.replace(tmp, argv[1])
    return 0


# --- local: a process pool ---------------------------------------------------------------------

_STARTS = None  # in a pool process: the queue its start events go to (_init_worker)


def _init_worker(queue):
    global _STARTS
    _STARTS = queue


def _pool_task(task, job):
    if _STARTS is not None:
        _STARTS.put((job["model"], os.getpid()))  # a SimpleQueue: written before the model starts
    if job.get("timeout_s"):  # a child of this process designs it, so that it can be stopped
        name = task.__module__
        # a task from outside the package (the tests'): where its module is, for the child to import it
        where = (
            None
            if name.split(".")[0] == "vdbmold"
            else os.path.dirname(getattr(sys.modules.get(name), "__file__", "") or "")
        )
        return run_isolated(dict(job, task=f"{name}:{task.__name__}", task_path=where or None))
    return task(job)


def _pool_round(ctx, queue, jobs, n, task, events):
    """The jobs in a pool of n processes: (jobs that had started when the pool broke, jobs that
    had not), both empty when it did not break."""
    import concurrent.futures as cf
    from concurrent.futures.process import BrokenProcessPool

    started, done = set(), set()

    def drain():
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
                    res = _failed(job, f"could not run it in the pool: {type(exc).__name__}: {_one_line(exc)}")
                done.add(job["model"])
                events.finished(res)
    lost = [j for j in jobs if j["model"] not in done]
    return [j for j in lost if j["model"] in started], [j for j in lost if j["model"] not in started]


def run_local(jobs, workers: int, events, task=run_model) -> None:
    """Design `jobs` in a local process pool of `workers` processes, one model per process.

    When a process dies, the pool breaks: the jobs that had not started go to a new pool, and the
    ones that were running are designed again, each alone in a pool of one; a job whose process
    dies there is the one that failed."""
    import multiprocessing as mp

    ctx = mp.get_context("forkserver")
    # the pool's processes fork from a server that has the pipeline imported already (not numba's
    # compiled kernels: each process loads those from numba's cache)
    ctx.set_forkserver_preload(["vdbmold.batch.runner", "vdbmold.cli", "vdbmold.pipeline"])
    queue = ctx.SimpleQueue()
    todo, alone = list(jobs), []
    while todo or alone:
        if todo:
            started, not_started = _pool_round(ctx, queue, todo, min(workers, len(todo)), task, events)
            for job in started:  # the broken pool's processes are gone: what they were writing goes too
                _remove_leftovers(job)
            if started:
                alone += started
                todo = not_started
            else:  # it did not break (both empty), or it broke before any job started: those each alone
                alone += not_started
                todo = []
        else:
            job = alone.pop(0)
            t0 = time.perf_counter()
            started, not_started = _pool_round(ctx, queue, [job], 1, task, events)
            if started or not_started:
                _remove_leftovers(job)
                events.finished(
                    _failed(
                        job,
                        "the process designing it died (a crash, or killed: out of memory?), also when it ran alone",
                        seconds=round(time.perf_counter() - t0, 2),
                    )
                )


# --- Dask distributed ----------------------------------------------------------------------------


def _dask_task(job, topic):
    """One model on a Dask worker: a start event for the client's progress, then the model in a
    child process (run_isolated)."""
    try:
        from distributed import get_worker

        get_worker().log_event(topic, {"model": job["model"], "host": socket.gethostname(), "pid": os.getpid()})
    except Exception:
        pass
    return run_isolated(job)


def scheduler_address(address: str) -> str:
    """`address` as Dask takes it ("tcp://HOST:PORT"; "HOST:PORT" gets tcp://); InputError when it
    is not of that form."""
    import re

    a = address.strip()
    if "://" not in a:
        a = "tcp://" + a
    if not re.fullmatch(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[^\s/:\[\]]+):\d{1,5}", a):
        raise InputError(
            f"--scheduler must be the address of a Dask scheduler, tcp://HOST:PORT "
            f"(the one 'dask scheduler' prints), not {address!r}"
        )
    return a


def connect(address: str):
    """A dask.distributed Client of the scheduler at `address`; SchedulerError when it does not
    answer within config.BATCH_SCHEDULER_TIMEOUT_S, EnvironmentProblem without Dask."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise EnvironmentProblem(
            f"--scheduler needs Dask distributed ({exc}): pip install distributed, or bash tools/setup.sh"
        ) from None
    timeout = config.BATCH_SCHEDULER_TIMEOUT_S
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:  # not there, or not a scheduler
        raise SchedulerError(
            f"cannot reach the Dask scheduler at {address} within {timeout:g} s ({_one_line(exc)}); "
            f"start one ('dask scheduler') and its workers ('dask worker {address}'), or leave "
            "out --scheduler to design on this machine"
        ) from None


def run_dask(jobs, client, events) -> None:
    """Design `jobs` on the Dask distributed cluster of `client` (connect), one task per model,
    each in a child process of its worker (run_isolated); closes the client."""
    from distributed import as_completed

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
        for fut in as_completed(futs, loop=client.loop):
            job = futs[fut]
            try:
                res = fut.result()
            except Exception as exc:
                res = _failed(job, f"the Dask task failed: {type(exc).__name__}: {_one_line(exc)}")
            events.finished(res)
        client.unsubscribe_topic(topic)


# --- the batch --------------------------------------------------------------------------------


class _Events:
    """Progress lines (stderr; none when quiet) and the record, as models start and finish."""

    def __init__(self, out: Path, record: dict, jobs: dict, quiet: bool, stream=None):
        import threading

        self.out, self.record, self.jobs, self.quiet = out, record, jobs, quiet
        self.stream = stream or sys.stderr
        self.results = {}
        self.lock = threading.Lock()
        self.n_started = 0
        self.seen = set()
        self.total = len(jobs)
        self.width = max((len(m) for m in jobs), default=5)

    def say(self, text):
        if not self.quiet:
            with self.lock:
                self.stream.write(text + "\n")
                self.stream.flush()

    def started(self, model, where):
        with self.lock:
            again = model in self.seen
            self.seen.add(model)
            self.n_started += not again
            n = self.n_started
        if again:
            self.say(f"  again   {model:<{self.width}}  (alone: a process of the pool died while it ran; {where})")
        else:
            self.say(f"  start   {model:<{self.width}}  ({n}/{self.total}, {where})")

    def finished(self, res):
        model = res["model"]
        job = self.jobs[model]
        self.results[model] = res
        entry = {
            "input": job["fingerprint"],
            "parameters": job["parameters"],
            "finished": _now(),
            **{k: res.get(k) for k in ("status", "code", "error", "seconds", "peak_memory_mb", "host")},
        }
        with self.lock:
            self.record["models"][model] = entry
            write_record(self.out, self.record)
        mb = f"{res['peak_memory_mb']:6.0f} MB" if res.get("peak_memory_mb") is not None else "     - MB"
        s = f"{res['seconds']:7.1f} s" if res.get("seconds") is not None else "      - s"
        tail = f"  {res.get('release_check') or ''}" if res["status"] == "ok" else f"  {res['error']}"
        self.say(f"  {'ok' if res['status'] == 'ok' else 'FAILED':<7} {model:<{self.width}}  {s} {mb}{tail}")


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def read_record(out: Path) -> dict:
    """OUT/batch.json, or an empty record when there is none (or it cannot be read)."""
    try:
        doc = json.loads((out / RECORD).read_text())
        if isinstance(doc, dict) and isinstance(doc.get("models"), dict):
            return doc
    except (OSError, ValueError):
        pass
    return {"version": RECORD_VERSION, "models": {}}


def write_record(out: Path, record: dict) -> None:
    record = dict(record, version=RECORD_VERSION, vdbmold=__version__, updated=_now())
    _write_atomic(out / RECORD, json.dumps(record, indent=1) + "\n")


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def done_earlier(out: Path, model: str, entry, fp, parameters) -> bool:
    """A model is done when the record says it ended ok from this input (bytes and sha256) with
    these parameters, and its folder still holds a design with its report."""
    if not isinstance(entry, dict) or entry.get("status") != "ok" or fp is None:
        return False
    was = entry.get("input") or {}
    if (was.get("bytes"), was.get("sha256")) != (fp["bytes"], fp["sha256"]) or entry.get("parameters") != parameters:
        return False
    folder = out / model
    return bool(folder_summary(folder).get("report"))


def run(
    source,
    out,
    params: dict,
    size=None,
    units=None,
    *,
    workers=None,
    scheduler=None,
    force=False,
    quiet=False,
    timeout=None,
    task=run_model,
    stream=None,
) -> dict:
    """Design every model of `source` (find_models) into OUT/<stem>/ with `params` (as
    `vdbmold design` takes them), locally in `workers` processes (default: the CPUs this process
    may use) or on the Dask cluster at `scheduler`; skip the models done earlier unless `force`;
    write OUT/batch.json, OUT/batch.csv and OUT/batch.html.

    `timeout`: seconds a model may take; one still designing then is stopped and recorded as
    failed (each model then runs in a child process, locally too). `task` is what a local pool
    process runs per job (run_model; tests give others).

    Returns {"rows": [one dict per model, COLUMNS], "csv": Path, "html": Path, "seconds": float}.
    Raises InputError for bad inputs, parameters or OUT, SchedulerError for an unreachable scheduler.
    """
    from vdbmold import params as params_mod
    from vdbmold.io import load

    t0 = time.perf_counter()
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
    models = find_models(source)
    p = params_mod.validate(params or {})  # refuse bad parameters once, before any model
    if size is not None or units is not None:
        load.scale_factor(1.0, size, units)
    parameters = json.loads(json.dumps(dict(p, size=size, units=units)))
    if scheduler is not None:
        scheduler = scheduler_address(scheduler)
    existed = Path(out).expanduser().exists()
    out = prepare_out(out)
    record = read_record(out)
    record["source"] = str(Path(os.path.abspath(source)))

    jobs, skipped = {}, []
    for mesh in models:
        model = mesh.stem
        fp = fingerprint(mesh)
        job = {
            "model": model,
            "mesh": str(mesh),
            "out": str(out / model),
            "params": p,
            "size": size,
            "units": units,
            "fingerprint": fp or {"path": str(mesh), "bytes": None, "sha256": None},
            "parameters": parameters,
        }
        if timeout is not None:
            job["timeout_s"] = float(timeout)
        jobs[model] = job
        if not force and done_earlier(out, model, record["models"].get(model), fp, parameters):
            skipped.append(model)
    todo = [jobs[m] for m in jobs if m not in skipped]
    client = None
    if todo and scheduler is not None:
        try:
            client = connect(scheduler)
        except VdbmoldError:
            if not existed:
                out.rmdir()  # made here, still empty: as it was
            raise
    events = _Events(out, record, jobs, quiet, stream)
    events.total = len(todo)
    where = (
        f"on the Dask cluster at {scheduler}"
        if scheduler is not None
        else f"in {min(workers, max(len(todo), 1))} local process(es)"
    )
    events.say(
        f"vdbmold {__version__} batch: {len(models)} model(s) from {source} into {out}/"
        + (f"; {len(skipped)} done earlier" if skipped else "")
        + (f"; designing {len(todo)} {where}" if todo else "")
    )
    for m in skipped:
        events.say(f"  skipped {m:<{events.width}}  done earlier (the same input and parameters); --force redoes it")
    if todo:
        if client is not None:
            run_dask(todo, client, events)
        else:
            run_local(todo, workers, events, task=task)
    write_record(out, record)

    rows = []
    for model, job in jobs.items():
        folder = out / model
        if model in skipped:
            e = record["models"][model]
            row = {
                "status": "skipped",
                "note": "done earlier",
                "seconds": e.get("seconds"),
                "peak_memory_mb": e.get("peak_memory_mb"),
                "error": None,
                **folder_summary(folder),
            }
        else:
            res = events.results.get(model) or _failed(job, "no result came back")
            row = {
                "status": res["status"],
                "note": None,
                **{
                    k: res.get(k)
                    for k in (
                        "seconds",
                        "peak_memory_mb",
                        "error",
                        "release_check",
                        "membrane_area_mm2",
                        "parts",
                        "report",
                    )
                },
            }
        row.update(model=model, input=job["mesh"], report=f"{model}/report.html" if row.get("report") else None)
        rows.append({k: row.get(k) for k in COLUMNS})
    seconds = time.perf_counter() - t0
    write_csv(out / "batch.csv", rows)
    write_html(
        out / "batch.html",
        rows,
        out,
        parameters,
        seconds,
        f"the Dask cluster at {scheduler}" if scheduler else f"{workers} local process(es)",
    )
    n = {s: sum(r["status"] == s for r in rows) for s in ("ok", "failed", "skipped")}
    events.say(
        f"wrote {out / 'batch.csv'} and {out / 'batch.html'}: {n['ok']} ok, {n['failed']} failed, "
        f"{n['skipped']} skipped (done earlier), {seconds:.1f} s"
    )
    return {"rows": rows, "csv": out / "batch.csv", "html": out / "batch.html", "seconds": seconds}


# --- the summary ------------------------------------------------------------------------------


def write_csv(path: Path, rows) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: "" if r[k] is None else r[k] for k in COLUMNS})
    _write_atomic(path, buf.getvalue())


CSS = """body{font:14px/1.45 system-ui,sans-serif;margin:2em auto;max-width:1200px;padding:0 1em;color:#222}
table{border-collapse:collapse;width:100%}th,td{border-bottom:1px solid #ddd;padding:.35em .6em;text-align:left;
vertical-align:top}th{background:#f4f4f4}td.n{text-align:right;font-variant-numeric:tabular-nums}
.ok{color:#1a7f37;font-weight:600}.failed{color:#c62828;font-weight:600}.skipped{color:#666;font-weight:600}
.sub{color:#555}code{font-size:90%}details{margin-top:1.5em}"""


def write_html(path: Path, rows, out: Path, parameters: dict, seconds: float, engine: str) -> None:
    """batch.html: one self-contained page (no request leaves it) with the summary table, each
    model's name linking its report.html relatively."""
    E = html.escape

    def num(x, fmt):
        return "" if x is None else fmt.format(x)

    n = {s: sum(r["status"] == s for r in rows) for s in ("ok", "failed", "skipped")}
    body = []
    for r in rows:
        name = f'<a href="{E(quote(r["report"]))}">{E(r["model"])}</a>' if r["report"] else E(r["model"])
        status = r["status"] + (f" ({r['note']})" if r["note"] else "")
        body.append(
            f'<tr><td>{name}</td><td class="{E(r["status"])}">{E(status)}</td>'
            f'<td class="n">{num(r["seconds"], "{:.1f}")}</td><td class="n">{num(r["peak_memory_mb"], "{:.0f}")}</td>'
            f'<td>{E(r["release_check"] or "")}</td><td class="n">{num(r["membrane_area_mm2"], "{:.0f}")}</td>'
            f'<td class="n">{num(r["parts"], "{}")}</td><td>{E(r["error"] or "")}</td>'
            f"<td><code>{E(r['input'])}</code></td></tr>"
        )
    params = "".join(
        f"<tr><td><code>{E(str(k))}</code></td><td>{E(json.dumps(v))}</td></tr>" for k, v in sorted(parameters.items())
    )
    title = f"vdbmold batch: {out.name}"
    page = (
        f'<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{E(title)}</title>'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; style-src 'unsafe-inline'\">"
        f"<style>{CSS}</style></head><body><h1>{E(title)}</h1>"
        f'<p class="sub">{len(rows)} model(s): {n["ok"]} ok, {n["failed"]} failed, {n["skipped"]} skipped (done '
        f"earlier, with the same input and parameters); {seconds:.1f} s on {E(engine)}; written {E(_now())} by "
        f"vdbmold {E(__version__)}. Seconds and peak memory are those of the process that designed the model "
        "(for a skipped one, of the run that did). A model's name links its report.</p>"
        "<table><thead><tr><th>model</th><th>status</th><th>seconds</th><th>peak memory (MB)</th>"
        "<th>release check</th><th>membrane area (mm<sup>2</sup>)</th><th>parts</th><th>error</th><th>input</th>"
        f"</tr></thead><tbody>{''.join(body)}</tbody></table>"
        f"<details><summary>parameters</summary><table>{params}</table></details>"
        "</body></html>\n"
    )
    _write_atomic(path, page)


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
