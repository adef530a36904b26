"""What numba's parallel=True kernels buy at run time: the default design, warm, with two numba
threads and with one, alternating, each kernel's seconds summed over its calls.

    .venv/bin/python tools/parallel_times.py --repeats 3 --out /tmp/parallel_times.json

Each run is a fresh process (its kernels from the cache: run a design once first). In it, every
parallel dispatcher that Python code calls is wrapped by a timer where the modules hold it (the
kernel modules and the modules that import it); one called only from other kernels is timed inside
its caller. Prints, per kernel, the median seconds with one thread and with two, what the second
thread saved and that as a share of the design's median seconds; the machine is shared, so the
medians of alternating runs are what the table shows (compare within one run of the tool).
"""

import argparse
import importlib
import json
import os
import pkgutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
from numba.core.registry import CPUDispatcher

import vdbmold
from vdbmold import api

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = ROOT / "data" / "trefoil_tube.stl"


class _Timed:
    """A numba dispatcher that adds the seconds of each call to `seconds[name]`."""

    def __init__(self, dispatcher, name: str, seconds: dict, calls: dict):
        self._d, self._name, self._seconds, self._calls = dispatcher, name, seconds, calls

    def __call__(self, *args, **kwargs):
        t = time.perf_counter()
        try:
            return self._d(*args, **kwargs)
        finally:
            self._seconds[self._name] = self._seconds.get(self._name, 0.0) + time.perf_counter() - t
            self._calls[self._name] = self._calls.get(self._name, 0) + 1

    def __getattr__(self, attr):
        return getattr(self._d, attr)


def _wrap_parallel(seconds: dict, calls: dict) -> None:
    """Every parallel dispatcher, where the vdbmold modules hold it, replaced by a _Timed; not in
    a module whose own kernels call it (numba resolves those names when it types them)."""
    for m in pkgutil.walk_packages(vdbmold.__path__, "vdbmold."):
        if not m.name.endswith("__main__"):
            importlib.import_module(m.name)
    wrapped = {}
    for modname, mod in list(sys.modules.items()):
        if not modname.startswith("vdbmold.") or mod is None:
            continue
        jit_names = set()
        for v in vars(mod).values():
            if isinstance(v, CPUDispatcher):
                jit_names |= set(v.py_func.__code__.co_names)
        for attr, v in list(vars(mod).items()):
            if isinstance(v, CPUDispatcher) and v.targetoptions.get("parallel") and attr not in jit_names:
                name = f"{v.py_func.__module__}.{v.py_func.__name__}"
                setattr(mod, attr, wrapped.setdefault(id(v), _Timed(v, name, seconds, calls)))


def child(model: str, out: str, params: str) -> None:
    """One design with the parallel kernels timed; prints PARALLEL{json}."""
    seconds, calls = {}, {}
    _wrap_parallel(seconds, calls)
    t0 = time.perf_counter()
    api.design(model, out, json.loads(params), force=True)
    total = time.perf_counter() - t0
    doc = {"threads": numba.config.NUMBA_NUM_THREADS, "total_s": round(total, 2)}
    doc["kernels"] = {k: [round(seconds[k], 3), calls[k]] for k in sorted(seconds)}
    print("PARALLEL" + json.dumps(doc))


def _run(threads: int, out: Path, params: str, model: str) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    # run from the checkout (its vdbmold, not an installed one)
    code = "import sys; from tools.parallel_times import child; child(*sys.argv[1:])"
    cmd = [sys.executable, "-c", code, model, str(out), params]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("PARALLEL")]
    if r.returncode or not line:
        sys.exit(f"the design with {threads} thread(s) failed: {r.stderr[-2000:]}")
    return json.loads(line[0][len("PARALLEL") :])


def _table(runs: dict) -> dict:
    """Per kernel: median seconds with 1 and 2 threads, the saving, its share of the design."""
    total = statistics.median([r["total_s"] for rs in runs.values() for r in rs])
    names = sorted({k for rs in runs.values() for r in rs for k in r["kernels"]})
    rows = {}
    for k in names:
        med = {t: statistics.median([r["kernels"].get(k, [0.0, 0])[0] for r in rs]) for t, rs in runs.items()}
        saved = med[1] - med[2]
        rows[k] = {"one_thread_s": med[1], "two_threads_s": med[2], "saved_s": round(saved, 3)}
        rows[k]["saved_share_of_design"] = round(saved / total, 5)
        rows[k]["calls"] = runs[2][0]["kernels"].get(k, [0.0, 0])[1]
    return dict(sorted(rows.items(), key=lambda kv: -kv[1]["saved_s"]))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3, help="pairs of runs (two threads, then one)")
    ap.add_argument("--params", default="{}", help="parameters of the design as JSON (default: the defaults)")
    ap.add_argument("--model", default=str(DEFAULT_MODEL))
    ap.add_argument("--out", help="write the runs and the table as JSON here")
    args = ap.parse_args(argv)
    runs = {2: [], 1: []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            for threads in (2, 1):
                runs[threads].append(_run(threads, Path(tmp) / f"t{threads}", args.params, args.model))
    rows = _table(runs)
    for k, r in rows.items():
        print(
            f"{r['one_thread_s']:7.2f} s  {r['two_threads_s']:7.2f} s  saved {r['saved_s']:6.2f} s "
            f"({100 * r['saved_share_of_design']:5.2f} % of the design)  {r['calls']:3d} calls  {k}"
        )
    print("designs, two threads:", [r["total_s"] for r in runs[2]], "one thread:", [r["total_s"] for r in runs[1]])
    if args.out:
        doc = {"params": json.loads(args.params), "runs": {str(t): rs for t, rs in runs.items()}, "kernels": rows}
        Path(args.out).write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
