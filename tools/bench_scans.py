"""Benchmark and checks for scans (issue 12): overlapping range scans made from a closed model.

    .venv/bin/python tools/bench_scans.py --out docs/bench_scans.json          # the benchmark
    .venv/bin/python tools/bench_scans.py --parting --out docs/parting_surface.json

The benchmark makes about 700 k triangles in ten overlapping scans of the shared closed bunny
(150 mm, sitting on the table; vdbmold.scan_sim, seed 0), writes them to a temporary PLY and
runs, each in a fresh process (so that peak memory is that run's own): stage 1 (load, grid,
solid) at 1 mm, the whole design at 1 mm, and the whole design of the closed bunny it was
scanned from, for the volume and the hidden-area fraction. `--methods` adds the reference:
the winding number by the tree alone on the voxels that need it (winding.inside_on_grid),
against the Poisson solve, with their agreement. `--repeat N` reports medians.

`--parting` compares, on the shared closed models, the parting stage on the input's triangles
(before issue 12) and on the solid's surface (after), in one process: hidden-area fractions
and seconds.

`--table` designs synthetic scans of vdbmold's own models (eight scans of the critter, the
vessel missing its base) beside the closed models at 2 and 1 mm, and stage 1 of the one-sided
and the shared open scans: the table of docs/scans.md.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import DATA, require_meshes

ROOT = Path(__file__).resolve().parents[1]
SHARED = DATA

CHILD = r"""
import json, sys, time
from vdbmold import pipeline
from vdbmold.memory import peak_memory_mb
path, h, stages = sys.argv[1], float(sys.argv[2]), sys.argv[3]
t0 = time.perf_counter()
d = pipeline.run(path, {"voxel_size": h}, stages=stages.split(",") if stages else None)
rec = {"timings": d.timings, "total_s": round(time.perf_counter() - t0, 3), "grid": list(d.grid.shape),
       "triangles": d.mesh.report.triangles, "volume_mm3": d.solid_report["volume_mm3"],
       "invented_share": d.solid_report["invented_share"], "peak_memory_mb": round(peak_memory_mb(), 1)}
if d.has("parting"):
    rec["hidden_area_fraction"] = d.parting.hidden_fraction
if d.has("pieces"):
    rec["betti"] = [p["betti"] for p in d.pieces]
print("BENCH" + json.dumps(rec))
"""

METHODS = r"""
import json, sys, time
import numpy as np
from vdbmold import config
from vdbmold.analysis import solid, winding
from vdbmold.io import load
from vdbmold.grid import grid_for_bounds
from vdbmold.kernels.fast_winding import mark_near
m = load.load(sys.argv[1])
g = grid_for_bounds(np.array([m.vertices.min(0), m.vertices.max(0)]), 20.0, voxel_size=float(sys.argv[2]))
tree = winding.WindingTree(m.vertices, m.faces, 1.0 / winding.layer_counts(m.vertices, m.faces))
near = mark_near(tree.tri, np.asarray(g.origin), g.voxel_size, np.asarray(g.shape))
t = time.perf_counter(); w = winding.poisson_winding(tree, g)
ins, rep = winding.winding_field(w, tree, g, near); tp = time.perf_counter() - t
t = time.perf_counter(); ref, _, rrep = winding.inside_on_grid(tree, g, near); tr = time.perf_counter() - t
print("BENCH" + json.dumps({"poisson_s": round(tp, 3), "tree_lattice_s": round(tr, 3),
                            "tree_lattice_evaluated_voxels": rrep["evaluated_voxels"],
                            "poisson_exact_voxels": rep["exact_voxels"], "voxels": int(np.prod(g.shape)),
                            "disagreeing_voxels": int((ins != ref).sum()), "inside_voxels": int(ref.sum())}))
"""


def child(code, *args):
    r = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, cwd=ROOT)
    for line in r.stdout.splitlines():
        if line.startswith("BENCH"):
            return json.loads(line[5:])
    return {"error": (r.stderr or r.stdout).strip().splitlines()[-1:] or ["crashed"]}


def bunny_scans(folder: Path, triangles: int, seed: int):
    """The upright closed bunny (150 mm) and ten overlapping scans of it, as PLY files."""
    import numpy as np
    import trimesh

    from vdbmold.io import load
    from vdbmold.synthetic import scan_sim

    v, f = load.read_mesh(SHARED / "meshes" / "stanford_bunny_closed_hr.obj")
    v, f, _ = load._weld(v, f)
    v = v * 150.0 / np.ptp(v, axis=0).max()
    v = np.column_stack([v[:, 0], -v[:, 2], v[:, 1]])  # its up (y) becomes z: it sits on the table
    per_scan = triangles // 10
    for _ in range(3):  # the scanner's sampling step is set from a coarse view; correct it
        sv, sf, patch = scan_sim.range_scans(v, f, scans=10, triangles=per_scan, seed=seed)
        per_scan = int(per_scan * triangles / len(sf))
        if abs(len(sf) / triangles - 1) < 0.03:
            break
    trimesh.Trimesh(v, f, process=False).export(folder / "bunny_closed.ply")
    trimesh.Trimesh(sv, sf, process=False).export(folder / "bunny_scans.ply")
    return {
        "closed_volume_mm3": float(trimesh.Trimesh(v, f).volume),
        "scan_triangles": int(len(sf)),
        "scans": 10,
        "stray_triangles": int((patch < 0).sum()),
        "seed": seed,
    }


def median_of(runs):
    if len(runs) == 1 or any("error" in r for r in runs):
        return runs[0]
    out = dict(runs[0])
    for key in ("total_s", "peak_memory_mb"):
        out[key] = statistics.median(r[key] for r in runs)
    out["timings"] = {k: statistics.median(r["timings"][k] for r in runs) for k in runs[0]["timings"]}
    out["runs"] = [r["total_s"] for r in runs]
    return out


def benchmark(args):
    doc = {"machine_note": "2 cores, shared; medians of --repeat runs", "voxel_size_mm": args.voxel_size}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        doc["input"] = bunny_scans(tmp, args.triangles, args.seed)
        scans, closed = tmp / "bunny_scans.ply", tmp / "bunny_closed.ply"
        doc["stage1"] = median_of([child(CHILD, scans, args.voxel_size, "load,grid,solid") for _ in range(args.repeat)])
        doc["design"] = median_of([child(CHILD, scans, args.voxel_size, "") for _ in range(args.repeat)])
        doc["closed_design"] = child(CHILD, closed, args.voxel_size, "")
        if args.methods:
            doc["methods"] = child(METHODS, scans, args.voxel_size)
    s1, d, c = doc["stage1"], doc["design"], doc["closed_design"]
    if "error" not in d and "error" not in c:
        doc["volume_error"] = d["volume_mm3"] / doc["input"]["closed_volume_mm3"] - 1
        doc["closed_volume_error"] = c["volume_mm3"] / doc["input"]["closed_volume_mm3"] - 1
    print(f"{doc['input']['scan_triangles']} triangles in 10 scans, {args.voxel_size} mm voxels")
    if "error" not in s1:
        print(
            f"  solidified (load + grid + solid): {s1['timings']['load'] + s1['timings']['grid'] + s1['timings']['solid']:.1f} s "
            f"(load {s1['timings']['load']:.1f}, solid {s1['timings']['solid']:.1f}), peak {s1['peak_memory_mb']:.0f} MB"
        )
    for name in ("design", "closed_design"):
        r = doc[name]
        if "error" in r:
            print(f"  {name}: FAILED {r['error']}")
            continue
        print(
            f"  {name}: {r['total_s']:.1f} s, peak {r['peak_memory_mb']:.0f} MB, volume {r['volume_mm3'] / 1000:.1f} cm^3, "
            f"hidden {r['hidden_area_fraction']:.1%}, invented {r['invented_share']:.1%}, pieces {r['betti']}"
        )
    if "volume_error" in doc:
        print(f"  volume error: scans {doc['volume_error']:+.2%}, closed {doc['closed_volume_error']:+.2%}")
    if "methods" in doc:
        print(f"  methods: {doc['methods']}")
    return doc


def parting_compare(args):
    """The parting stage on the input's triangles and on the solid's surface, shared closed models."""
    from vdbmold import pipeline
    from vdbmold.analysis import parting

    catalog = json.loads((SHARED / "catalog.json").read_text())
    rows = []
    for e in catalog:
        if not e["watertight"] or (args.models and e["file"] not in args.models):
            continue
        d = pipeline.run(
            SHARED / "meshes" / e["file"],
            {"resolution": args.resolution},
            size=e["suggested_size_mm"],
            stages=["load", "grid", "solid"],
        )
        row = {
            "model": e["file"],
            "voxel_size": d.grid.voxel_size,
            "input_triangles": int(len(d.mesh.faces)),
            "surface_triangles": int(len(d.object_surface[1])),
        }
        for key, (v, f) in (("input", (d.mesh.vertices, d.mesh.faces)), ("surface", d.object_surface)):
            times = []
            for _ in range(args.repeat):
                t = time.perf_counter()
                pd = parting.parting_directions(v, f, k=256, samples=20000)
                times.append(time.perf_counter() - t)
            row[key] = {
                "hidden_area_fraction": pd.hidden_fraction,
                "best_single": pd.best_single_hidden_fraction,
                "d1": pd.d1.tolist(),
                "d2": pd.d2.tolist(),
                "seconds": statistics.median(times),
            }
        rows.append(row)
        print(
            f"  {e['file']:<30} hidden {row['input']['hidden_area_fraction']:6.2%} -> {row['surface']['hidden_area_fraction']:6.2%}"
            f"  single {row['input']['best_single']:6.2%} -> {row['surface']['best_single']:6.2%}"
            f"  {row['input']['seconds']:5.2f} s -> {row['surface']['seconds']:5.2f} s"
            f"  ({row['input_triangles']} -> {row['surface_triangles']} triangles)"
        )
    return {"resolution": args.resolution, "repeat": args.repeat, "models": rows}


def table(args):
    """docs/scans.md's table: synthetic scans against their closed models, and the shared scans."""
    import trimesh

    from vdbmold import pipeline
    from vdbmold.errors import InputError
    from vdbmold.synthetic import scan_sim, shapes

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)

        def save(name, v, f):
            trimesh.Trimesh(v, f, process=False).export(tmp / name)
            return tmp / name

        cv, cf = shapes.critter(h=1.0)
        sv, sf, _ = scan_sim.range_scans(cv, cf, scans=8, triangles=8000, seed=1)
        ov, of, _ = scan_sim.range_scans(cv, cf, scans=1, triangles=8000, stray=0, seed=2)
        vv, vf = shapes.vessel(wall=6.0, base=8.0, h=1.0)
        bv, bf = scan_sim.remove_base(vv, vf)
        cases = [
            ("critter, 8 scans", save("c.stl", cv, cf), save("cs.ply", sv, sf), trimesh.Trimesh(cv, cf).volume),
            ("vessel, base removed", save("v.stl", vv, vf), save("vb.ply", bv, bf), trimesh.Trimesh(vv, vf).volume),
        ]
        for name, closed, scan, vol in cases:
            for h in (2.0, 1.0):
                dc = pipeline.run(closed, {"voxel_size": h})
                ds = pipeline.run(scan, {"voxel_size": h})
                rows.append(
                    {
                        "case": name,
                        "voxel_size": h,
                        "triangles": ds.mesh.report.triangles,
                        "volume_error": ds.solid_report["volume_mm3"] / vol - 1,
                        "closed_volume_error": dc.solid_report["volume_mm3"] / vol - 1,
                        "hidden": ds.parting.hidden_fraction,
                        "closed_hidden": dc.parting.hidden_fraction,
                        "invented": ds.solid_report["invented_share"],
                        "closed_invented": dc.solid_report["invented_share"],
                        "betti": [p["betti"] for p in ds.pieces],
                    }
                )
                print(rows[-1], flush=True)
        for name, path, size in [
            ("critter, one scan", save("co.ply", ov, of), None),
            ("bun000 (one range scan)", SHARED / "meshes" / "bunny_rangescan_bun000.ply", 150),
            ("birdbath (photogrammetry)", SHARED / "meshes" / "birdbath_sfm_scan.ply", 200),
            ("bunny with holes", SHARED / "meshes" / "stanford_bunny_zipper_holes.ply", 150),
        ]:
            try:
                d = pipeline.run(path, {"max_invented": 1.0}, size=size, stages=["load", "grid", "solid"])
                rows.append(
                    {
                        "case": name,
                        "voxel_size": d.grid.voxel_size,
                        "invented": d.solid_report["invented_share"],
                        "volume_mm3": d.solid_report["volume_mm3"],
                    }
                )
            except InputError as exc:
                rows.append({"case": name, "error": str(exc)})
            print(rows[-1], flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--triangles", type=int, default=700000, help="triangles in the ten scans (default 700000)")
    ap.add_argument("--voxel-size", type=float, default=1.0, help="mm (default 1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=1, help="runs per case; medians are reported")
    ap.add_argument(
        "--methods", action="store_true", help="also time the tree-only reference against the Poisson solve"
    )
    ap.add_argument(
        "--parting", action="store_true", help="compare parting on input triangles and on the solid's surface"
    )
    ap.add_argument("--models", nargs="*", help="with --parting: catalog files (default: every closed one)")
    ap.add_argument("--resolution", type=int, default=200, help="with --parting: grid resolution (default 200)")
    ap.add_argument("--table", action="store_true", help="the synthetic and shared scans of docs/scans.md")
    ap.add_argument("--out", default="bench_scans.json")
    args = ap.parse_args(argv)
    require_meshes()
    doc = parting_compare(args) if args.parting else table(args) if args.table else benchmark(args)
    Path(args.out).write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
