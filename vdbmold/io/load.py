"""Stage 1a: read a triangle mesh, bring it to millimetres, diagnose it and repair it.

Reads OBJ, STL (ascii and binary), PLY, OFF, GLB/GLTF through trimesh. Diagnostics are computed
with plain numpy on the face array (io/mesh_topology.py; fast on million-triangle scans):
closedness, boundary loops, non-manifold edges, orientation consistency, components, genus.
Vertices at identical positions are merged here; the other repairs, each counted and reported,
are io/repair.py's (degenerate and duplicate faces, debris, small holes, winding, parts facing
inward). Openings other than small holes are left as they are: the solid stage closes them with
the generalized winding number of all parts together, and measures what that invented; it
refuses a scan of one side only (analysis/solid.py, pipeline.stage_solid).
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from vdbmold import config
from vdbmold import params as params_mod
from vdbmold.errors import InputError
from vdbmold.io.mesh_topology import (
    boundary_loops,
    components,
    consistent_winding,
    duplicate_faces,
    edge_table,
    loop_shape,
)
from vdbmold.io.repair import repair_mesh
from vdbmold.io.stl import read_stl

SUPPORTED = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")


@dataclass
class MeshReport:
    """What `diagnose` found; everything is JSON-friendly."""

    triangles: int
    vertices: int
    closed: bool
    components: int
    boundary_loops: int
    largest_hole: float  # mm (bbox diagonal of the largest boundary loop)
    nonmanifold_edges: int
    winding_consistent: bool
    degenerate_faces: int
    duplicate_faces: int
    genus: int | None
    bounds: list
    extents: list

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class LoadedMesh:
    """A mesh in millimetres, in the input's frame (scaled about the origin, never moved)."""

    vertices: np.ndarray  # (n, 3) float64, mm
    faces: np.ndarray  # (m, 3) int64
    path: str
    scale: float  # input units -> mm
    report: MeshReport  # of the input, after scaling
    repairs: list = field(default_factory=list)  # [{"what", "count", "detail"}]
    clean: bool = True  # closed, consistent and needed no repair that changes the surface
    warnings: list = field(default_factory=list)
    closed: bool = True  # after the repairs no opening is left (solid.solidify takes it; else solidify_open)
    refusal: str | None = None  # load(strict=False): why `design` would refuse it, else None


def read_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a mesh file; returns (vertices (n, 3) float64, faces (m, 3) int64) in file units."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path} is a folder; give a mesh file ({', '.join(SUPPORTED)})")
    if path.suffix.lower() not in SUPPORTED:
        raise InputError(f"{path}: unsupported format '{path.suffix}'; use one of {', '.join(SUPPORTED)}")
    if path.stat().st_size == 0:
        raise InputError(f"{path} is empty")
    ext = path.suffix.lower()
    if ext == ".stl":
        return _checked(path, *read_stl(path))
    source = str(path)
    if ext in TEXT_FORMATS:
        text = _text(path)
        if text is not None:  # not UTF-8: decoded here, so that the reader needs no guessing
            source = io.BytesIO(text.encode("utf-8"))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            loaded = trimesh.load(source, file_type=ext[1:], process=False)
    except Exception as exc:  # trimesh raises many types on garbage; all mean "not a mesh"
        raise InputError(
            f"{path} could not be read as a {path.suffix[1:].upper()} mesh "
            f"({type(exc).__name__}: {exc}); check that the file is complete"
        ) from None
    if isinstance(loaded, trimesh.Scene):
        meshes = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)] if loaded.geometry else []
        if not meshes:
            raise InputError(f"{path} holds no triangle mesh")
        loaded = trimesh.util.concatenate(meshes)
    if not isinstance(loaded, trimesh.Trimesh):
        raise InputError(f"{path} holds {type(loaded).__name__} data, not triangles; vdbmold needs a triangle mesh")
    return _checked(path, loaded.vertices, loaded.faces)


#: The formats that are text only (OBJ, OFF); PLY and glTF may be binary.
TEXT_FORMATS = (".obj", ".off")


def _text(path: Path) -> str | None:
    """The text of an OBJ or OFF file that is not UTF-8 (decoded as Latin-1, which any byte is),
    None when it is UTF-8 (trimesh reads it as it is); InputError when the bytes are binary data,
    not text."""
    data = path.read_bytes()
    try:
        data.decode("utf-8")
        return None
    except UnicodeDecodeError:
        pass
    control = sum(data.count(bytes([c])) for c in (*range(0, 9), *range(14, 32)))
    if b"\0" in data or control > 0.01 * len(data):
        raise InputError(
            f"{path} holds binary data, not the text of an {path.suffix[1:].upper()} file; "
            "check that it is the file you meant, and that it was copied whole"
        )
    return data.decode("latin-1")


def _checked(path: Path, vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(vertices float64, faces int64) of a file read, refused (InputError) with no triangles,
    non-finite coordinates or faces that name missing vertices."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0 or len(vertices) == 0:
        raise InputError(f"{path} has no triangles")
    if not np.all(np.isfinite(vertices)):
        bad = int((~np.isfinite(vertices)).any(axis=1).sum())
        raise InputError(
            f"{path} has {bad} vertices with NaN or infinite coordinates; "
            "fix or remove them in the program that wrote the file"
        )
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InputError(f"{path} has faces that refer to missing vertices")
    return vertices, faces


def diagnose(vertices: np.ndarray, faces: np.ndarray) -> MeshReport:
    """Diagnostics of a triangle mesh (no repair)."""
    return _diagnose(vertices, faces)[0]


def _diagnose(vertices, faces):
    """(MeshReport, topology) where topology = (edge table, components, boundary loops) for
    `repair.repair_mesh`."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    tri = vertices[faces]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    scale = max(float(np.ptp(vertices, axis=0).max()), 1e-300)
    degenerate = (
        (area2 <= (1e-12 * scale) ** 2)
        | (faces[:, 0] == faces[:, 1])
        | (faces[:, 1] == faces[:, 2])
        | (faces[:, 2] == faces[:, 0])
    )
    duplicate = len(faces) - len(duplicate_faces(faces))
    table = edge_table(faces)
    directed, keys, uniq, inverse, counts = table
    n_boundary_edges = int((counts == 1).sum())
    nonmanifold = int((counts > 2).sum())
    consistent = consistent_winding(directed, inverse, counts)
    n_comp, vlab, flab = components(len(vertices), faces)
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    n_comp_used = len(np.unique(flab))
    loops = boundary_loops(faces, table) if n_boundary_edges else []
    largest = max((loop_shape(vertices, lp)[0] for lp in loops), default=0.0)
    closed = n_boundary_edges == 0 and nonmanifold == 0
    genus = None
    if closed:
        chi = int(used.sum()) - len(uniq) + len(faces)
        genus = int(round(n_comp_used - chi / 2))
    lo = vertices[used].min(axis=0)
    hi = vertices[used].max(axis=0)
    return MeshReport(
        triangles=int(len(faces)),
        vertices=int(used.sum()),
        closed=bool(closed),
        components=int(n_comp_used),
        boundary_loops=len(loops),
        largest_hole=largest,
        nonmanifold_edges=nonmanifold,
        winding_consistent=bool(consistent),
        degenerate_faces=int(degenerate.sum()),
        duplicate_faces=int(duplicate),
        genus=genus,
        bounds=[lo.tolist(), hi.tolist()],
        extents=(hi - lo).tolist(),
    ), (table, (n_comp, vlab, flab), loops)


def size_refusal(longest_mm: float, units: str | None) -> str | None:
    """Why an object whose longest side is `longest_mm` (after --units) cannot be meant as it is
    (below config.SIZE_MIN_MM or above config.SIZE_MAX_MM: a file in other units), or None."""
    read_as = f"read in {units}" if units else "read as millimetres"
    fix = "give --units (mm, cm, m, in) for the file's units, or --size MM for the length you want"
    if longest_mm < config.SIZE_MIN_MM:
        return (
            f"the object is {longest_mm:.3g} mm long ({read_as}), less than {config.SIZE_MIN_MM:g} mm: the file is "
            f"probably in other units (metres would make it {longest_mm * 1000:.3g} mm); {fix}"
        )
    if longest_mm > config.SIZE_MAX_MM:
        return (
            f"the object is {longest_mm:.3g} mm long ({read_as}), more than {config.SIZE_MAX_MM / 1000:g} m: the "
            f"file is probably in other units (micrometres would make it {longest_mm / 1000:.3g} mm); {fix}"
        )
    return None


def scale_factor(extents_longest: float, size: float | None, units: str | None) -> float:
    """Factor from file units to mm, from --size (longest side, mm) or --units."""
    if size is not None and units is not None:
        raise InputError("give --size or --units, not both")
    if size is not None:
        size = float(size)
        if not np.isfinite(size) or size <= 0:
            raise InputError(f"--size must be > 0 mm, got {size}")
        if extents_longest <= 0:
            raise InputError("the model has zero extent; it cannot be scaled")
        return size / extents_longest
    if units is not None:
        if units not in config.UNIT_SCALE:
            raise InputError(f"--units must be one of {', '.join(config.UNIT_SCALE)}, got '{units}'")
        return config.UNIT_SCALE[units]
    return 1.0


def _weld(vertices, faces):
    """Merge vertices with identical coordinates (texture/normal seams); returns count merged."""
    uniq, first, inverse = np.unique(vertices, axis=0, return_index=True, return_inverse=True)
    merged = len(vertices) - len(uniq)
    return uniq, inverse.reshape(-1)[faces], merged


def load(
    path: str | Path,
    size: float | None = None,
    units: str | None = None,
    params: dict | None = None,
    strict: bool = True,
) -> LoadedMesh:
    """Read, scale to mm, diagnose and repair a mesh file.

    Parameters
    ----------
    path : str or Path
    size : float, mm, optional — the longest side after scaling
    units : {"mm", "cm", "m", "in"}, optional
    params : dict, optional — `debris` (its default: params.PARAMETERS)
    strict : bool — raise InputError for a readable mesh that cannot bound a solid (flat, no
        area); when False, return it unrepaired with the reason in `refusal` (`vdbmold info`)
    """
    p = params_mod.defaults()
    p.update(params or {})
    vertices, faces = read_mesh(path)
    longest = float(np.ptp(vertices[np.unique(faces)], axis=0).max())
    warns = []
    s = scale_factor(longest, size, units)
    absurd = size_refusal(longest * s, units) if size is None else None  # --size always wins
    vertices = vertices * s
    # STL has no shared vertices and OBJ splits them at texture and normal seams: weld first,
    # so that the diagnosis is about the surface, not the file format.
    vertices, faces, merged = _weld(vertices, faces)
    report, topology = _diagnose(vertices, faces)
    welded = (
        [
            {
                "what": "welded vertices",
                "count": int(merged),
                "detail": "vertices at identical positions (seams of the file format) merged",
            }
        ]
        if merged
        else []
    )
    try:
        if absurd:
            raise InputError(f"{path}: {absurd}")
        if min(report.extents) <= 1e-9 * max(max(report.extents), 1e-300):
            raise InputError(
                f"{path} is flat (zero thickness along one axis): a sheet has no volume "
                "to cast; give a closed surface that bounds a solid"
            )
        v, f, repairs, clean, closed = repair_mesh(vertices, faces, p, topology)
    except InputError as exc:
        if strict:
            raise
        return LoadedMesh(
            vertices=vertices,
            faces=faces,
            path=str(path),
            scale=s,
            report=report,
            repairs=welded,
            clean=False,
            warnings=warns,
            closed=report.closed,
            refusal=str(exc),
        )
    return LoadedMesh(
        vertices=v,
        faces=f,
        path=str(path),
        scale=s,
        report=report,
        repairs=welded + repairs,
        clean=clean and report.closed and report.winding_consistent,
        warnings=warns,
        closed=closed,
    )
