"""The design folder (DESIGN.md, "The design folder"): written whole or not at all.

Everything goes into a temporary folder beside OUT first; only when every file is written is
it renamed to OUT. An existing non-empty OUT is refused unless `force`, and then it is replaced
only after the new folder is complete, so a failed run never leaves OUT half-written.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from vdbmold import __version__
from vdbmold.analysis import cut_mesh, release
from vdbmold.errors import InputError
from vdbmold.io import vdb
from vdbmold.report import pictures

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


def check_target(out, force: bool) -> Path:
    """Refuse a target that exists and is not an empty folder (unless forced), or whose
    parent folder cannot be written, before any stage runs.

    Whether the parent can be written is found out by trying: a temporary folder is created
    in it and removed again (the design folder is written there the same way). `os.access`
    is not enough: as root it says yes on a read-only mount, under an immutable folder, or
    for a folder whose name passes through a regular file."""
    out = Path(out)
    try:
        exists = out.exists()
        if exists and not out.is_dir():
            raise InputError(f"{out} exists and is not a folder; choose another -o")
        if exists and any(out.iterdir()) and not force:
            raise InputError(f"{out} is not empty; choose another -o or add --force to replace it")
    except OSError as exc:
        raise InputError(f"cannot use {out} as the output folder ({exc.strerror or exc}); choose another -o") from exc
    parent = out.resolve().parent
    if not parent.exists():
        raise InputError(f"the folder {parent} does not exist; create it or choose another -o")
    if not parent.is_dir():
        raise InputError(f"{parent} is not a folder, so {out} cannot be written there; choose another -o")
    try:
        probe = tempfile.mkdtemp(prefix=f".{out.name}.probe-", dir=parent)
        os.rmdir(probe)
    except OSError as exc:
        raise InputError(f"cannot write in {parent} ({exc.strerror or exc}); choose another -o") from exc
    return out


def library_versions() -> dict:
    """Versions of the libraries that shaped a result, from the installed metadata (nothing is
    imported for it), OpenVDB's from the library itself, and Python's."""
    import platform
    from importlib import metadata

    out = {}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["openvdb"] = vdb.library_version()
    out["python"] = platform.python_version()
    return out


def _jsonable(x):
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


def design_json(design, peak_mb: float) -> dict:
    """The machine-readable summary of a design (keys of DESIGN.md)."""
    m = design.mesh
    r = m.report
    doc = {
        "version": FORMAT_VERSION,
        "vdbmold": __version__,
        "openvdb": vdb.library_version(),
        "versions": library_versions(),
        "input": {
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
        },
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
        "metrics": {
            "parting_area": design.membrane_report["parting_area_mm2"],
            "membrane_area": design.membrane_report["membrane_area_mm2"],
            "membrane_count": design.membrane_report["membrane_count"],
            "cut_mesh_faces": design.membrane_report["faces"],
            "membrane_edges": int(sum(np.count_nonzero(m) for m in design.membrane_cuts))
            if design.has("membrane_cuts")
            else 0,
            "pieces": [{k: p[k] for k in ("side", "volume", "betti", "tunnels_at") if k in p} for p in design.pieces]
            if design.has("pieces")
            else None,
        }
        if design.has("membrane_report")
        else None,
        "membrane_test": design.cuts_report if design.has("cuts_report") else None,
        "release": design.release_report if design.has("release_report") else None,
        "parts": design.parts_json if design.has("parts_json") else None,
        "fabrication": design.fabrication_json if design.has("fabrication_json") else None,
        "timings": dict(design.timings),
        "parts_timings": dict(design.parts_report["timings"]) if design.has("parts_report") else None,
        "peak_memory_mb": round(peak_mb, 1),
        # the estimate made before any grid was allocated (memory.py), the limit it was checked against
        "memory_estimate_mb": design.memory_estimate["peak_mb"] if design.has("memory_estimate") else None,
        "memory_estimate": design.memory_estimate if design.has("memory_estimate") else None,
        "notes": list(design.notes),
    }
    return _jsonable(doc)


@contextlib.contextmanager
def atomic_folder(out, force: bool):
    """Yield a temporary folder beside OUT; when the block ends without an error, it becomes
    OUT (replacing an old OUT only then); on an error it is removed and OUT is untouched."""
    out = check_target(out, force)
    parent = out.resolve().parent
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=parent))
    try:
        yield tmp
        os.chmod(tmp, 0o755)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=parent))
            os.rename(out, old / "d")
            try:
                os.rename(tmp, out)
            except OSError:
                os.rename(old / "d", out)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def write_design_files(design, folder, peak_mb: float) -> None:
    """The design folder's files, written into an existing folder."""
    tmp = Path(folder)
    vdb.write_grids(tmp / "object_sdf.vdb", [("object_sdf", design.object_sdf, "level_set", design.grid)])
    if design.has("object_surface"):
        pictures.invented_figure(
            tmp / "invented.png", *design.object_surface, design.invented_faces, design.solid_report["invented_share"]
        )
    if design.has("escape"):
        e = design.escape
        sides = design.sides if design.has("sides") else e.side
        pd = design.parting
        vdb.write_grids(tmp / "escape.vdb", [("escape", e.distance, "float", design.grid)])
        vdb.write_grids(tmp / "sides.vdb", [("sides", sides, "int", design.grid)])
        pictures.side_slices(
            tmp / "sides.png",
            sides,
            design.object_sdf,
            design.grid,
            [pd.d1, pd.d2],
            title=f"silicone sides ({design.params['hull_split']} split, "
            f"{design.params['escape_solver']}); orange: side 1, blue: side 2",
        )
    if design.has("cuts"):
        vdb.write_grids(
            tmp / "cuts.vdb", [("cuts", release.pack_cuts(design.cuts, design.cut_tags), "int", design.grid)]
        )
    if design.has("cut_mesh"):
        c = design.cut_mesh
        cut_mesh.write_ply(tmp / "membranes.ply", c)
        cut_mesh.write_ply(tmp / "parting.ply", c.part(cut_mesh.TAG_PARTING))
        pictures.cut_mesh_figure(
            tmp / "membranes.png", c, *design.object_surface, [design.parting.d1, design.parting.d2]
        )
    if design.has("pouring"):
        pictures.pouring_figure(tmp / "pouring.png", design.pouring, design.params["tilt_deg"])
    if design.has("parts"):
        from vdbmold.parts import export
        from vdbmold.parts.part import COLOURS, object_mesh

        obj = object_mesh(design)
        export.write_parts(tmp, design.parts, obj, COLOURS)
        dirs = {"silicone_1": design.parting.d1, "silicone_2": design.parting.d2}
        dirs.update({f"shell_{k}": design.parts_report["pull"][f"shell_{k}"]["direction"] for k in (1, 2)})
        meshes = {"object": (obj.vertices, obj.faces)}
        meshes.update(
            {n: (pt.mesh.vertices, pt.mesh.faces) for n, pt in design.parts.items() if not n.startswith("pin_")}
        )
        pictures.parts_figure(tmp / "parts.png", meshes, COLOURS, dirs)
    write_json(tmp / "design.json", design_json(design, peak_mb))


def write_json(path, doc) -> None:
    with open(path, "w") as f:
        json.dump(_jsonable(doc), f, indent=1)
        f.write("\n")


def write_design(design, out, force: bool, peak_mb: float) -> Path:
    """Write the design folder atomically; returns its path."""
    with atomic_folder(out, force) as tmp:
        write_design_files(design, tmp, peak_mb)
    return Path(out)
