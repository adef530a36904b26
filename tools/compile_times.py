"""What compiling the numba kernels costs: the seconds numba spends on each kernel the first time
a design runs, with an empty cache, and how long the same design takes once the cache is warm.

    .venv/bin/python tools/compile_times.py --out docs/compile_times.json

Each run is a fresh process with NUMBA_CACHE_DIR set to a new temporary folder (the project's own
cache is left alone): first the design with nothing compiled (every kernel it calls compiles and
is timed, numba's "numba:compile" events), then the same design again (everything from the
cache), then `vdbmold selftest` with an empty cache followed by the design (what setup leaves
behind). Prints a table per kernel (seconds, parallel or not, where it is) and the totals.

    .venv/bin/python tools/compile_times.py --selftest-only

only compiles everything `vdbmold selftest` calls, with an empty cache, and prints that run's
table (what setup pays; a few minutes, where the full run takes three times as long).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = ROOT / "data" / "trefoil_tube.stl"

CHILD = r"""
import json, sys, time
import numba.core.event as ev
from vdbmold import api
rec = ev.RecordingListener()
ev.register("numba:compile", rec)
t0 = time.perf_counter()
if sys.argv[1] == "selftest":
    api.selftest()
else:
    r = api.design(sys.argv[2], sys.argv[3], json.loads(sys.argv[4]), force=True)
total = time.perf_counter() - t0
out = []
# numba compiles a callee inside its caller: a vdbmold kernel's seconds leave out the vdbmold kernels
# it calls (they have rows of their own) and keep numba's own library code it pulls in
stack = []  # [start time, seconds of nested vdbmold kernels]
for ts, e in rec.buffer:
    if e.is_start:
        stack.append([ts, 0.0])
        continue
    t, inner = stack.pop()
    d = e.data["dispatcher"]
    name = f"{d.py_func.__module__}.{d.py_func.__name__}"
    ours = name.startswith("vdbmold.")
    if stack and ours:
        stack[-1][1] += ts - t
    if ours or not stack:
        out.append({"kernel": name, "args": str(e.data.get("args")), "seconds": round(ts - t - inner, 3),
                    "parallel": bool(d.targetoptions.get("parallel"))})
print("COMPILE" + json.dumps({"total_s": round(total, 2), "compiles": out}))
"""


def _run(kind: str, cache: str, out: Path, params: dict) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    cmd = [sys.executable, "-c", CHILD, kind, str(DEFAULT_MODEL), str(out), json.dumps(params)]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("COMPILE")]
    if r.returncode or not line:
        sys.exit(f"{kind} failed: {r.stderr[-2000:]}")
    doc = json.loads(line[0][len("COMPILE") :])
    doc["wall_s"] = round(wall, 2)
    return doc


def _per_kernel(run: dict) -> list:
    """(kernel, {seconds, specialisations, parallel}) of a run's compiles, the costliest first;
    prints them."""
    per = {}
    for c in run["compiles"]:
        k = per.setdefault(c["kernel"], {"seconds": 0.0, "specialisations": 0, "parallel": c["parallel"]})
        k["seconds"] += c["seconds"] or 0.0
        k["specialisations"] += 1
    rows = sorted(per.items(), key=lambda kv: -kv[1]["seconds"])
    for name, k in rows:
        print(f"{k['seconds']:7.2f} s  {k['specialisations']}  {'parallel' if k['parallel'] else '        '}  {name}")
    return rows


def _selftest_only(out: str | None) -> None:
    """`vdbmold selftest` with an empty cache: its compiles per kernel and its seconds."""
    with tempfile.TemporaryDirectory() as tmp:
        run = _run("selftest", f"{tmp}/cache", Path(tmp) / "c", {})
    rows = _per_kernel(run)
    compiled = sum(k["seconds"] for _, k in rows)
    n_par = sum(k["parallel"] for _, k in rows)
    par_s = sum(k["seconds"] for _, k in rows if k["parallel"])
    print(
        f"selftest from nothing: {run['wall_s']:.1f} s, {compiled:.1f} s of them compiling {len(rows)} kernels "
        f"({n_par} parallel: {par_s:.1f} s)"
    )
    if out:
        doc = {
            "what": "numba compile seconds per kernel in `vdbmold selftest` with an empty cache "
            "(tools/compile_times.py --selftest-only)",
            "selftest_cold_s": run["wall_s"],
            "compile_s": round(compiled, 2),
            "kernels": dict(rows),
        }
        Path(out).write_text(json.dumps(doc, indent=1) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--params", default="{}", help="parameters of the design as JSON (default: the defaults)")
    ap.add_argument("--out", help="write the runs as JSON here")
    ap.add_argument("--selftest-only", action="store_true", help="only the selftest with an empty cache")
    args = ap.parse_args(argv)
    params = json.loads(args.params)
    if args.selftest_only:
        return _selftest_only(args.out)
    with tempfile.TemporaryDirectory() as tmp:
        cold = _run("design", f"{tmp}/cache1", Path(tmp) / "a", params)
        warm = _run("design", f"{tmp}/cache1", Path(tmp) / "b", params)
        selftest = _run("selftest", f"{tmp}/cache2", Path(tmp) / "c", params)
        after = _run("design", f"{tmp}/cache2", Path(tmp) / "d", params)
    rows = _per_kernel(cold)
    compiled = sum(k["seconds"] for _, k in rows)
    print(
        f"design, nothing compiled: {cold['wall_s']:.1f} s ({compiled:.1f} s compiling {len(rows)} kernels); "
        f"warm: {warm['wall_s']:.1f} s; selftest from nothing: {selftest['wall_s']:.1f} s, "
        f"then the design: {after['wall_s']:.1f} s ({len(after['compiles'])} kernels still compiled)"
    )
    if args.out:
        doc = {
            "what": "numba compile seconds per kernel in the default design with an empty cache (tools/compile_times.py)",
            "params": params,
            "design_cold_s": cold["wall_s"],
            "design_warm_s": warm["wall_s"],
            "selftest_cold_s": selftest["wall_s"],
            "design_after_selftest_s": after["wall_s"],
            "compiled_after_selftest": [c["kernel"] for c in after["compiles"]],
            "kernels": dict(rows),
        }
        Path(args.out).write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    main()
