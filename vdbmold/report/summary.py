"""The lines `vdbmold design` and `vdbmold compare` end with: what was made, in a few numbers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vdbmold.memory import peak_memory_mb
from vdbmold.state import Design


def _direction(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:+.2f}" for x in v) + ")"


def design_lines(design: Design) -> list[str]:
    """The lines `vdbmold design` ends with: the grid, the directions, the pieces, the parts."""
    g, sr, pdir, er = design.grid, design.solid_report, design.parting, design.escape_report
    out = [
        f"  grid {g.shape[0]}x{g.shape[1]}x{g.shape[2]} at {g.voxel_size:.3g} mm; solid {sr['volume_mm3'] / 1000:.1f} "
        f"cm^3, {sr['invented_share']:.1%} of its surface invented; peak memory {peak_memory_mb():.0f} MB",
        f"  parting directions {_direction(pdir.d1)} and {_direction(pdir.d2)}: {pdir.hidden_fraction:.1%} of the surface hidden "
        f"from both (best single direction: {pdir.best_single_hidden_fraction:.1%})",
        f"  silicone {design.hull_report['omega_voxels']} voxels, sides {er['side_voxels'][0]} / {er['side_voxels'][1]}; "
        f"parting cut {er['parting_cut_edges']} edges ({er['parting_cut_area_mm2'] / 100:.0f} cm^2)",
    ]
    if er.get("refine"):
        rf = er["refine"]
        out.append(
            f"  refine {rf['factor']}: sides, loop test and release on the {rf['coarse_voxel_size']:.3g} mm grid; "
            f"the parting surface solved again in a band of {rf['band_share_of_omega']:.1%} of the silicone, "
            f"{rf['band_voxels_moved']} voxels moved to the other side "
            f"({rf['band_voxels_kept_for_topology']} kept where moving them would change a piece's topology), "
            f"{rf.get('fin_voxels_moved', 0)} fin voxels moved"
        )
    mr = design.membrane_report
    pieces = ", ".join(
        f"{p['side']}: Betti {tuple(p['betti'])}{' (ball)' if p['ball'] else ' NOT A BALL'}, {p['volume'] / 1000:.0f} ml"
        for p in design.pieces
    )
    edges = int(sum(np.count_nonzero(m) for m in design.membrane_cuts))
    out.append(
        f"  membranes: {edges} edges in {mr['membrane_count']} patch(es), {mr['membrane_area_mm2'] / 100:.1f} cm^2; "
        f"pieces: {pieces}"
    )
    cut_step = [st for st in design.release_report["steps"] if st["step"] == "tunnels cut at their thinnest section"]
    if cut_step and cut_step[0]["cuts"]:
        c = cut_step[0]["cuts"]
        out.append(
            f"  release: {cut_step[0]['tunnels_closed']} tunnel(s) the loop test missed, cut at their thinnest "
            f"section: {len(c)} cut(s), {sum(x['area_mm2'] for x in c) / 100:.1f} cm^2, the largest "
            f"{c[0]['area_mm2'] / 100:.1f} cm^2 at {mm(c[0]['at_mm'])} mm"
        )
    if design.has("fabrication_json"):
        out += _parts_lines(design)
    return out


def folder_printing_lines(folder: str | Path) -> list[str]:
    """printing_lines of a design folder's design.json (none when it has no `printing`)."""
    f = Path(folder) / "design.json"
    return printing_lines(json.loads(f.read_text()).get("printing")) if f.exists() else []


def mm(p: np.ndarray) -> str:
    """A point in mm as (x, y, z) with one decimal."""
    return f"({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f})"


def _parts_lines(design: Design) -> list[str]:
    fab, pj = design.fabrication_json, design.parts_json
    printed = sum(e["volume_cm3"] for n, e in pj.items() if e["material"] == "printed" and not n.endswith("_plate"))
    plates = [n for n in ("metamold_1_plate", "metamold_2_plate") if n in pj]
    saved = sum(pj[n.replace("_plate", "")]["volume_cm3"] - pj[n]["volume_cm3"] for n in plates)
    with_plates = f" (with the plates instead of the blocks: {printed - saved:.0f} cm^3)" if plates else ""
    failed = [c for c in fab["checks"] if not c["ok"]]
    return [
        f"  parts: silicone {pj['silicone_1']['silicone_ml']:.0f} + {pj['silicone_2']['silicone_ml']:.0f} ml "
        f"({pj['silicone_1']['boolean']['path']} / {pj['silicone_2']['boolean']['path']} booleans), resin "
        f"{fab['resin_ml']:.0f} ml; printed parts {printed:.0f} cm^3{with_plates}; "
        f"{len(fab['closure']['bolts'])} bolts of {fab['closure']['bolt_diameter_mm']:g} mm; "
        f"fabrication {design.timings.get('parts', 0.0):.1f} s",
        f"  checks on the parts: {len(fab['checks']) - len(failed)} of {len(fab['checks'])} passed",
    ]


def printing_lines(printing: dict | None) -> list[str]:
    """The print time and filament per print file and in total (design.json's `printing`)."""
    if not printing:
        return []
    src = f"sliced by {printing['slicer']}" if printing.get("sliced") else "estimated"
    out = []
    for f, r in printing["files"].items():
        how = f"estimate ({r['reason']})" if r["estimate"] else "sliced"
        out.append(
            f"  print {f}: {r['time']}, {r['filament_g']:.0f} g = {r['filament_m']:.1f} m = {r['filament_cm3']:.0f} cm^3 "
            f"of filament at {r['infill_pct']} % infill, {r['perimeters']} perimeters; {how}"
        )
    t = printing["total"]
    out.append(
        f"  printing ({src}{', partly estimated' if t['estimate'] and printing.get('sliced') else ''}): "
        f"{t['time']}, {t['filament_g']:.0f} g = {t['filament_m']:.1f} m of filament for {', '.join(t['files'])}"
    )
    out += [f"  slicer warning: {w}" for w in printing.get("warnings", [])]
    return out


def compare_lines(doc: dict, out: str) -> list[str]:
    """The lines `vdbmold compare` ends with (compare.json's `doc`)."""
    v = doc["voxel"]
    lines = [
        f"  voxel: {v['matched_s']:.1f} s (escape to smoothing), pieces "
        + ", ".join(str(tuple(p["betti"])) for p in v["pieces"])
        + f", membranes {v['membrane_area_mm2'] / 100:.1f} cm^2 in {v['membrane_patches']} patch(es)"
    ]
    if doc["tet"].get("failed"):
        return lines + [f"  tet: FAILED: {doc['tet']['failed']}", f"wrote {out}/ (the voxel design in {out}/voxel/)"]
    t, a = doc["tet"], doc["agreement"]
    sd, ps = a["sides"], a["parting_surfaces_away_from_seam"]
    distances = (
        f"{ps['chamfer_mm']:.2f} mm, Hausdorff {ps['hausdorff_mm']:.1f} mm" if ps["chamfer_mm"] is not None else "n/a"
    )
    return lines + [
        f"  tet: {t['tets']} tets, median edge {t['median_edge_length_mm']:.2f} mm, {t['matched_s']:.1f} s, pieces "
        + ", ".join(str(tuple(p["betti"])) for p in t["pieces"])
        + f", membranes {t['membrane_area_mm2'] / 100:.1f} cm^2 in {t['membrane_patches']} patch(es)",
        f"  sides agree on {sd['fraction']:.1%} of Omega; parting surfaces away from the seam: Chamfer {distances}; "
        f"the tet reference took {a['tet_over_voxel_time']}x the voxel time",
        f"wrote {out}/",
    ]
