"""design.json: the machine-readable summary of a design, and JSON written from numpy values.

Its keys are described in docs/method.md, section "The design folder". Numbers that JSON cannot
hold (NaN, infinity) are written as null.
"""

from __future__ import annotations

import json
import os
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from vdbmold import __version__, params
from vdbmold.io import vdb
from vdbmold.parts import materials
from vdbmold.state import Design

FORMAT_VERSION = 1

#: the distributions whose versions shape a design (design.json "versions"): the pipeline's
#: numerics, the mesh libraries, the compiler of the kernels, the pictures' renderer
VERSIONED = (
    "numpy",
    "scipy",
    "scikit-image",
    "trimesh",
    "manifold3d",
    "gudhi",
    "numba",
    "llvmlite",
    "matplotlib",
    "networkx",
)


def library_versions() -> dict:
    """Versions of the libraries that shaped a result, from the installed metadata (nothing is
    imported for it), OpenVDB's from the library itself, and Python's."""
    out = {}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["openvdb"] = vdb.library_version()
    out["python"] = platform.python_version()
    return out


def _jsonable(x: Any) -> Any:
    """`x` with numpy arrays, integers, booleans and floats as the JSON types (NaN and infinity
    as None), dict keys as strings."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None  # JSON has no NaN or infinity
    return x


def _input_section(design: Design) -> dict:
    """design.json `input`: the input mesh as read (its diagnosis, the repairs, the scale to mm)."""
    m = design.mesh
    r = m.report
    return {
        "path": str(Path(m.path).resolve()),
        "triangles": r.triangles,
        "closed": r.closed,
        "components": r.components,
        "genus": r.genus,
        "boundary_loops": r.boundary_loops,
        "nonmanifold_edges": r.nonmanifold_edges,
        "winding_consistent": r.winding_consistent,
        "bounds": r.bounds,
        "scale_to_mm": m.scale,
        "repairs": m.repairs,
        "warnings": m.warnings,
        # the share of the solid's surface that no input triangle lies near (solid.make_solid)
        "invented_share": design.solid_report.get("invented_share") if design.has("solid_report") else None,
        "invented_area": design.solid_report.get("invented_area_mm2") if design.has("solid_report") else None,
        # the gaps between the bodies and the slots inside one, measured before the grid (analysis/gaps.py),
        # what --gaps fuse bridged, and the finer voxel a gap the grid could not resolve made it take
        "gaps": dict(design.gaps, voxel=design.gap_voxel if design.has("gap_voxel") else None)
        if design.has("gaps")
        else None,
    }


def _metrics_section(design: Design) -> dict | None:
    """design.json `metrics`: areas (mm^2) of the cut mesh, and the silicone pieces' volumes and
    Betti numbers; None before the membranes."""
    if not design.has("membrane_report"):
        return None
    return {
        "parting_area": design.membrane_report["parting_area_mm2"],
        "membrane_area": design.membrane_report["membrane_area_mm2"],
        "membrane_count": design.membrane_report["membrane_count"],
        "cut_mesh_faces": design.membrane_report["faces"],
        "membrane_edges": int(sum(np.count_nonzero(m) for m in design.membrane_cuts))
        if design.has("membrane_cuts")
        else 0,
        # the angle between the cuts and the object along their contact line (analysis/contacts.py)
        "contact_angles": design.contact_report if design.has("contact_report") else None,
        "pieces": [{k: p[k] for k in ("side", "volume", "betti", "tunnels_at") if k in p} for p in design.pieces]
        if design.has("pieces")
        else None,
    }


def materials_section(design: Design) -> dict | None:
    """design.json `materials` (materials.summary): the silicone of each piece as built (else as
    voxels), the resin of one cast, the filament of the printed parts; None before the pieces."""
    parts = design.parts_json if design.has("parts_json") else {}
    ml = {k: (parts.get(f"silicone_{k}") or {}).get("silicone_ml") for k in (1, 2)}
    if design.has("pieces"):
        for pc in design.pieces:
            if ml.get(pc.get("side"), 0) is None and pc.get("volume") is not None:
                ml[pc["side"]] = pc["volume"] / 1000.0
    if all(v is None for v in ml.values()):
        return None
    fab = design.fabrication_json if design.has("fabrication_json") else {}
    resin = fab.get("resin_ml")
    if resin is None and design.has("solid_report"):
        resin = design.solid_report["volume_mm3"] / 1000.0
    p = design.params
    vols = {n: e.get("print_volume_cm3") for n, e in parts.items()}
    d = p["filament_density"]
    plates = materials.filament_grams(vols, d, True)
    if design.has("printing") and design.printing:  # the slicer's grams (or its estimate of walls and infill)
        total = design.printing["total"]
        # (the printing total counts each metamold's faster form already: no second figure with the plates)
        return materials.rounded(materials.summary(ml, resin, total["filament_g"], p, materials.printing_source(total)))
    return materials.rounded(
        materials.summary(ml, resin, materials.filament_grams(vols, d), p, filament_plates_g=plates)
    )


def printer_section(p: dict) -> dict:
    """design.json `printer`: the printer the parts are made for, the cast's shrinkage."""
    return {
        "bed_mm": list(p["bed"]),
        "nozzle_mm": p["nozzle"],
        "min_wall_mm": params.min_wall(p),
        "min_wall_source": "--min-wall" if p["min_wall"] is not None else "two nozzle widths",
        "clearance_mm": p["clearance"],
        "shrinkage_pct": p["shrinkage"],
        "cavity_scale": round(params.cavity_scale(p), 6),
        "shrinkage_note": "the object (the cavity) and every part placed on it are scaled by cavity_scale about the "
        "origin, so that the cured cast has the size asked for"
        if p["shrinkage"]
        else "no shrinkage: the cavity is the object's size",
    }


def design_json(design: Design, peak_mb: float) -> dict:
    """The machine-readable summary of a design: design.json's document (its keys: docs/method.md,
    section "The design folder"); `peak_mb` is the peak memory of the run, MB."""
    doc = {
        "version": FORMAT_VERSION,
        "vdbmold": __version__,
        "openvdb": vdb.library_version(),
        "versions": library_versions(),
        "input": _input_section(design),
        "parameters": dict(design.params, size=design.size, units=design.units),
        "grid": design.grid.to_dict(),
        "solid": design.solid_report,
        "directions": dict(
            design.parting.to_dict(),
            **{k: design.pouring[k] for k in ("silicone", "resin", "resin_unconstrained") if k in design.pouring},
        )
        if design.has("pouring")
        else (design.parting.to_dict() if design.has("parting") else None),
        "vents": design.pouring["vents"] if design.has("pouring") else None,
        # trapped area (mm^2) per candidate up direction: the report's direction maps
        "pouring_maps": dict(design.pouring["score_map"], tilt_deg=design.params["tilt_deg"])
        if design.has("pouring")
        else None,
        "hull": dict(design.hull_report, split=design.params["hull_split"]) if design.has("hull_report") else None,
        "escape": design.escape_report if design.has("escape_report") else None,
        "metrics": _metrics_section(design),
        "membrane_test": design.cuts_report if design.has("cuts_report") else None,
        "release": design.release_report if design.has("release_report") else None,
        "parts": design.parts_json if design.has("parts_json") else None,
        "fabrication": design.fabrication_json if design.has("fabrication_json") else None,
        "materials": materials_section(design),
        "printer": printer_section(design.params),
        # print time and filament per print file: estimated here, sliced by `--slice` / `vdbmold slice`
        "printing": design.printing if design.has("printing") else None,
        "timings": dict(design.timings),
        "parts_timings": dict(design.parts_report["timings"]) if design.has("parts_report") else None,
        "peak_memory_mb": round(peak_mb, 1),
        # the estimate made before any grid was allocated (memory.py), the limit it was checked against
        "memory_estimate_mb": design.memory_estimate["peak_mb"] if design.has("memory_estimate") else None,
        "memory_estimate": design.memory_estimate if design.has("memory_estimate") else None,
        "notes": list(design.notes),
    }
    return _jsonable(doc)


def write_json(path: str | os.PathLike, doc: Any) -> None:
    """`doc` as indented JSON (numpy values converted, NaN and infinity as null) into `path`."""
    with open(path, "w") as f:
        json.dump(_jsonable(doc), f, indent=1)
        f.write("\n")
