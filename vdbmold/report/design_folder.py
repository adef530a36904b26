"""The design folder: its files written from a design (`write_design_files`), and read back
(`DesignFolder`). What each file holds: docs/method.md, section "The design folder".

`write_design_files` writes into a folder that exists; `vdbmold design` gives it the temporary
folder of `io.atomic.atomic_folder`, so that OUT is written whole or not at all. The report
(report.html, INSTRUCTIONS.md) is written afterwards from these files (report.page).

`vdbmold report` works from the files alone, so `DesignFolder` reads what `vdbmold design`
wrote — design.json, the grids, the meshes — and nothing else (not the input mesh, which may have
moved). Keys that later stages add (`parts`, `fabrication`) are read with defaults: a folder
written before the printable parts existed still reads, and says so (`parts_built`).

Surfaces are in the input's frame, mm. Where a part's own mesh is missing, a voxel stand-in is
made from the grids (`piece_mesh`): the silicone piece as the marching-cubes surface of its side
labels, which shows its shape but not its slits (those come from the membranes, `slits`).
"""

from __future__ import annotations

import json
import os
from functools import cached_property
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import ArrayLike
from skimage import measure

from vdbmold.analysis import cut_mesh, release
from vdbmold.analysis.cut_mesh import CLASS_OBJECT, TAG_MEMBRANE, TAG_PARTING, CutMesh, read_ply
from vdbmold.analysis.pouring import piece_surface
from vdbmold.errors import InputError
from vdbmold.grid import Grid
from vdbmold.io import vdb
from vdbmold.io.design_json import design_json, write_json
from vdbmold.parts import export
from vdbmold.parts.part import COLOURS, object_mesh
from vdbmold.report import pictures
from vdbmold.state import Design

#: The parts of a built design (the fabrication stage), in the order a maker meets them.
PART_NAMES = ("silicone_1", "silicone_2", "shell_1", "shell_2", "metamold_1", "metamold_2")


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
    export.write_parts(tmp, design.parts, obj, COLOURS, bed=design.params["bed"])
    dirs = {"silicone_1": design.parting.d1, "silicone_2": design.parting.d2}
    dirs.update({f"shell_{k}": design.parts_report["pull"][f"shell_{k}"]["direction"] for k in (1, 2)})
    meshes = {"object": (obj.vertices, obj.faces)}
    meshes.update({n: (pt.mesh.vertices, pt.mesh.faces) for n, pt in design.parts.items() if not n.startswith("pin_")})
    pictures.parts_figure(tmp / "parts.png", meshes, COLOURS, dirs)


class DesignFolder:
    """The files of one design folder, read lazily.

    Parameters
    ----------
    path : str or Path — a folder written by `vdbmold design`

    Raises
    ------
    InputError — when the folder does not exist or holds no readable design.json
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.is_dir():
            raise InputError(f"{self.path} is not a folder: give a folder written by 'vdbmold design'")
        dj = self.path / "design.json"
        if not dj.is_file():
            raise InputError(
                f"{self.path} is not a design folder (it has no design.json): give a folder written by 'vdbmold design'"
            )
        try:
            doc = json.loads(dj.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"{dj} cannot be read as JSON ({exc})") from None
        if not isinstance(doc, dict) or not isinstance(doc.get("parameters"), dict):
            raise InputError(f"{dj} is not a vdbmold design (no 'parameters')")
        self.doc = doc

    # --- design.json, defensively ------------------------------------------------------------

    def get(self, *keys: str | int, default: object = None) -> object:
        """doc[k0][k1]..., or `default` where a key is missing or a level is not a dict."""
        x = self.doc
        for k in keys:
            if (isinstance(x, dict) and k in x and x[k] is not None) or (
                isinstance(x, list) and isinstance(k, int) and -len(x) <= k < len(x)
            ):
                x = x[k]
            else:
                return default
        return x

    @property
    def parts(self) -> dict:
        """design.json `parts`: {name: {...}} (empty before the fabrication stage)."""
        p = self.get("parts", default={})
        return {k: v for k, v in p.items() if isinstance(v, dict)} if isinstance(p, dict) else {}

    @property
    def fabrication(self) -> dict:
        """design.json `fabrication` (empty before the fabrication stage)."""
        f = self.get("fabrication", default={})
        return f if isinstance(f, dict) else {}

    @property
    def parts_built(self) -> bool:
        """True when the printable parts are in the folder (their meshes or their entries)."""
        return any(self.has(f"{n}.stl") for n in PART_NAMES) or any(n in self.parts for n in PART_NAMES)

    def has(self, name: str) -> bool:
        """The folder holds the file `name`."""
        return (self.path / name).is_file()

    @property
    def name(self) -> str:
        """The model's name: the input file's stem (or the folder's name)."""
        p = self.get("input", "path")
        return Path(p).stem if isinstance(p, str) and p else self.path.name

    def pieces(self) -> list:
        """design.json metrics.pieces (side, volume mm^3, betti), a list of dicts."""
        p = self.get("metrics", "pieces", default=[])
        return [x for x in p if isinstance(x, dict)] if isinstance(p, list) else []

    def parting_direction(self, k: int) -> np.ndarray | None:
        """Parting direction k (1 or 2), a unit vector, or None."""
        d = self.get("directions", "parting", k - 1)
        return np.asarray(d, dtype=np.float64) if d is not None else None

    # --- grids and meshes ----------------------------------------------------------------------

    @cached_property
    def object_mesh(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The object's surface (vertices (n, 3) mm, faces (m, 3)), or None: the `object` node of
        assembly.glb where there is one, else the zero level of object_sdf.vdb."""
        if self.has("assembly.glb"):
            m = glb_meshes(self.path / "assembly.glb").get("object")
            if m is not None:
                return m
        if not self.has("object_sdf.vdb"):
            return None
        sdf, g = vdb.read_grid(self.path / "object_sdf.vdb", "object_sdf")
        return level_surface(sdf, g, 0.0)

    @cached_property
    def sides(self) -> tuple[np.ndarray, Grid] | None:
        """(side labels (int8 array), Grid) from sides.vdb, or None."""
        if not self.has("sides.vdb"):
            return None
        s, g = vdb.read_grid(self.path / "sides.vdb", "sides")
        return np.rint(s).astype(np.int8), g

    @cached_property
    def cut_mesh(self) -> CutMesh | None:
        """The cut mesh C (cut_mesh.CutMesh) from membranes.ply, or None."""
        if not self.has("membranes.ply"):
            return None
        return read_ply(self.path / "membranes.ply")

    def piece_mesh(self, k: int) -> tuple[np.ndarray, np.ndarray, str] | None:
        """Silicone piece k as (vertices, faces, source): silicone_k.stl where it exists (source
        'silicone_k.stl'), else the voxel stand-in (source 'voxels'); None if neither can be made."""
        f = f"silicone_{k}.stl"
        if self.has(f):
            m = trimesh.load(self.path / f, force="mesh", process=False)
            return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64), f
        if self.sides is None:
            return None
        s, g = self.sides
        if not np.any(s == k):
            return None
        v, faces = piece_surface(s, k, g)
        return v, faces[:, ::-1].copy(), "voxels"  # outward normals (marching cubes winds them inwards here)

    def slits(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The rims of the membranes inside silicone piece k, as segments (a (n, 3), b (n, 3)) mm:
        where a slit meets the object's cavity, the parting face or the outer boundary."""
        c = self.cut_mesh
        if c is None or self.sides is None:
            return np.zeros((0, 3)), np.zeros((0, 3))
        mem = np.flatnonzero(c.tags == TAG_MEMBRANE)
        if len(mem) == 0:
            return np.zeros((0, 3)), np.zeros((0, 3))
        side = face_sides(c.vertices[c.faces[mem]].mean(axis=1), *self.sides)
        f = c.faces[mem[side == k]]
        a, b = boundary_edges(f)
        return c.vertices[a], c.vertices[b]

    def parting_line(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the parting surface meets the object, as segments (a, b) mm."""
        c = self.cut_mesh
        if c is None:
            return np.zeros((0, 3)), np.zeros((0, 3))
        a, b = boundary_edges(c.faces[c.tags == TAG_PARTING])
        on = (c.vertex_class[a] == CLASS_OBJECT) & (c.vertex_class[b] == CLASS_OBJECT)
        return c.vertices[a[on]], c.vertices[b[on]]


def level_surface(
    field: np.ndarray, grid: Grid, level: float, gradient_direction: str = "descent"
) -> tuple[np.ndarray, np.ndarray] | None:
    """Marching cubes of a dense field on `grid` at `level`: (vertices mm, faces), or None.
    With the default `gradient_direction` a signed distance (negative inside) gets outward faces."""
    if not (np.nanmin(field) < level < np.nanmax(field)):
        return None
    v, f, _, _ = measure.marching_cubes(
        np.asarray(field, np.float32), level, spacing=(grid.voxel_size,) * 3, gradient_direction=gradient_direction
    )
    return v + np.asarray(grid.origin), f.astype(np.int64)


def boundary_edges(faces: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Edges used by exactly one face of `faces` (m, 3): (a, b) vertex indices."""
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    u, count = np.unique(e, axis=0, return_counts=True)
    once = u[count == 1]
    return once[:, 0], once[:, 1]


def face_sides(points: np.ndarray, side: np.ndarray, grid: Grid) -> np.ndarray:
    """The side label (1 or 2) of the silicone at `points` (n, 3) mm: the label of the nearest
    voxel, or of the first labelled voxel of the cell around the point (0 if none)."""
    ijk = grid.world_to_index(points)
    base = np.floor(ijk).astype(np.int64)
    best = np.zeros(len(points), np.int8)
    dist = np.full(len(points), np.inf)
    shape = np.asarray(side.shape)
    for off in np.ndindex(2, 2, 2):
        c = base + off
        ok = np.all((c >= 0) & (c < shape), axis=1)
        lab = np.zeros(len(points), np.int8)
        lab[ok] = side[c[ok, 0], c[ok, 1], c[ok, 2]]
        d = np.linalg.norm(c - ijk, axis=1)
        better = (lab > 0) & (d < dist)
        best[better] = lab[better]
        dist[better] = d[better]
    return best


def glb_meshes(path: str | os.PathLike) -> dict:
    """{node name: (vertices (n, 3), faces (m, 3))} of a glTF binary, each in place (its node
    transform applied)."""
    scene = trimesh.load(path, force="scene")
    out = {}
    for node in scene.graph.nodes_geometry:
        transform, gname = scene.graph[node]
        geom = scene.geometry[gname]
        if not hasattr(geom, "faces"):
            continue
        v = trimesh.transform_points(np.asarray(geom.vertices, np.float64), transform)
        out[str(node)] = (v, np.asarray(geom.faces, np.int64))
    return out
