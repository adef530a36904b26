"""Release check on the shared models: Betti numbers of both silicone pieces with and without
the additional membranes, membrane edges / area / patches, and stage seconds, per voxel size.

    .venv/bin/python tools/bench_release.py --voxel-sizes 2 1.5 1 --out docs/release.json
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

from common import DATA, require_meshes, write_table

from vdbmold import pipeline
from vdbmold.synthetic import shapes

ROOT = Path(__file__).resolve().parents[1]
SHARED = DATA


MODELS = [
    ("linked rings (generated)", None, None),
    ("torus_oded.obj", 120, "torus parted along its axis"),
    ("eight_genus2.off", 120, None),
    ("sphere_oded.obj", 100, None),
    ("stanford_bunny_closed_hr.obj", 150, None),
    ("knot_tube.obj", 150, None),
    ("trefoil_knot.obj", 150, None),
    ("torus_chain_3links.ply", 150, None),
    ("fertility_genus4.off", 150, None),
    ("hand_closed.obj", 150, None),
    ("stanford_armadillo_86k.obj", 150, None),
    ("victorian_goblet.stl", 100, None),
    ("stanford_dragon_100k.ply", 200, None),
    ("birdbath_sfm_scan.ply", 200, None),
]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--voxel-sizes", nargs="*", type=float, default=[2.0, 1.5, 1.0])
    ap.add_argument("--models", nargs="*", help="names from the list above (default: all)")
    ap.add_argument("--out", default="release.json")
    args = ap.parse_args(argv)
    require_meshes()
    rings = Path(tempfile.mkdtemp()) / "linked_rings.stl"
    shapes.write_stl(rings, *shapes.linked_rings(30.0, 8.0, 64))
    rows = []
    md = [
        "| model | voxel (mm) | pieces without membranes | after the loop test | pieces at the end | loop-test membrane edges "
        "| tunnels cut at their thinnest section (cuts, edges) | membrane area (cm^2) | patches | membrane test s "
        "| release s | total s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, size, _ in MODELS:
        if args.models and name not in args.models:
            continue
        path = rings if size is None else SHARED / "meshes" / name
        for h in args.voxel_sizes:
            without = pipeline.run(path, {"voxel_size": h, "membranes": False}, size=size)
            t = time.perf_counter()
            d = pipeline.run(path, {"voxel_size": h}, size=size)
            total = time.perf_counter() - t
            steps = d.release_report["steps"]
            cut = [st for st in steps if st["step"] == "tunnels cut at their thinnest section"]
            r = {
                "model": name,
                "voxel_size": h,
                "without": [p["betti"] for p in without.pieces],
                "after_loop_test": steps[0]["betti"],
                "targeted": (
                    {
                        "tunnels": cut[0]["tunnels_closed"],
                        "cuts": len(cut[0]["cuts"]),
                        "edges": cut[0]["membrane_edges_added"],
                    }
                    if cut
                    else None
                ),
                "with": [p["betti"] for p in d.pieces],
                "membrane_edges": d.cuts_report["membrane_edges"],
                "candidates": d.cuts_report["candidates"],
                "membrane_area_mm2": d.membrane_report["membrane_area_mm2"],
                "membrane_patches": d.membrane_report["membrane_count"],
                "cuts_s": d.timings["cuts"],
                "total_s": total,
                "timings": d.timings,
            }
            rows.append(r)
            t = r["targeted"]
            md.append(
                f"| {name} | {h:g} | {r['without'][0]} {r['without'][1]} | "
                f"{r['after_loop_test'][0]} {r['after_loop_test'][1]} | {r['with'][0]} {r['with'][1]} | "
                f"{r['membrane_edges']} | "
                + (f"{t['tunnels']} ({t['cuts']}, {t['edges']})" if t else "-")
                + f" | {r['membrane_area_mm2'] / 100:.1f} | {r['membrane_patches']} | "
                f"{r['cuts_s']:.1f} | {d.timings['release']:.1f} | {total:.1f} |"
            )
            print(md[-1], flush=True)
    Path(args.out).write_text(json.dumps(rows, indent=1) + "\n")
    write_table(Path(args.out).with_suffix(".md"), "tools/bench_release.py", md)


if __name__ == "__main__":
    main()
