"""One model of a batch, in the process that designs it: `run_model` designs it as `vdbmold design
MESH -o OUT/<stem> --force --quiet` would, and returns its result (a dict) instead of raising;
`failed_result` is the result of a model that could not be designed, for the engines to record.
"""

from __future__ import annotations

import os
import socket
import time

from vdbmold import pipeline
from vdbmold.batch.summary import folder_summary
from vdbmold.errors import VdbmoldError, one_line
from vdbmold.memory import peak_memory_mb


def failed_result(
    job: dict, error: str, seconds: float | None = None, peak: float | None = None, code: int = 1
) -> dict:
    """The result of a model that failed with `error` (one line), in this process's name."""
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
        code, error = _design(job)
        written = True
    except VdbmoldError as exc:
        code, error = exc.exit_code, one_line(exc)
    except MemoryError:
        code, error = 5, "out of memory; use a larger --voxel-size"
    except OSError as exc:
        code, error = 1, one_line(exc)
    except Exception as exc:
        code, error = 70, f"internal error (a bug): {type(exc).__name__}: {one_line(exc)}"
    res = {
        "model": job["model"],
        "status": "ok" if code == 0 else "failed",
        "code": code,
        "error": error,
        "seconds": round(time.perf_counter() - t0, 2),
        "peak_memory_mb": round(peak_memory_mb(), 1),
        "written": written,
        "host": socket.gethostname(),
        "pid": os.getpid(),
    }
    if written:
        res.update(folder_summary(job["out"]))
    return res


def _design(job: dict) -> tuple[int, str | None]:
    """The design folder of `job` written: (design's exit status, its error lines as one line, or
    None when it is 0). Raises what the design raises when nothing was written."""
    result = pipeline.design_to_folder(
        job["mesh"], job["out"], job["params"], size=job.get("size"), units=job.get("units"), force=True
    )
    code, lines = result.code, result.errors
    if not code:
        return code, None
    errs = [ln.removeprefix("error: ") for ln in lines if ln.startswith("error: ")]
    rest = [ln for ln in lines if not ln.startswith("error: ")]
    return code, "; ".join(errs + rest) or f"design ended with exit status {code}"
