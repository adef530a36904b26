"""Benchmark: per-stage seconds and peak memory for a list of models and grid sizes.

Each (model, resolution) runs in a fresh process, so peak memory is that run's own. Writes
JSON (one record per run, plus medians when --repeat > 1) and prints a table.

    .venv/bin/python tools/bench.py                         # every shared model, default grid
    .venv/bin/python tools/bench.py --models knot_tube.obj bunny_zipper_subdiv_1M.ply \\
        --resolutions 128 256 --repeat 3 --out bench.json
    .venv/bin/python tools/bench.py --stages load,grid,solid ...   # stage 1 only
    .venv/bin/python tools/bench.py --models knot_tube.obj fertility_genus4.off --voxel-sizes 1 \
        --repeat 3 --out docs/bench_parts_1mm.json             # the fabrication target (issue 11)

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

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"

CHILD = r"""
import json, sys, time
from vdbmold import pipeline
from vdbmold.errors import VdbmoldError
path, size, res = sys.argv[1], float(sys.argv[2]), sys.argv[3]
stages = sys.argv[4].split(",") if len(sys.argv) > 4 and sys.argv[4] else None
params = json.loads(sys.argv[5]) if len(sys.argv) > 5 else {}
params.update({"voxel_size": float(res[:-2])} if res.endswith("mm") else {"resolution": int(res)})
t0 = time.perf_counter()
try:
    d = pipeline.run(path, params, size=size, stages=stages)
    rec = {"ok": True, "timings": d.timings, "grid": list(d.grid.shape), "voxel_size": d.grid.voxel_size,
           "triangles": d.mesh.report.triangles}
    if d.has("parts_report"):
        rec["parts_timings"] = d.parts_report["timings"]
        rec["parts_ok"] = d.fabrication_json["ok"]
        rec["failed_checks"] = [c["name"] for c in d.fabrication_json["checks"] if not c["ok"]]
        rec["silicone_paths"] = [d.parts_json[f"silicone_{k}"]["boolean"]["path"] for k in (1, 2)]
except VdbmoldError as exc:
    rec = {"ok": False, "error": str(exc)}
rec["total_s"] = time.perf_counter() - t0
rec["peak_memory_mb"] = pipeline.peak_memory_mb()
print("BENCH" + json.dumps(rec))
"""


def run_one(path, size, res, stages="", params="{}"):
    """One run in a fresh process; `res` is a resolution (voxels) or a voxel size ("1.0mm")."""
    r = subprocess.run([sys.executable, "-c", CHILD, str(path), str(size), str(res), stages, params],
                       capture_output=True, text=True, cwd=ROOT)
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
    ap.add_argument("--stages", default="", help="comma-separated stages to run (default: all), "
                    "e.g. load,grid,solid for stage 1")
    ap.add_argument("--out", default="bench.json")
    args = ap.parse_args(argv)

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
            runs = [run_one(path, size, res, args.stages, args.params) for _ in range(args.repeat)]
            ok = [r for r in runs if r.get("ok")]
            rec = {"model": name, "size_mm": size, "resolution": res, "runs": runs}
            if ok:
                stages = ok[0]["timings"].keys()
                rec["median_s"] = {s: statistics.median(r["timings"][s] for r in ok) for s in stages}
                rec["median_total_s"] = statistics.median(r["total_s"] for r in ok)
                rec["median_peak_memory_mb"] = statistics.median(r["peak_memory_mb"] for r in ok)
                if all("parts_timings" in r for r in ok):
                    steps = ok[0]["parts_timings"].keys()
                    rec["median_parts_s"] = {s: statistics.median(r["parts_timings"].get(s, 0.0) for r in ok)
                                             for s in steps}
                    rec["parts_ok"] = all(r["parts_ok"] for r in ok)
                rec["grid"] = ok[0]["grid"]
                rec["triangles"] = ok[0]["triangles"]
            else:
                rec["error"] = runs[0].get("error")
            records.append(rec)
            _print_row(rec)
    doc = {"when": time.strftime("%Y-%m-%d %H:%M:%S"), "python": sys.version.split()[0],
           "machine_cores": __import__("os").cpu_count(), "records": records}
    Path(args.out).write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {args.out}")


def _print_row(rec):
    if "median_s" not in rec:
        print(f"{rec['model']:<34} {str(rec['resolution']):>5}  failed: {str(rec.get('error'))[:70]}")
        return
    st = "  ".join(f"{k} {v:6.2f}" for k, v in rec["median_s"].items())
    g = "x".join(map(str, rec["grid"]))
    print(f"{rec['model']:<34} {str(rec['resolution']):>5} {g:>13}  {st}  total {rec['median_total_s']:6.2f} s"
          f"  peak {rec['median_peak_memory_mb']:6.0f} MB")
    if "median_parts_s" in rec:
        print(f"{'':<34} parts: " + "  ".join(f"{k} {v:.2f}" for k, v in rec["median_parts_s"].items())
              + f"  checks passed: {rec['parts_ok']}")


if __name__ == "__main__":
    main()
