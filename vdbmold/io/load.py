"""Stage 1a: read a triangle mesh, bring it to millimetres, diagnose it and repair it.

Reads OBJ, STL (ascii and binary), PLY, OFF, GLB/GLTF through trimesh. Diagnostics are computed
with plain numpy on the face array (fast on million-triangle scans): closedness, boundary loops,
non-manifold edges, orientation consistency, components, genus. Repairs, each counted and
reported: merging duplicate vertices, dropping degenerate and duplicate faces, dropping debris
(components far smaller than the main one), making the winding consistent, turning inside-out
closed parts and inward-facing open parts outward, and a fan across each small hole of a larger
part (the dropouts of a scan). Other openings are left as they are: no fan is laid across a
scan's rim (across the rims of overlapping scans a fan is a wall through the object). The solid stage
closes them with the generalized winding number of all parts together, and measures what that
invented; it refuses a scan of one side only (solid.py, pipeline.stage_solid).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from vdbmold import config
from vdbmold import params as params_mod
from vdbmold.errors import InputError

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


def read_mesh(path):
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
    import trimesh

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            loaded = trimesh.load(str(path), process=False)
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
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces, dtype=np.int64).reshape(-1, 3)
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


def _duplicate_faces(faces):
    """Index of the first copy of each distinct face (vertex order ignored), sorted."""
    srt = np.sort(faces, axis=1)
    n = int(faces.max()) + 1
    if n < 2**20:  # one int64 key per face: much faster than a row-wise unique
        keys = (srt[:, 0] * n + srt[:, 1]) * n + srt[:, 2]
        _, first = np.unique(keys, return_index=True)
    else:
        _, first = np.unique(srt, axis=0, return_index=True)
    return np.sort(first)


def _consistent(directed, inverse, counts):
    """True when every edge shared by two faces is walked once each way."""
    fwd = np.where(directed[:, 0] < directed[:, 1], 1.0, -1.0)
    balance = np.bincount(inverse, weights=fwd, minlength=len(counts))
    return bool(np.all(balance[counts == 2] == 0))


def _edge_table(faces):
    """Directed edges, their undirected keys, and per-key counts."""
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    lo = directed.min(axis=1)
    hi = directed.max(axis=1)
    n = int(faces.max()) + 1
    keys = lo * n + hi
    uniq, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    return directed, keys, uniq, inverse, counts


def _components(n_vertices, faces):
    """Component label per vertex and per face (vertex-connected)."""
    e = faces[:, [0, 1, 1, 2]].reshape(-1, 2)
    g = coo_matrix((np.ones(len(e), dtype=np.int8), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    n, labels = connected_components(g, directed=False)
    return n, labels, labels[faces[:, 0]]


def boundary_loops(faces, table=None):
    """Ordered boundary loops, as lists of directed edges (a, b) that belong to a face.

    A vertex where several loops touch is walked greedily; every boundary edge ends up in
    exactly one loop. `table` is `_edge_table(faces)` when the caller has it.
    """
    directed, keys, uniq, inverse, counts = table if table is not None else _edge_table(faces)
    bnd = directed[counts[inverse] == 1]
    if len(bnd) == 0:
        return []
    order = np.argsort(bnd[:, 0], kind="stable")
    bnd = bnd[order]
    starts = {}
    for idx, a in enumerate(bnd[:, 0].tolist()):
        starts.setdefault(a, []).append(idx)
    used = np.zeros(len(bnd), dtype=bool)
    loops = []
    for first in range(len(bnd)):
        if used[first]:
            continue
        loop = []
        e = first
        while e is not None and not used[e]:
            used[e] = True
            a, b = int(bnd[e, 0]), int(bnd[e, 1])
            loop.append((a, b))
            nxt = None
            for cand in starts.get(b, ()):
                if not used[cand]:
                    nxt = cand
                    break
            e = nxt
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def _loop_shape(vertices, loop):
    """(diameter mm, flatness = rms distance to best plane / diameter) of a boundary loop."""
    p = vertices[loop[:, 0]]
    diameter = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    if len(p) < 4 or diameter == 0:
        return diameter, 0.0
    s = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    return diameter, float(s[-1] / np.sqrt(len(p)) / diameter)


def diagnose(vertices, faces) -> MeshReport:
    """Diagnostics of a triangle mesh (no repair)."""
    return _diagnose(vertices, faces)[0]


def _diagnose(vertices, faces):
    """(MeshReport, topology) where topology = (edge table, components, boundary loops) for
    `repair`."""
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
    duplicate = len(faces) - len(_duplicate_faces(faces))
    table = _edge_table(faces)
    directed, keys, uniq, inverse, counts = table
    n_boundary_edges = int((counts == 1).sum())
    nonmanifold = int((counts > 2).sum())
    consistent = _consistent(directed, inverse, counts)
    n_comp, vlab, flab = _components(len(vertices), faces)
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    n_comp_used = len(np.unique(flab))
    loops = boundary_loops(faces, table) if n_boundary_edges else []
    largest = max((_loop_shape(vertices, lp)[0] for lp in loops), default=0.0)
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


def likely_units(longest: float) -> str | None:
    """A warning for a model whose size suggests it is not in millimetres, else None."""
    if longest < config.UNIT_WARN_LOW:
        return (
            f"the model is {longest:.4g} units across: that looks like metres "
            f"({longest * 1000:.0f} mm if so); say --units m or --size MM"
        )
    if longest > config.UNIT_WARN_HIGH:
        return (
            f"the model is {longest:.4g} units across: that looks like micrometres "
            f"({longest / 1000:.0f} mm if so); say --size MM or --units"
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


def _fill_loops(vertices, faces, loops):
    """Fan-fill each loop from its centroid; the fan follows the surrounding orientation."""
    new_v = [vertices]
    new_f = [faces]
    n = len(vertices)
    for loop in loops:
        new_v.append(vertices[loop[:, 0]].mean(axis=0)[None])
        # loop edges (a, b) are edges of existing faces; the patch walks them as (b, a)
        new_f.append(np.column_stack([loop[:, 1], loop[:, 0], np.full(len(loop), n)]))
        n += 1
    return np.concatenate(new_v), np.concatenate(new_f)


def repair(vertices, faces, params: dict, topology=None):
    """Repair a mesh so that it can bound a solid: `_repair` without its last value."""
    return _repair(vertices, faces, params, topology)[:4]


def _repair(vertices, faces, params: dict, topology=None):
    """Repair a mesh so that it can bound a solid.

    Returns (vertices, faces, repairs, clean, closed): `repairs` lists {"what", "count", "detail"};
    `clean` is True when the surface needed nothing but vertex welding and is closed and
    consistently oriented; `closed` when no opening is left (slits, edges used twice the same
    way, do not count: the ray-stab vote of `solid.solidify` survives them). Openings other than
    small holes stay open (see the module's docstring). `topology` is what
    `_diagnose` computed for these faces, reused while the faces are unchanged.
    """
    n_faces_in = len(faces)
    repairs = []
    clean = True

    def note(what, count, detail):
        repairs.append({"what": what, "count": int(count), "detail": detail})

    tri = vertices[faces]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    diag = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    if diag == 0:
        raise InputError("the mesh has zero extent (all vertices coincide)")
    bad = (
        (area2 <= (1e-12 * diag) ** 2)
        | (faces[:, 0] == faces[:, 1])
        | (faces[:, 1] == faces[:, 2])
        | (faces[:, 2] == faces[:, 0])
    )
    if bad.any():
        note("removed degenerate faces", bad.sum(), "zero-area triangles")
        faces = faces[~bad]
        area2 = area2[~bad]
    first = _duplicate_faces(faces)
    if len(first) < len(faces):
        note("removed duplicate faces", len(faces) - len(first), "triangles listed twice")
        keep = first
        faces = faces[keep]
        area2 = area2[keep]
        clean = False
    if len(faces) == 0:
        raise InputError("the mesh has no triangle with a non-zero area")

    # debris: components whose area is a small fraction of the largest one
    if topology is not None and len(faces) == n_faces_in:
        n_comp, vlab, flab = topology[1]
    else:
        n_comp, vlab, flab = _components(len(vertices), faces)
    comp_area = np.bincount(flab, weights=area2 / 2, minlength=n_comp)
    has_faces = np.bincount(flab, minlength=n_comp) > 0
    small = has_faces & (comp_area < params["debris"] * comp_area.max())
    if small.any():
        drop = small[flab]
        note(
            "dropped debris",
            int(small.sum()),
            f"{int(drop.sum())} triangles in parts below {params['debris']:.0%} of the largest "
            f"part's area ({comp_area[small].sum():.1f} mm^2 in all)",
        )
        faces = faces[~drop]
        clean = False

    # openings (loops of fewer than 3 vertices are slits, an edge used twice the same way, not
    # openings). Small holes in a large part (dropouts of a scan) get a fan; every other opening
    # (a scan's rim, a base never seen) is left to the winding number in the solid stage.
    if topology is not None and len(faces) == n_faces_in:
        table, loops = topology[0], topology[2]
    else:
        table = _edge_table(faces)
        loops = boundary_loops(faces, table)
    loops = [lp for lp in loops if len(np.unique(lp)) >= 3]
    closed = True
    if loops:
        clean = False
        if len(flab) != len(faces):
            n_comp, vlab, flab = _components(len(vertices), faces)
        tri = vertices[faces]
        part_area = np.bincount(
            flab,
            weights=np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) / 2,
            minlength=n_comp,
        )
        width = np.array([_loop_shape(vertices, lp)[0] for lp in loops])
        part = np.array([vlab[lp[0, 0]] for lp in loops])
        small = (width <= config.SMALL_HOLE_MM) & (part_area[part] >= config.SMALL_HOLE_PART_RATIO * width**2)
        if small.any():
            vertices, faces = _fill_loops(vertices, faces, [lp for lp, s in zip(loops, small) if s])
            table = _edge_table(faces)
            n_comp = None
            note(
                "filled small holes",
                int(small.sum()),
                f"holes up to {config.SMALL_HOLE_MM:g} mm across in larger parts, each closed by a fan from its centre",
            )
        if (~small).any():
            closed = False
            note(
                "left openings to the winding number",
                int((~small).sum()),
                f"boundary loops, the widest {width[~small].max():.1f} mm across; no triangle is added: the "
                "solid's sign comes from the generalized winding number of all parts together, which spans them",
            )
    # orientation
    if not _consistent(table[0], table[3], table[4]):
        import trimesh

        m = trimesh.Trimesh(vertices, faces, process=False)
        trimesh.repair.fix_winding(m)
        faces = np.asarray(m.faces, dtype=np.int64)
        note("made the winding consistent", 1, "faces reoriented to agree with their neighbours")
        clean = False
        table = _edge_table(faces)
        n_comp = None

    # closed parts that are inside out (negative volume): an inverted part overlapping another
    # would cancel it in the winding number
    _, _, _, inv_e, counts = table
    if n_comp is None or len(flab) != len(faces):
        n_comp, _, flab = _components(len(vertices), faces)
    open_edges_per_face = (counts[inv_e] != 2).reshape(-1, 3).sum(axis=1)
    edge_open = np.bincount(flab, weights=open_edges_per_face, minlength=n_comp) > 0
    tri = vertices[faces]
    vol6 = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))
    comp_vol = np.bincount(flab, weights=vol6, minlength=n_comp)
    inverted = ~edge_open & (comp_vol < 0)
    if inverted.any():
        flip = inverted[flab]
        faces = faces.copy()
        faces[flip] = faces[flip][:, ::-1]
        note(
            "turned inside-out parts outward",
            int(inverted.sum()),
            f"{int(flip.sum())} triangles of closed parts with negative volume reversed",
        )
        clean = False

    # open parts facing inward (a range scan stored facing away from its scanner): the winding
    # number needs every part facing outward
    if edge_open.any():
        from vdbmold.analysis.winding import outward_flips

        open_parts = np.nonzero(edge_open & (np.bincount(flab, minlength=n_comp) > 0))[0]
        turn = open_parts[outward_flips(vertices, faces, flab, open_parts)]
        if len(turn):
            flip = np.isin(flab, turn)
            faces = faces.copy()
            faces[flip] = faces[flip][:, ::-1]
            note(
                "turned open parts outward",
                len(turn),
                f"{int(flip.sum())} triangles of open parts that faced inward reversed",
            )
            clean = False

    if (counts > 2).any():
        clean = False
        note(
            "found non-manifold edges",
            int((counts > 2).sum()),
            "kept; the solid's sign comes from winding numbers, which tolerate them",
        )

    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    remap = np.cumsum(used) - 1
    return vertices[used], remap[faces], repairs, clean, closed


def load(path, size=None, units=None, params=None, strict: bool = True) -> LoadedMesh:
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
    if size is None and units is None:
        w = likely_units(longest)
        if w:
            warns.append(w)
    s = scale_factor(longest, size, units)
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
        if min(report.extents) <= 1e-9 * max(max(report.extents), 1e-300):
            raise InputError(
                f"{path} is flat (zero thickness along one axis): a sheet has no volume "
                "to cast; give a closed surface that bounds a solid"
            )
        v, f, repairs, clean, closed = _repair(vertices, faces, p, topology)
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
