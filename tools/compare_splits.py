"""Compare the hull-split strategies x escape biases (and the two solvers) on shared models.

For each model the parting directions and phi_M are computed once; then every combination of
--hull-split (greedy, region-grow, normal+distance) and --escape-bias (none, offset) runs the
hull and escape stages. Per combination it reports: the parting cut area (mm^2), the seam length
on dH (mm; 6-neighbour boundary-voxel pairs of different sides x voxel size: longer = more
ragged), the connected pieces per side in Omega (1 each is what a mold needs; more means
stray islands that the membrane stage would have to deal with), and the seconds of the hull and
escape stages. Writes JSON and a Markdown table.

    .venv/bin/python tools/compare_splits.py --resolution 96 --out docs/parting_strategies.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from common import DATA, require_meshes, write_table
from scipy import ndimage

from vdbmold import pipeline
from vdbmold.analysis.escape import parting_cut
from vdbmold.state import Design

ROOT = Path(__file__).resolve().parents[1]
SHARED = DATA


DEFAULT_MODELS = [
    "torus_oded.obj",
    "eight_genus2.off",
    "fertility_genus4.off",
    "knot_tube.obj",
    "trefoil_knot.obj",
    "torus_chain_3links.ply",
    "stanford_bunny_closed_hr.obj",
]


def seam_length(boundary, side, grid):
    """Boundary-voxel pairs of different sides (6-neighbours) x voxel size, mm."""
    gid = np.full(grid.shape, 0, dtype=np.int8)
    gid[tuple(boundary.ijk.T)] = side
    return sum(int(c.sum()) for c in parting_cut(gid)) * grid.voxel_size


def pieces(side):
    out = []
    for s in (1, 2):
        _, n = ndimage.label(side == s, structure=np.ones((3, 3, 3), bool))
        out.append(int(n))
    return out


def run_model(path, size, resolution):
    base = pipeline.run(path, {"resolution": resolution}, size=size, stages=["load", "grid", "solid", "parting"])
    rows = []
    sides = {}
    for split in ("greedy", "region-grow", "normal+distance"):
        for bias in ("none", "offset"):
            for solver in ("fmm", "dijkstra"):
                if solver == "dijkstra" and (split, bias) != ("greedy", "none"):
                    continue
                d = Design(dict(base.params, hull_split=split, escape_bias=bias, escape_solver=solver))
                for name in ("input_path", "size", "units", "mesh", "grid", "object_sdf", "solid_report", "parting"):
                    d.add(**{name: getattr(base, name)})
                t0 = time.perf_counter()
                pipeline.stage_hull(d)
                t1 = time.perf_counter()
                pipeline.stage_escape(d)
                t2 = time.perf_counter()
                er = d.escape_report
                sides[(split, bias, solver)] = d.escape.side
                rows.append(
                    {
                        "split": split,
                        "bias": bias,
                        "solver": solver,
                        "cut_area_mm2": round(er["parting_cut_area_mm2"], 1),
                        "seam_length_mm": round(seam_length(d.hull_boundary, d.hull_side, d.grid), 1),
                        "pieces_per_side": pieces(d.escape.side),
                        "hull_s": round(t1 - t0, 2),
                        "escape_s": round(t2 - t1, 2),
                    }
                )
    omega = sides[("greedy", "none", "fmm")] > 0
    agree = float((sides[("greedy", "none", "fmm")] == sides[("greedy", "none", "dijkstra")])[omega].mean())
    return {
        "voxel_size": base.grid.voxel_size,
        "directions": base.parting.to_dict(),
        "rows": rows,
        "fmm_dijkstra_side_agreement": agree,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="*", default=DEFAULT_MODELS)
    ap.add_argument("--resolution", type=int, default=96)
    ap.add_argument("--out", default="parting_strategies.json")
    args = ap.parse_args(argv)
    require_meshes()
    catalog = {e["file"]: e for e in json.loads((SHARED / "catalog.json").read_text())}
    doc = {"resolution": args.resolution, "models": {}}
    md = [
        "| model | split | bias | solver | cut area (cm^2) | seam length (mm) | pieces per side | hull s | escape s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in args.models:
        e = catalog[name]
        res = run_model(SHARED / "meshes" / name, e["suggested_size_mm"], args.resolution)
        doc["models"][name] = res
        for r in res["rows"]:
            md.append(
                f"| {name} | {r['split']} | {r['bias']} | {r['solver']} | {r['cut_area_mm2'] / 100:.0f} | "
                f"{r['seam_length_mm']:.0f} | {r['pieces_per_side'][0]}, {r['pieces_per_side'][1]} | "
                f"{r['hull_s']:.1f} | {r['escape_s']:.1f} |"
            )
        md.append(
            f"| {name} | fmm vs dijkstra (greedy, none): sides agree on {res['fmm_dijkstra_side_agreement']:.1%} of Omega | | | | | | | |"
        )
        print("\n".join(md[-len(res["rows"]) - 1 :]), flush=True)
    Path(args.out).write_text(json.dumps(doc, indent=1) + "\n")
    write_table(Path(args.out).with_suffix(".md"), "tools/compare_splits.py", md)
    print(f"wrote {args.out} and {Path(args.out).with_suffix('.md')}")


if __name__ == "__main__":
    main()
