"""The stages of `vdbmold design`, in order, and the runner that times them.

A stage is a function `stage(design) -> None` that reads earlier results from the design and
adds its own with `design.add(...)`. STAGES lists them in pipeline order (DESIGN.md).
"""

from __future__ import annotations

import resource

import numpy as np

from . import load as load_mod
from . import params as params_mod
from . import solid
from .errors import StageError
from .grid import grid_for_bounds
from .state import Design


def stage_load(design: Design) -> None:
    """Read, scale, diagnose and repair the input mesh."""
    p = design.params
    mesh = load_mod.load(design.input_path, size=design.size, units=design.units, params=p)
    design.add(mesh=mesh)
    design.notes.extend(mesh.warnings)


def stage_grid(design: Design) -> None:
    """The voxel grid over the mold's bounding box."""
    p = design.params
    v = design.mesh.vertices
    bounds = np.array([v.min(axis=0), v.max(axis=0)])
    margin = p["silicone_thickness"] + p["shell_thickness"]
    design.add(grid=grid_for_bounds(bounds, margin, voxel_size=p["voxel_size"],
                                    resolution=p["resolution"]))


def stage_solid(design: Design) -> None:
    """phi_M, the object's signed distance through the whole grid."""
    m = design.mesh
    sdf, report = solid.solidify(m.vertices, m.faces, design.grid, m.clean, design.params["debris"])
    if report["volume_mm3"] <= 0:
        raise StageError("the solid has no volume at this voxel size; use a smaller --voxel-size")
    design.add(object_sdf=sdf, solid_report=report)


STAGES = [
    ("load", stage_load),
    ("grid", stage_grid),
    ("solid", stage_solid),
]


def peak_memory_mb() -> float:
    """Peak resident memory of this process so far, MB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run(input_path, params: dict | None = None, size=None, units=None, progress=None,
        stages=None) -> Design:
    """Run the pipeline on a mesh file and return the design state.

    Parameters
    ----------
    input_path : str or Path
    params : dict, optional — overrides of config.DEFAULTS (validated first)
    size : float, mm, optional — scale so the longest side is this long
    units : str, optional — the file's units (mm, cm, m, in)
    progress : callable(stage, event, seconds), optional
    stages : list of stage names to run (default: all)
    """
    p = params_mod.validate(params or {})
    if size is not None or units is not None:
        load_mod.scale_factor(1.0, size, units)  # refuse a bad --size/--units before reading
    design = Design(p)
    design.add(input_path=str(input_path), size=size, units=units)
    for name, fn in STAGES:
        if stages is not None and name not in stages:
            continue
        if progress:
            progress(name, "start", None)
        with design.timed(name):
            fn(design)
        if progress:
            progress(name, "done", design.timings[name])
    return design
