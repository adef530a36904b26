"""A model designed in a child process of its own (`python -m vdbmold.batch.child JOB RESULT`):
what a Dask task runs, and what a pool process runs when a model has a time limit, so that a
crash ends the child, not the worker, and a model past its time can be stopped.

The child reads the job (JSON) from JOB, runs the function it names ("module:function";
DEFAULT_TASK unless it names another) and writes its result (JSON) to RESULT atomically.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from vdbmold import config
from vdbmold.batch.task import failed_result

#: What a child designs unless the job names another function ("module:function").
DEFAULT_TASK = "vdbmold.batch.task:run_model"


def run_isolated(job: dict) -> dict:
    """run_model(job) (or the function job["task"] names, "module:function") in a child process
    (`python -m vdbmold.batch.child JOB RESULT`); a child that dies gives a failed result saying
    how, with the last line it printed. With job["timeout_s"], a child still running after that
    many seconds is stopped (SIGTERM, then SIGKILL after config.BATCH_STOP_GRACE_S) and the model
    fails with that said. Either way the temporary folder a dead child leaves beside its OUT is
    removed."""
    t0 = time.perf_counter()
    timeout = job.get("timeout_s")
    with tempfile.TemporaryDirectory(prefix="vdbmold-batch-") as tmp:
        jf, rf = Path(tmp) / "job.json", Path(tmp) / "result.json"
        jf.write_text(json.dumps(job))
        proc = subprocess.Popen(
            [sys.executable, "-m", "vdbmold.batch.child", str(jf), str(rf)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            stdin=subprocess.DEVNULL,
        )
        timed_out, err = _wait(proc, timeout)
        if not timed_out and proc.returncode == 0 and rf.is_file():
            return json.loads(rf.read_text())
    remove_leftovers(job)
    seconds = round(time.perf_counter() - t0, 2)
    if timed_out:
        return failed_result(job, f"stopped after {timeout:g} s (--timeout): it was still designing", seconds=seconds)
    rc = proc.returncode
    how = f"signal {-rc}" if rc < 0 else f"exit status {rc}"
    last = [ln.strip() for ln in (err or "").splitlines() if ln.strip()]
    return failed_result(
        job, f"the process designing it died ({how}){': ' + last[-1] if last else ''}", seconds=seconds
    )


def _wait(proc: subprocess.Popen, timeout: float | None) -> tuple[bool, str]:
    """Wait for the child, stopping it after `timeout` seconds (SIGTERM, then SIGKILL after
    config.BATCH_STOP_GRACE_S): (it was stopped, what it printed on stderr)."""
    try:
        _, err = proc.communicate(timeout=timeout)
        return False, err
    except subprocess.TimeoutExpired:
        proc.terminate()
    try:
        _, err = proc.communicate(timeout=config.BATCH_STOP_GRACE_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return True, err


def remove_leftovers(job: dict) -> None:
    """The temporary folders (io.atomic.atomic_folder's `.NAME.tmp-*`) a stopped or dead process
    left beside the model's OUT: never a finished design, never OUT itself."""
    out = Path(job["out"])
    for d in out.parent.glob(f".{out.name}.tmp-*"):
        shutil.rmtree(d, ignore_errors=True)


def _resolve(name: str) -> Callable[[dict], dict]:
    """The function "module:function" names."""
    mod, _, fn = name.partition(":")
    return getattr(importlib.import_module(mod), fn)


def _stop(signum: int, frame: object) -> None:
    """SIGTERM (--timeout): unwind, so that the design's temporary folder is removed."""
    raise SystemExit(128 + signum)


def _child_main(argv: list[str]) -> int:
    signal.signal(signal.SIGTERM, _stop)
    job = json.loads(Path(argv[0]).read_text())
    if job.get("task_path") and job["task_path"] not in sys.path:  # where the pool found the task
        sys.path.append(job["task_path"])
    res = _resolve(job.get("task") or DEFAULT_TASK)(job)
    tmp = Path(argv[1]).with_suffix(".tmp")
    tmp.write_text(json.dumps(res))
    os.replace(tmp, argv[1])
    return 0


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
