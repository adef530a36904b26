"""The design folder's files: the grids, the meshes, the pictures, the printable parts and
design.json, each written from what the stages left in the design (what each file holds:
docs/method.md, section "The design folder").

`write_design_files` writes into a folder that exists; `vdbmold design` gives it the temporary
folder of `io.atomic.atomic_folder`, so that OUT is written whole or not at all. The report
(report.html, INSTRUCTIONS.md) is written afterwards from these files (report.page).
"""

from __future__ import annotations

import os
from pathlib import Path

from vdbmold.analysis import cut_mesh, release
from vdbmold.io import vdb
from vdbmold.io.design_json import design_json, write_json
from vdbmold.parts import export
from vdbmold.parts.build import COLOURS, object_mesh
from vdbmold.report import pictures
from vdbmold.state import Design


def write_design_files(design: Design, folder: str | os.PathLike, peak_mb: float) -> None:
    """The design folder's files, written into an existing folder; `peak_mb` (the run's peak
    memory, MB) goes into design.json. Each stage's files are written when the design has
    that stage's results."""
    tmp = Path(folder)
    vdb.write_grids(tmp / "object_sdf.vdb", [("object_sdf", design.object_sdf, "level_set", design.grid)])
    if design.has("object_surface"):
        pictures.invented_figure(
            tmp / "invented.png", *design.object_surface, design.invented_faces, design.solid_report["invented_share"]
        )
    if design.has("escape"):
        _write_sides(design, tmp)
    if design.has("cuts"):
        vdb.write_grids(
            tmp / "cuts.vdb", [("cuts", release.pack_cuts(design.cuts, design.cut_tags), "int", design.grid)]
        )
    if design.has("cut_mesh"):
        _write_cut_mesh(design, tmp)
    if design.has("pouring"):
        pictures.pouring_figure(tmp / "pouring.png", design.pouring, design.params["tilt_deg"])
    if design.has("parts"):
        _write_parts(design, tmp)
    write_json(tmp / "design.json", design_json(design, peak_mb))


def _write_sides(design: Design, tmp: Path) -> None:
    """escape.vdb, sides.vdb and sides.png: the escape distance and the silicone side of each voxel."""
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


def _write_cut_mesh(design: Design, tmp: Path) -> None:
    """membranes.ply (the cut mesh C), parting.ply (its parting surface) and membranes.png."""
    c = design.cut_mesh
    cut_mesh.write_ply(tmp / "membranes.ply", c)
    cut_mesh.write_ply(tmp / "parting.ply", c.part(cut_mesh.TAG_PARTING))
    pictures.cut_mesh_figure(tmp / "membranes.png", c, *design.object_surface, [design.parting.d1, design.parting.d2])


def _write_parts(design: Design, tmp: Path) -> None:
    """The printable parts (STL, 3MF, assembly.glb: parts.export) and parts.png, every part
    exploded along its pull direction."""
    obj = object_mesh(design)
    export.write_parts(tmp, design.parts, obj, COLOURS)
    dirs = {"silicone_1": design.parting.d1, "silicone_2": design.parting.d2}
    dirs.update({f"shell_{k}": design.parts_report["pull"][f"shell_{k}"]["direction"] for k in (1, 2)})
    meshes = {"object": (obj.vertices, obj.faces)}
    meshes.update({n: (pt.mesh.vertices, pt.mesh.faces) for n, pt in design.parts.items() if not n.startswith("pin_")})
    pictures.parts_figure(tmp / "parts.png", meshes, COLOURS, dirs)
