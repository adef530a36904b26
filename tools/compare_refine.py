"""Multiresolution against a uniform fine run (issue 15): `--refine N` on shared models.

For each model and voxel size, the analysis (load to smoothing, no parts) runs once on the uniform
fine grid and once per refine factor, each in this process, one after the other. Per run it
reports the seconds of the stages the refinement changes (escape, cuts, release) and of the whole
analysis, the release check, the membrane area and patch count; per refined run, against the
uniform one: the share of Omega with the same side, the distance from each run's parting faces
to the other's (refine.agreement, in fine voxels) and between the two smoothed parting surfaces
(the vertices of one to the triangles of the other). As a baseline, a uniform run on the coarse
grid alone, its smoothed parting surface against the fine run's. Writes JSON and prints a
Markdown table.

    .venv/bin/python tools/compare_refine.py --models knot_tube.obj fertility_genus4.off \
        --voxel-sizes 1 0.5 --refine 2 4 --out docs/refine.json

`--band W ...` runs each refined design once per band width (config.REFINE_BAND, in coarse
voxels; a width wider than the silicone makes the band all of Omega, which must give the uniform
run's sides). `--shifted F ...` adds, per model and voxel size, a uniform run on the fine grid with
its origin moved by F voxels (times (1, 0.7, 0.4) along x, y, z): how far the uniform method's own
parting surface moves when the grid does, the floor for "within one fine voxel" (docs/refine.md);
compared only where the moved grid gives the same pair of parting directions (a near tie between
two pairs, which a symmetric object has, can go either way: that is another design).

    .venv/bin/python tools/compare_refine.py --models knot_tube.obj fertility_genus4.off \
        --voxel-sizes 1 0.5 --refine 2 --band 2 4 10 100 --shifted 0.5 0.25 0.1 --out docs/refine_band.json
"""

from __future__ import annotations

import argparse
import contextlib
import json
import platform
import time
from pathlib import Path

import numpy as np
import trimesh
from common import DATA, require_meshes
from scipy.spatial import cKDTree

from vdbmold import config, pipeline
from vdbmold.analysis import (
    cut_mesh,
    refine,
)
from vdbmold.grid import Grid

ROOT = Path(__file__).resolve().parents[1]
SHARED = DATA


ANALYSIS = ["load", "grid", "solid", "parting", "hull", "escape", "cuts", "release", "membranes", "smoothing"]
CHANGED = ("escape", "cuts", "release")


SHIFT_AXES = (1.0, 0.7, 0.4)


@contextlib.contextmanager
def shifted_grid(fraction: float):
    """The pipeline's grid with its origin moved by `fraction` voxels times SHIFT_AXES (the same
    voxel size and shape): the fine method against itself on another placement of its lattice."""
    make = pipeline.grid_for_bounds

    def moved(*args, **kw):
        g = make(*args, **kw)
        return Grid(g.voxel_size, tuple(o + fraction * g.voxel_size * f for o, f in zip(g.origin, SHIFT_AXES)), g.shape)

    pipeline.grid_for_bounds = moved
    try:
        yield
    finally:
        pipeline.grid_for_bounds = make


@contextlib.contextmanager
def band_width(width):
    """config.REFINE_BAND set to `width` coarse voxels for the runs inside (None: as it is)."""
    old = config.REFINE_BAND
    if width is not None:
        config.REFINE_BAND = int(width)
    try:
        yield
    finally:
        config.REFINE_BAND = old


def one(path, size, h, n):
    t0 = time.perf_counter()
    d = pipeline.run(path, {"voxel_size": h, "refine": n, "parts": False}, size=size, stages=ANALYSIS)
    wall = time.perf_counter() - t0
    mr = d.membrane_report
    rec = {
        "refine": n,
        "seconds": {k: round(v, 3) for k, v in d.timings.items()},
        "changed_stages_s": round(sum(d.timings[k] for k in CHANGED), 3),
        "analysis_s": round(wall, 3),
        "balls": bool(d.release_report["balls"]),
        "betti": [p["betti"] for p in d.pieces],
        "release_steps": [s["step"] for s in d.release_report["steps"]],
        "membrane_area_mm2": round(mr["membrane_area_mm2"], 1),
        "membrane_patches": mr["membrane_count"],
        "parting_area_mm2": round(mr["parting_area_mm2"], 1),
        "omega_voxels": int(d.hull_report["omega_voxels"]),
    }
    rec["parting_directions"] = [[round(float(x), 4) for x in d.parting.d1], [round(float(x), 4) for x in d.parting.d2]]
    if n > 1:
        rec["refine_report"] = d.escape_report["refine"]
        rec["cuts_report"] = d.cuts_report.get("coarse")
    c = d.cut_mesh.part(cut_mesh.TAG_PARTING)
    return rec, d.sides, (c.vertices, c.faces)


_TREES = {}


def mesh_distance(a, b, h) -> dict:
    """Distances (in voxels of h) from the vertices of the smoothed parting surface `a` to the
    surface `b` (its triangles subdivided to h / 4, so within h / 8 of the true distance; the tree
    of `b`'s points is kept for the next comparison with it)."""
    key = (id(b[0]), h)
    if key not in _TREES:
        _TREES[key] = (b, cKDTree(trimesh.remesh.subdivide_to_size(b[0], b[1], max_edge=h / 4)[0]))
    d, _ = _TREES[key][1].query(a[0], workers=-1)
    d = d / h
    return {
        "median": float(np.median(d)),
        "p95": float(np.percentile(d, 95)),
        "max": float(d.max()),
        "within_one_voxel": float((d <= 1.0).mean()),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="+", default=["knot_tube.obj", "fertility_genus4.off"])
    ap.add_argument("--voxel-sizes", nargs="+", type=float, default=[1.0])
    ap.add_argument("--refine", nargs="+", type=int, default=[2, 4])
    ap.add_argument(
        "--band", nargs="+", type=int, default=[None], help="band widths in coarse voxels (default: config.REFINE_BAND)"
    )
    ap.add_argument(
        "--shifted",
        nargs="+",
        type=float,
        default=[],
        help="uniform runs on the fine grid moved by these fractions of a voxel",
    )
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)
    require_meshes()
    catalog = json.loads((SHARED / "catalog.json").read_text())
    sizes = {m["file"]: m.get("suggested_size_mm") for m in catalog}
    records = []
    for model in a.models:
        path = SHARED / "meshes" / model
        for h in a.voxel_sizes:
            uni, side_u, mesh_u = one(path, sizes.get(model), h, 1)
            uni.update(model=model, voxel_size=h)
            records.append(uni)
            print(
                f"{model} {h} mm uniform: changed stages {uni['changed_stages_s']} s, analysis {uni['analysis_s']} s, "
                f"balls {uni['balls']}",
                flush=True,
            )
            for f in a.shifted:
                with shifted_grid(f):
                    sh, _, mesh_s = one(path, sizes.get(model), h, 1)
                same = sh["parting_directions"] == uni["parting_directions"]
                sh.update(model=model, voxel_size=h, shifted_voxels=f, same_directions=same)
                if same:  # another pair of directions is another design, not the same one moved
                    sh["parting_mesh_distance"] = {
                        "shifted_to_uniform": mesh_distance(mesh_s, mesh_u, h),
                        "uniform_to_shifted": mesh_distance(mesh_u, mesh_s, h),
                    }
                records.append(sh)
                print(
                    f"{model} {h} mm uniform on a grid moved {f} voxels: same directions {same}"
                    + (
                        f", smoothed within 1 voxel {sh['parting_mesh_distance']['shifted_to_uniform']['within_one_voxel']:.3f}"
                        if same
                        else ""
                    ),
                    flush=True,
                )
            for n in a.refine:
                # the baseline: a uniform run on the coarse grid alone, its parting surface against the fine one's
                coarse, _, mesh_c = one(path, sizes.get(model), h * n, 1)
                coarse.update(
                    model=model,
                    voxel_size=h * n,
                    baseline_for=n,
                    parting_mesh_distance={
                        "coarse_to_uniform": mesh_distance(mesh_c, mesh_u, h),
                        "uniform_to_coarse": mesh_distance(mesh_u, mesh_c, h),
                    },
                )
                records.append(coarse)
                for w in a.band:
                    with band_width(w):
                        rec, side_r, mesh_r = one(path, sizes.get(model), h, n)
                    rec.update(
                        model=model,
                        voxel_size=h,
                        band=config.REFINE_BAND if w is None else w,
                        agreement=refine.agreement(side_u, side_r, h),
                        parting_mesh_distance={
                            "refined_to_uniform": mesh_distance(mesh_r, mesh_u, h),
                            "uniform_to_refined": mesh_distance(mesh_u, mesh_r, h),
                        },
                        speedup_changed=round(uni["changed_stages_s"] / max(1e-9, rec["changed_stages_s"]), 2),
                        speedup_analysis=round(uni["analysis_s"] / max(1e-9, rec["analysis_s"]), 2),
                    )
                    records.append(rec)
                    ag = rec["agreement"]
                    print(
                        f"{model} {h} mm refine {n} band {rec['band']}: changed stages {rec['changed_stages_s']} s "
                        f"(x{rec['speedup_changed']}), balls {rec['balls']}, same side {ag['same_side_share']:.4f}, "
                        f"parting faces within 1 voxel {ag['refined_to_uniform']['within_one_voxel']:.3f}, smoothed "
                        f"{rec['parting_mesh_distance']['refined_to_uniform']['within_one_voxel']:.3f}",
                        flush=True,
                    )
    out = {
        "about": "tools/compare_refine.py: --refine N against the uniform fine grid, analysis only, one run each",
        "when": time.strftime("%Y-%m-%d %H:%M:%S"),
        "python": platform.python_version(),
        "records": records,
    }
    if a.out:
        a.out.write_text(json.dumps(out, indent=1))
    print(table(records))


def table(records) -> str:
    rows = [
        "| model | h (mm) | refine (band) | escape + cuts + release (s) | analysis (s) | balls | same side | "
        "parting faces within 1 voxel (refined -> uniform / back) | smoothed parting surface: median, p95 "
        "(voxels), within 1 voxel | membranes (cm^2) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in records:
        ag = r.get("agreement")
        if "shifted_voxels" in r:
            md = r.get("parting_mesh_distance", {}).get("shifted_to_uniform")
            far = (
                f"{md['median']:.2f}, {md['p95']:.2f}, {md['within_one_voxel']:.1%}"
                if md
                else "another pair of parting directions: another design"
            )
            rows.append(
                f"| {r['model']} | {r['voxel_size']:g} | uniform, grid moved {r['shifted_voxels']:g} voxels | "
                f"{r['changed_stages_s']:.1f} | {r['analysis_s']:.1f} | {'yes' if r['balls'] else 'NO'} | | | "
                f"{far} | {r['membrane_area_mm2'] / 100:.1f} |"
            )
            continue
        if "baseline_for" in r:
            md = r["parting_mesh_distance"]["coarse_to_uniform"]
            rows.append(
                f"| {r['model']} | {r['voxel_size']:g} | uniform, coarse (baseline) | {r['changed_stages_s']:.1f} | "
                f"{r['analysis_s']:.1f} | {'yes' if r['balls'] else 'NO'} | | | {md['median']:.2f}, {md['p95']:.2f}, "
                f"{md['within_one_voxel']:.1%} (in voxels of {r['voxel_size'] / r['baseline_for']:g} mm) | "
                f"{r['membrane_area_mm2'] / 100:.1f} |"
            )
            continue
        if ag:
            ru, ur = ag["refined_to_uniform"], ag["uniform_to_refined"]
            a1 = f"{ag['same_side_share']:.2%}"
            a2 = f"{ru['within_one_voxel']:.1%} / {ur['within_one_voxel']:.1%}"
            md = r["parting_mesh_distance"]["refined_to_uniform"]
            a3 = f"{md['median']:.2f}, {md['p95']:.2f}, {md['within_one_voxel']:.1%}"
        else:
            a1 = a2 = a3 = "(reference)"
        label = (
            f"{r['refine']} ({r['band']})"
            if r["refine"] > 1 and "band" in r
            else (str(r["refine"]) if r["refine"] > 1 else "uniform")
        )
        rows.append(
            f"| {r['model']} | {r['voxel_size']:g} | {label} | "
            f"{r['changed_stages_s']:.1f} | {r['analysis_s']:.1f} | {'yes' if r['balls'] else 'NO'} | {a1} | "
            f"{a2} | {a3} | {r['membrane_area_mm2'] / 100:.1f} |"
        )
    return "\n".join(rows)


if __name__ == "__main__":
    main()
