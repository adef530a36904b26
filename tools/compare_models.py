"""`vdbmold compare` over the shared models: the voxel pipeline beside the tetrahedral reference.

    .venv/bin/python tools/compare_models.py --voxel-size 2.5 --out docs/compare.json

Writes the JSON (one compare.json document per model) and the markdown table beside it; in an
existing .md file only the part between the table markers is replaced, so the notes around it stay.
"""

import argparse
import json
from pathlib import Path

from common import MESHES, require_meshes, write_table

from vdbmold.reference import compare

ROOT = Path(__file__).resolve().parents[1]
SHARED = MESHES


MODELS = [
    ("torus_oded.obj", 120),
    ("fertility_genus4.off", 150),
    ("knot_tube.obj", 150),
    ("stanford_bunny_closed_hr.obj", 150),
    ("torus_chain_3links.ply", 150),
    ("birdbath_sfm_scan.ply", 200),
]


def _b(pieces):
    return " ".join(str(tuple(p["betti"])) for p in pieces)


def row(doc):
    name, v, t, a = doc["model"], doc["voxel"], doc["tet"], doc["agreement"]
    h = v["voxel_size_mm"]
    if a is None:
        return (
            f"| {name} | {h:g} | TetGen failed: {t['failed'][:80]} | | | "
            f"{v['membrane_area_mm2'] / 100:.1f} ({v['membrane_patches']}) / - | {_b(v['pieces'])} | - | "
            f"- | {v['matched_s']:.1f} | - | - |"
        )
    ps = a["parting_surfaces_away_from_seam"]
    return (
        f"| {name} | {h:g} / {t['median_edge_length_mm']:.2f} | {t['tets']} | "
        f"{a['sides']['fraction']:.1%} | {ps['chamfer_mm']:.2f} / {ps['hausdorff_mm']:.1f} | "
        f"{v['membrane_area_mm2'] / 100:.1f} ({v['membrane_patches']}) / "
        f"{t['membrane_area_mm2'] / 100:.1f} ({t['membrane_patches']}) | {_b(v['pieces'])} "
        f"({' '.join(str(tuple(b)) for b in v['pieces_after_loop_test'])}) | "
        f"{_b(t['pieces'])} | {' '.join(str(tuple(b)) for b in t['pieces_without_membranes'])} | "
        f"{v['matched_s']:.1f} | {t['matched_s']:.1f} | {a['tet_over_voxel_time']:.0f}x |"
    )


HEADER = [
    "| model | voxel / tet edge (mm) | tets | sides agree | parting Chamfer / Hausdorff, away from the seam (mm) "
    "| membranes voxel / tet (cm^2, patches) | pieces voxel (after the loop test) | pieces tet "
    "| tet pieces without membranes "
    "| voxel s | tet s | tet / voxel time |",
    "|---|---|---|---|---|---|---|---|---|---|---|---|",
]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--voxel-size", type=float, default=2.5)
    ap.add_argument("--models", nargs="*", help="file names from the list above (default: all)")
    ap.add_argument("--samples", type=int, default=100000)
    ap.add_argument("--tet-timeout", type=float, default=900.0, metavar="S", help="give TetGen up after S seconds")
    ap.add_argument("--out", default="compare.json")
    args = ap.parse_args(argv)
    require_meshes()
    out = Path(args.out)
    # rows of models not run this time are kept (same model and voxel size replaced)
    docs = json.loads(out.read_text()) if out.exists() else []
    order = [m for m, _ in MODELS]
    for name, size in MODELS:
        if args.models and name not in args.models:
            continue
        _, _, doc = compare.run(
            SHARED / name,
            {"voxel_size": args.voxel_size},
            size=size,
            samples=args.samples,
            tet_timeout_s=args.tet_timeout,
        )
        doc["model"] = name
        docs = [d for d in docs if not (d["model"] == name and d["voxel"]["voxel_size_mm"] == args.voxel_size)]
        docs.append(doc)
        docs.sort(
            key=lambda d: (order.index(d["model"]) if d["model"] in order else len(order), d["voxel"]["voxel_size_mm"])
        )
        print(row(doc), flush=True)
        out.write_text(json.dumps(docs, indent=1) + "\n")
        write_table(out.with_suffix(".md"), "tools/compare_models.py", HEADER + [row(d) for d in docs])


if __name__ == "__main__":
    main()
