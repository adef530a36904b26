"""Benchmark: per-stage seconds and peak memory for a list of models and grid sizes.

Each (model, resolution) runs in a fresh process, so peak memory is that run's own. Writes
JSON (one record per run, plus medians when --repeat > 1) and prints a table.

    .venv/bin/python tools/bench.py                         # every shared model, default grid
    .venv/bin/python tools/bench.py --models knot_tube.obj bunny_zipper_subdiv_1M.ply \\
        --resolutions 128 256 --repeat 3 --out bench.json
    .venv/bin/python tools/bench.py --stages load,grid,solid ...   # stage 1 only
    .venv/bin/python tools/bench.py --models knot_tube.obj fertility_genus4.off --voxel-sizes 1 \
        --repeat 3 --out docs/bench_parts_1mm.json             # the fabrication target (issue 11)
    .venv/bin/python tools/bench.py --command --models knot_tube.obj --voxel-sizes 1 --repeat 3 \
        --out docs/bench_command_1mm.json                     # the same as `vdbmold design` runs it

Each record holds the stages' seconds, the fabrication stage's own steps (`parts_timings`: side
field, pieces, shells, metamolds, checks, ...), peak memory, and whether every part passed its
checks, with the boolean path of each silicone piece.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from common import DATA, require_meshes

ROOT = Path(__file__).resolve().parents[1]
SHARED = DATA

CHILD = r"""
import json, sys, time
from vdbmold import pipeline
from vdbmold import memory
from vdbmold.errors import VdbmoldError
path, size, res = sys.argv[1], float(sys.argv[2]), sys.argv[3]
stages = sys.argv[4].split(",") if len(sys.argv) > 4 and sys.argv[4] else None
params = json.loads(sys.argv[5]) if len(sys.argv) > 5 else {}
per_stage = len(sys.argv) > 6 and sys.argv[6] == "memory"
params.update({"voxel_size": float(res[:-2])} if res.endswith("mm") else {"resolution": int(res)})


class StageMemory:
    # per stage: RSS at its start and end and its peak RSS (memory.window_peak_mb, reset at the
    # stage's start), MB
    def __init__(self):
        self.base = memory.resident_mb()
        self.stages = {}

    def __call__(self, stage, event, seconds):
        if event == "start":
            memory.reset_peak()
            self.stages[stage] = {"rss_start_mb": memory.resident_mb()}
        else:
            self.stages[stage].update(rss_end_mb=memory.resident_mb(), peak_mb=memory.window_peak_mb())


probe = StageMemory() if per_stage else None
t0 = time.perf_counter()
try:
    d = pipeline.run(path, params, size=size, stages=stages, progress=probe)
    rec = {"ok": True, "timings": d.timings, "grid": list(d.grid.shape), "voxel_size": d.grid.voxel_size,
           "triangles": d.mesh.report.triangles}
    if probe is not None:
        n = d.grid.n_voxels
        rec["memory"] = {"voxels": n, "base_rss_mb": probe.base, "stages": probe.stages,
                         "estimate_mb": d.memory_estimate["peak_mb"] if d.has("memory_estimate") else None}
        for st in probe.stages.values():
            # what the stage itself adds at its peak, and the whole run's peak above the base, per voxel
            st["increment_bytes_per_voxel"] = (st["peak_mb"] - st["rss_start_mb"]) * 2 ** 20 / n
            st["above_base_bytes_per_voxel"] = (st["peak_mb"] - probe.base) * 2 ** 20 / n
    if d.has("parts_report"):
        rec["parts_timings"] = d.parts_report["timings"]
        rec["parts_ok"] = d.fabrication_json["ok"]
        rec["failed_checks"] = [c["name"] for c in d.fabrication_json["checks"] if not c["ok"]]
        rec["silicone_paths"] = [d.parts_json[f"silicone_{k}"]["boolean"]["path"] for k in (1, 2)]
except VdbmoldError as exc:
    rec = {"ok": False, "error": str(exc)}
rec["total_s"] = time.perf_counter() - t0
rec["peak_memory_mb"] = memory.peak_memory_mb()
if probe is not None and probe.stages:  # resetting VmHWM resets ru_maxrss too: the run's peak is its stages'
    rec["peak_memory_mb"] = max(st.get("peak_mb", 0.0) for st in probe.stages.values())
print("BENCH" + json.dumps(rec))
"""


def run_command(path, size, res, extra=()):
    """One `vdbmold design` in a fresh process, as a user runs it (files and report written):
    its wall clock and peak memory (its own rusage, os.wait4), the stages' seconds from its
    design.json, and the rest (start, writing the files, the report) as `files_and_report`."""
    import os
    import shutil
    import tempfile

    out = Path(tempfile.mkdtemp(prefix="vdbmold_bench_")) / "design"
    grid = ["--voxel-size", str(float(res[:-2]))] if str(res).endswith("mm") else ["--resolution", str(res)]
    cmd = [
        sys.executable,
        "-m",
        "vdbmold",
        "design",
        str(path),
        "-o",
        str(out),
        "--size",
        str(size),
        "--quiet",
        *grid,
        *extra,
    ]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode(errors="replace").strip()
    proc.returncode = os.waitstatus_to_exitcode(status)
    try:
        doc = json.loads((out / "design.json").read_text())
    except (OSError, ValueError):
        shutil.rmtree(out.parent, ignore_errors=True)
        return {"ok": False, "error": err.splitlines()[-1:] or [f"exit status {proc.returncode}"]}
    shutil.rmtree(out.parent, ignore_errors=True)
    timings = dict(doc.get("timings", {}))
    timings["files_and_report"] = wall - sum(timings.values())
    fab = doc.get("fabrication") or {}
    rec = {
        "ok": True,
        "timings": timings,
        "total_s": wall,
        "peak_memory_mb": usage.ru_maxrss / 1024,
        "exit_status": proc.returncode,
        "grid": doc.get("grid", {}).get("shape"),
        "triangles": (doc.get("input") or {}).get("triangles"),
    }
    if "parts_timings" in doc:
        rec["parts_timings"] = doc["parts_timings"]
        rec["parts_ok"] = bool(fab.get("ok"))
        rec["failed_checks"] = [c["name"] for c in fab.get("checks", []) if not c["ok"]]
        rec["silicone_paths"] = [doc["parts"][f"silicone_{k}"]["boolean"]["path"] for k in (1, 2)]
    return rec


def run_one(path, size, res, stages="", params="{}", memory=False):
    """One run in a fresh process; `res` is a resolution (voxels) or a voxel size ("1.0mm").
    With `memory`, each stage's RSS at its start and end and its own peak (Linux /proc)."""
    r = subprocess.run(
        [sys.executable, "-c", CHILD, str(path), str(size), str(res), stages, params, "memory" if memory else ""],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    for line in r.stdout.splitlines():
        if line.startswith("BENCH"):
            return json.loads(line[5:])
    return {"ok": False, "error": (r.stderr or r.stdout).strip().splitlines()[-1:] or ["crashed"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="*", help="files in the shared catalog, or paths (default: all)")
    ap.add_argument("--resolutions", nargs="*", type=int, default=[200], help="voxels across the mold")
    ap.add_argument("--voxel-sizes", nargs="*", type=float, help="voxel sizes in mm (instead of --resolutions)")
    ap.add_argument("--params", default="{}", help='more parameters as JSON, e.g. \'{"booleans": "voxel"}\'')
    ap.add_argument("--repeat", type=int, default=1, help="runs per case; medians are reported")
    ap.add_argument(
        "--stages", default="", help="comma-separated stages to run (default: all), e.g. load,grid,solid for stage 1"
    )
    ap.add_argument(
        "--memory",
        action="store_true",
        help="also measure each stage's peak RSS (Linux): per stage its increment and the run's "
        "peak above the base, over the voxel count, and fit memory and time against it "
        "(docs/memory.md)",
    )
    ap.add_argument(
        "--command",
        action="store_true",
        help="time the whole `vdbmold design` command instead (its files and report written; "
        "wall clock, peak memory of the process); --stages, --params and --memory do not apply",
    )
    ap.add_argument("--out", default="bench.json")
    args = ap.parse_args(argv)
    require_meshes()
    if args.command and (args.stages or args.params != "{}" or args.memory):
        ap.error("--command times the command as a user runs it: no --stages, --params or --memory")

    catalog = {e["file"]: e for e in json.loads((SHARED / "catalog.json").read_text())}
    names = args.models or sorted(catalog)
    cases = []
    for name in names:
        if name in catalog:
            cases.append((name, SHARED / "meshes" / name, catalog[name]["suggested_size_mm"]))
        else:
            cases.append((Path(name).name, Path(name), 150.0))
    records = []
    for name, path, size in cases:
        grids = [f"{v:g}mm" for v in args.voxel_sizes] if args.voxel_sizes else args.resolutions
        for res in grids:
            runs = [
                run_command(path, size, res)
                if args.command
                else run_one(path, size, res, args.stages, args.params, args.memory)
                for _ in range(args.repeat)
            ]
            ok = [r for r in runs if r.get("ok")]
            rec = {"model": name, "size_mm": size, "resolution": res, "runs": runs}
            if ok:
                stages = ok[0]["timings"].keys()
                rec["median_s"] = {s: statistics.median(r["timings"][s] for r in ok) for s in stages}
                rec["median_total_s"] = statistics.median(r["total_s"] for r in ok)
                rec["median_peak_memory_mb"] = statistics.median(r["peak_memory_mb"] for r in ok)
                if all("parts_timings" in r for r in ok):
                    steps = ok[0]["parts_timings"].keys()
                    rec["median_parts_s"] = {
                        s: statistics.median(r["parts_timings"].get(s, 0.0) for r in ok) for s in steps
                    }
                    rec["parts_ok"] = all(r["parts_ok"] for r in ok)
                rec["grid"] = ok[0]["grid"]
                rec["triangles"] = ok[0]["triangles"]
                if args.memory:
                    rec["voxels"] = ok[0]["memory"]["voxels"]
                    rec["estimate_mb"] = ok[0]["memory"]["estimate_mb"]
                    rec["median_stage_peak_mb"] = {
                        s: statistics.median(r["memory"]["stages"][s]["peak_mb"] for r in ok) for s in stages
                    }
            else:
                rec["error"] = runs[0].get("error")
            records.append(rec)
            _print_row(rec)
    doc = {
        "when": time.strftime("%Y-%m-%d %H:%M:%S"),
        "python": sys.version.split()[0],
        "what": "the vdbmold design command, files and report written" if args.command else "pipeline.run",
        "machine_cores": __import__("os").cpu_count(),
        "records": records,
    }
    if args.memory:
        doc["scaling"] = scaling(records)
        _print_scaling(doc["scaling"])
    Path(args.out).write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {args.out}")


def _fit(x, y):
    """Least-squares (slope, intercept) of y against x."""
    import numpy as np

    if len(x) < 2:
        return None, None
    a, b = np.polyfit(np.asarray(x, float), np.asarray(y, float), 1)
    return float(a), float(b)


def scaling(records):
    """Per model and stage, over its grid sizes: the peak RSS above the run's base, fitted as
    intercept + bytes per voxel x N, and the time fitted as t ~ N^a (log-log)."""
    import math

    out = {}
    for model in dict.fromkeys(r["model"] for r in records):
        recs = [r for r in records if r["model"] == model and "voxels" in r]
        if len(recs) < 2:
            continue
        n = [r["voxels"] for r in recs]
        m = {}
        stages = [s for s in recs[0]["median_s"] if all(s in r["median_s"] for r in recs)]
        for s in stages + ["total"]:
            if s == "total":
                t = [r["median_total_s"] for r in recs]
                mem = [r["median_peak_memory_mb"] - r["runs"][0]["memory"]["base_rss_mb"] for r in recs]
            else:
                t = [r["median_s"][s] for r in recs]
                mem = [r["median_stage_peak_mb"][s] - r["runs"][0]["memory"]["base_rss_mb"] for r in recs]
            slope, icpt = _fit(n, [x * 2**20 for x in mem])
            ok = [(a, b) for a, b in zip(n, t) if b > 0.005]
            a_t, _ = _fit([math.log(a) for a, _ in ok], [math.log(b) for _, b in ok]) if len(ok) >= 2 else (None, None)
            m[s] = {
                "bytes_per_voxel": slope,
                "intercept_mb": None if icpt is None else icpt / 2**20,
                "time_exponent": a_t,
            }
        analysis = [s for s in stages if s not in ("load", "grid", "parts")]
        ta = [sum(r["median_s"][s] for s in analysis) for r in recs]
        m["analysis"] = {
            "stages": analysis,
            "seconds": ta,
            "time_exponent": _fit([math.log(x) for x in n], [math.log(x) for x in ta])[0],
        }
        out[model] = {"voxels": n, "stages": m}
    return out


def _print_scaling(sc):
    for model, e in sc.items():
        print(f"{model}: voxels {', '.join(f'{x / 1e6:.2f} M' for x in e['voxels'])}")
        for s, f in e["stages"].items():
            if s == "analysis":
                print(f"  analysis stages: time ~ N^{f['time_exponent']:.2f}")
                continue
            bpv = (
                f"{f['bytes_per_voxel']:7.1f} B/voxel + {f['intercept_mb']:6.0f} MB"
                if f["bytes_per_voxel"] is not None
                else ""
            )
            te = f"time ~ N^{f['time_exponent']:.2f}" if f["time_exponent"] is not None else ""
            print(f"  {s:<10} peak above base {bpv}   {te}")


def _print_row(rec):
    if "median_s" not in rec:
        print(f"{rec['model']:<34} {rec['resolution']!s:>5}  failed: {str(rec.get('error'))[:70]}")
        return
    st = "  ".join(f"{k} {v:6.2f}" for k, v in rec["median_s"].items())
    g = "x".join(map(str, rec["grid"]))
    print(
        f"{rec['model']:<34} {rec['resolution']!s:>5} {g:>13}  {st}  total {rec['median_total_s']:6.2f} s"
        f"  peak {rec['median_peak_memory_mb']:6.0f} MB"
    )
    if "median_parts_s" in rec:
        print(
            f"{'':<34} parts: "
            + "  ".join(f"{k} {v:.2f}" for k, v in rec["median_parts_s"].items())
            + f"  checks passed: {rec['parts_ok']}"
        )


if __name__ == "__main__":
    main()
