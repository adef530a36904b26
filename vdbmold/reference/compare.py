"""`vdbmold compare`: the voxel pipeline and the tetrahedral reference side by side.

Both run on one input at matched resolution (the tets' target edge is the voxel size unless
given), from the same parting directions, hull split and seam zone (reference/tet.py). The voxel
design is written whole into OUT/voxel whatever happens to the reference; the reference's
failure (TetGen refuses self-intersecting scans) is reported as such in compare.json and by the
exit status, never hidden behind the voxel result.

Measures (compare.json):
- side agreement: the fraction of Omega's volume (uniform samples in Omega, by phi_M > 0 and
  phi_H < 0) where the voxel side (nearest voxel) equals the tet side (nearest node);
- the two parting surfaces (voxel: the smoothed parting faces of C; tet: marching tetrahedra):
  symmetric Chamfer distance (mean of the two mean closest-point distances) and Hausdorff
  distance, over the whole surfaces and "away from the seam zone": points more than half the
  silicone thickness inside dH, where escape paths shape the surface rather than the seam band;
- membrane area and patch count, the Betti numbers of every piece, seconds and peak memory per
  stage, for each method, and the time ratio over the stages both compute.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from vdbmold import memory, pipeline
from vdbmold.analysis import cut_mesh, parting
from vdbmold.errors import StageError
from vdbmold.reference import tet
from vdbmold.report import pictures
from vdbmold.state import Design

PAPER_EDGE = 0.0065  # Alderighi et al.: tet edge length as a fraction of the bounding-box diagonal
#: voxel stages the tetrahedral reference replaces (it reuses load, solid, parting and hull), and
#: the tet stages that do that work
VOXEL_MATCHED = ("escape", "cuts", "release", "membranes", "smoothing")
TET_MATCHED = ("tetrahedralise", "escape", "membranes", "release", "parting surface")


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int) -> np.ndarray:
    """n area-uniform points on a triangle mesh (none for an empty or zero-area mesh)."""
    f = np.asarray(faces, np.int64)
    if len(f) == 0:
        return np.zeros((0, 3))
    tri = np.asarray(vertices, float)[f]
    if not np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum() > 0:
        return np.zeros((0, 3))
    return parting.sample_surface(vertices, f, n, seed)[0]


def surface_distances(
    a_pts: np.ndarray, b_pts: np.ndarray, a_keep: np.ndarray | None = None, b_keep: np.ndarray | None = None
) -> dict:
    """Symmetric Chamfer (mean of the two means) and Hausdorff distance between two point
    samples, over the points marked keep (distances still go to all points of the other)."""
    if len(a_pts) == 0 or len(b_pts) == 0:
        return {"chamfer_mm": None, "hausdorff_mm": None, "points": [len(a_pts), len(b_pts)]}
    da, _ = cKDTree(b_pts).query(a_pts)
    db, _ = cKDTree(a_pts).query(b_pts)
    if a_keep is not None:
        da = da[a_keep]
    if b_keep is not None:
        db = db[b_keep]
    if len(da) == 0 or len(db) == 0:
        return {"chamfer_mm": None, "hausdorff_mm": None, "points": [len(da), len(db)]}
    return {
        "chamfer_mm": float(0.5 * (da.mean() + db.mean())),
        "hausdorff_mm": float(max(da.max(), db.max())),
        "voxel_to_tet_mean_mm": float(da.mean()),
        "tet_to_voxel_mean_mm": float(db.mean()),
        "points": [int(len(da)), int(len(db))],
    }


def side_agreement(design: Design, res: tet.TetResult, n: int, rng: np.random.Generator) -> dict:
    """Fraction of Omega's volume where the two side labels agree (uniform samples)."""
    g = design.grid
    lo = np.asarray(g.origin)
    hi = lo + g.voxel_size * (np.asarray(g.shape) - 1)
    got, agree, tried = 0, 0, 0
    tree = cKDTree(res.mesh.nodes)
    while got < n and tried < 50 * n:
        p = lo + (hi - lo) * rng.random((n, 3))
        tried += n
        inside = (tet.sample_field(design.object_sdf, g, p) > 0) & (tet.sample_field(design.hull_sdf, g, p) < 0)
        p = p[inside]
        ijk = np.clip(np.rint((p - lo) / g.voxel_size).astype(np.int64), 0, np.asarray(g.shape) - 1)
        sv = design.sides[tuple(ijk.T)]
        _, near = tree.query(p)
        st = res.side[near]
        ok = (sv > 0) & (st > 0)
        got += int(ok.sum())
        agree += int((sv[ok] == st[ok]).sum())
    return {"fraction": agree / got if got else None, "samples": got}


def run(
    input_path: str | Path,
    params: dict,
    size: float | None = None,
    units: str | None = None,
    tet_edge: float | str | None = None,
    samples: int = 100000,
    progress: Callable | None = None,
    seed: int = 0,
    tet_timeout_s: float = 3600.0,
) -> tuple[Design, tet.TetResult | None, dict]:
    """Both methods on one input; tet_edge: mm, None for the voxel size, or "paper".
    Returns (voxel design, tet result or None, compare dict)."""
    peaks = {}

    def watch(stage, event, seconds):
        if event == "start":
            memory.reset_peak()
        else:
            peaks[stage] = round(memory.window_peak_mb(), 1)
        if progress:
            progress(stage, event, seconds)

    design = pipeline.run(input_path, params, size=size, units=units, progress=watch)
    voxel = _voxel_summary(design, peaks)
    doc = {"input": str(input_path), "voxel": voxel, "tet": None}
    try:
        t0 = time.perf_counter()
        if tet_edge == "paper":  # the paper's resolution: 0.0065 of the object's bounding-box diagonal
            tet_edge = PAPER_EDGE * float(np.linalg.norm(np.ptp(design.mesh.vertices, axis=0)))
        res = tet.reference(design, tet_edge, progress=progress, timeout_s=tet_timeout_s)
        total = time.perf_counter() - t0
    except StageError as exc:
        doc["tet"] = {"failed": str(exc)}
        doc["agreement"] = None
        return design, None, doc
    doc["tet"] = dict(
        res.report,
        timings_s=res.timings,
        peak_memory_mb=res.memory_mb,
        matched_s=round(sum(res.timings[s] for s in TET_MATCHED), 3),
        total_s=round(total, 3),
        pieces=res.pieces,
    )
    doc["agreement"] = _agreement(design, res, voxel, doc["tet"], samples, seed)
    return design, res, doc


def _voxel_summary(design: Design, memory: dict) -> dict:
    """compare.json's `voxel`: the voxel design's grid, pieces, membranes, times and memory."""
    g = design.grid
    return {
        "timings_s": dict(design.timings),
        "peak_memory_mb": memory,
        "matched_s": round(sum(design.timings[s] for s in VOXEL_MATCHED), 3),
        "voxel_size_mm": g.voxel_size,
        "grid": list(g.shape),
        "omega_voxels": design.hull_report["omega_voxels"],
        "pieces": [{"side": p["side"], "betti": p["betti"]} for p in design.pieces],
        # the paper's method alone: before the release stage's repairs
        "pieces_after_loop_test": design.release_report["steps"][0]["betti"],
        "membrane_area_mm2": design.membrane_report["membrane_area_mm2"],
        "membrane_patches": design.membrane_report["membrane_count"],
        "membrane_edges": int(sum(np.count_nonzero(m) for m in design.membrane_cuts)),
        "parting_surface_area_mm2": design.cut_mesh.part(cut_mesh.TAG_PARTING).area(),
    }


def _agreement(design: Design, res: tet.TetResult, voxel: dict, tet_doc: dict, samples: int, seed: int) -> dict:
    """compare.json's `agreement`: sides, parting surfaces (whole and away from the seam zone),
    the time ratio over the matched stages, and whether each method's pieces release."""
    g = design.grid
    rng = np.random.default_rng(seed)
    vp = design.cut_mesh.part(cut_mesh.TAG_PARTING)
    a = sample_surface(vp.vertices, vp.faces, samples, seed)
    b = sample_surface(*res.parting_surface, samples, seed + 1)
    band = 0.5 * design.params["silicone_thickness"]
    a_keep = tet.sample_field(design.hull_sdf, g, a) < -band if len(a) else None
    b_keep = tet.sample_field(design.hull_sdf, g, b) < -band if len(b) else None
    return {
        "sides": side_agreement(design, res, samples, rng),
        "parting_surfaces": surface_distances(a, b),
        "parting_surfaces_away_from_seam": dict(surface_distances(a, b, a_keep, b_keep), band_mm=band),
        "voxel_over_tet_time": (
            round(voxel["matched_s"] / tet_doc["matched_s"], 4) if tet_doc["matched_s"] > 0 else None
        ),
        "tet_over_voxel_time": (
            round(tet_doc["matched_s"] / voxel["matched_s"], 2) if voxel["matched_s"] > 0 else None
        ),
        "releases": {
            "voxel": all(p["betti"] == [1, 0, 0] for p in voxel["pieces"]),
            "tet": all(p["betti"] == [1, 0, 0] for p in res.pieces),
        },
    }


def write_outputs(folder: Path, design: Design, res: tet.TetResult | None, doc: dict) -> None:
    """compare.json's companions: the tet surfaces as PLY and the side-by-side picture."""
    if res is None:
        return
    pv, pf = res.parting_surface
    trimesh.Trimesh(pv, pf, process=False).export(folder / "tet_parting.ply")
    mv, mf = res.membrane_surface
    if len(mf):
        trimesh.Trimesh(mv, mf, process=False).export(folder / "tet_membranes.ply")
    vp = design.cut_mesh.part(cut_mesh.TAG_PARTING)
    pictures.compare_figure(
        folder / "compare.png",
        design.mesh.vertices,
        design.mesh.faces,
        [(vp.vertices, vp.faces), (pv, pf)],
        [
            f"voxel parting surface ({design.grid.voxel_size:.2g} mm voxels)",
            f"tetrahedral reference ({res.report['median_edge_length_mm']:.2g} mm edges)",
        ],
        design.parting.d1,
    )
