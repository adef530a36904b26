"""Closed triangle meshes for the parts: conversion to and from manifold3d, surfaces of fields,
and the counts a slicer would check (closed, manifold, oriented, bodies, Euler characteristic).

A part is a `TriMesh` (vertices (n, 3) float64 mm, faces (m, 3) int64, outward-oriented).
manifold3d (https://github.com/elalish/manifold) holds the exact booleans; it accepts only
oriented 2-manifolds and reports why it refused anything else (`Manifold.status()`), which is
how the exact path decides it cannot be used.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from skimage import measure

from vdbmold import config
from vdbmold.errors import EnvironmentProblem, StageError
from vdbmold.grid import Grid, mask_box
from vdbmold.io import vdb
from vdbmold.kernels.mesh_topology import face_labels, mesh_topology
from vdbmold.kernels.meshing import lift_near_zero, mixed_cubes
from vdbmold.parts.slivers import collapse_slivers

if TYPE_CHECKING:  # manifold3d is imported late (meshes._manifold3d): for the annotations only
    from manifold3d import Manifold


@dataclass
class TriMesh:
    """A triangle mesh: vertices (n, 3) float64 mm, faces (m, 3) int64."""

    vertices: np.ndarray
    faces: np.ndarray

    def volume(self) -> float:
        """Signed volume, mm^3 (positive for a closed outward-oriented mesh)."""
        t = self.vertices[self.faces]
        return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)

    def area(self) -> float:
        t = self.vertices[self.faces]
        return float(np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum() / 2)

    def bounds(self) -> np.ndarray:
        return np.array([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def face_normals(self) -> np.ndarray:
        """Unit face normals (m, 3); zero for degenerate faces."""
        t = self.vertices[self.faces]
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        ln = np.linalg.norm(n, axis=1, keepdims=True)
        return np.where(ln > 0, n / np.maximum(ln, 1e-300), 0.0)

    def face_areas(self) -> np.ndarray:
        t = self.vertices[self.faces]
        return np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1) / 2


def _manifold3d():
    """The manifold3d module. Only the parts need it (a design with --no-parts runs without it),
    so it is imported here, late, on purpose: where it is missing, the parts stop with an
    EnvironmentProblem that says how to get it back."""
    try:
        import manifold3d  # loaded late on purpose (the docstring)
    except ImportError as exc:
        raise EnvironmentProblem(f"manifold3d is not importable ({exc}); run: pip install manifold3d") from None
    return manifold3d


def to_manifold(mesh: TriMesh) -> Manifold:
    """A manifold3d.Manifold of a mesh; raises `NotManifold` (with the library's reason) when the
    mesh is not an oriented closed 2-manifold."""
    mf = _manifold3d()
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(mesh.faces)
    # int64 indices (never negative) are uint64 bit for bit: a view, not a copy of the faces
    f = f.view(np.uint64) if f.dtype == np.int64 else f.astype(np.uint64)
    if len(f) == 0:
        raise NotManifold("the mesh has no triangles")
    m = mf.Manifold(mf.Mesh64(v, f))
    status = m.status()
    if status != mf.Error.NoError or m.is_empty():
        raise NotManifold(f"manifold3d refuses it: {str(status).split('.')[-1]}")
    return m


def from_manifold(m: Manifold) -> TriMesh:
    mesh = m.to_mesh64()
    v = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    f = np.asarray(mesh.tri_verts, dtype=np.int64).reshape(-1, 3)
    return TriMesh(v.copy(), f.copy())


class NotManifold(StageError):
    """A mesh or boolean result that manifold3d cannot take as a closed oriented 2-manifold."""


def field_surface(
    field: np.ndarray,
    grid: Grid,
    level: float = 0.0,
    method: str = "dual",
    adaptivity: float | None = None,
    overwrite: bool = False,
) -> TriMesh:
    """The closed surface {field = level} of a signed field (negative inside) on `grid`,
    outward-oriented. The field is padded by one voxel of 'outside' so that the surface closes at
    the grid's border; `overwrite`: the field (float32) may be changed, and where its border is
    outside already it is meshed as it is, without the padded copy (the pieces' doubled fields
    are the largest arrays of the parts).

    method "mc": marching cubes (Lewiner et al. 2003, scikit-image's, by slabs: marching_cubes),
    whose surface has the topology of the trilinear interpolant: where the sign pattern at the
    voxel centres is ambiguous (a face whose diagonals have the same sign), the interpolant
    decides, the same way for a field and its negation, so the two sides of a surface are cut
    consistently. Used where the topology matters (the silicone pieces).
    method "dual": OpenVDB's volume-to-mesh (a dual method, watertight, several times faster;
    `adaptivity` > 0 merges voxels where the surface is flat, config.MESH_ADAPTIVITY by default);
    its ambiguous cells may join differently, so it serves surfaces whose topology is not subtle
    (flange, plates)."""
    if method not in ("mc", "dual", "dual0"):
        raise ValueError(f"unknown meshing method {method!r}")
    in_place = overwrite and field.dtype == np.float32 and field.flags.c_contiguous and _border_above(field, level)
    field = field if in_place else np.asarray(field, dtype=np.float32)
    lo_v, hi_v = float(field.min()) - level, float(field.max()) - level
    if not lo_v < 0:
        return TriMesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    h = grid.voxel_size
    if in_place:
        f = inner = field
        if level:
            inner -= np.float32(level)
        pad, mgrid = 0, grid
    else:
        outside = max(-lo_v, hi_v, h) + h
        # the field less the level, padded by one voxel of 'outside' (written in place)
        f = np.empty(tuple(n + 2 for n in field.shape), dtype=np.float32)
        for a in range(3):
            f[(slice(None),) * a + (0,)] = outside
            f[(slice(None),) * a + (-1,)] = outside
        inner = f[1:-1, 1:-1, 1:-1]
        np.subtract(field, np.float32(level), out=inner)
        pad = 1
        mgrid = Grid(h, tuple(float(o) - h for o in grid.origin), tuple(int(n) + 2 for n in grid.shape))
    if method == "mc":
        lift_near_zero(f, np.float32(1e-4 * h))  # a surface through a voxel centre makes degenerate faces
        v, faces = marching_cubes(f)
        v *= h
        v += np.asarray(grid.origin) - pad * h
    else:
        ad = 0.0 if method == "dual0" else (config.MESH_ADAPTIVITY if adaptivity is None else adaptivity)
        v, faces = vdb.level_set_to_mesh(f, mgrid, 0.0, ad)
    faces = np.asarray(faces, dtype=np.int64)
    if _inverted(method):
        faces = faces[:, ::-1]
    return TriMesh(np.asarray(v, dtype=np.float64), np.ascontiguousarray(faces))


#: marching_cubes meshes this many layers of cubes at a time (the mask of the cubes it meshes is
#: that thick).
MC_SLAB = 32


def marching_cubes(f: np.ndarray, slab: int = MC_SLAB) -> tuple[np.ndarray, np.ndarray]:
    """scikit-image's marching cubes (Lewiner et al.) of {f = 0} (f float32, C-contiguous, no
    sample exactly 0 nor a surface through the grid's border), with the same faces (up to their
    order) and the same vertices within float32 rounding (a slab's first coordinates are smaller
    than the whole grid's), but `slab` layers of cubes at a time, each with a mask of the cubes
    that have faces (kernels.meshing.mixed_cubes): the library visits every cube, about 30 ns
    each, and skips a masked one in a sixth of that; most cubes of a piece's doubled field have
    no face. Slabs without a face are skipped. The vertices a slab's last layer shares with the
    next slab's first are computed from the same two samples on the same edge, so they are equal
    to the bit and welded by position. Returns (vertices (n, 3) float64 in index units, faces
    (m, 3) int64)."""

    n0 = f.shape[0]
    vs, fs, count = [], [], 0
    mask = np.empty((min(slab, n0 - 1) + 1,) + f.shape[1:], dtype=bool)
    for s0 in range(0, n0 - 1, slab):
        sub = f[s0 : min(s0 + slab, n0 - 1) + 1]
        m = mask[: len(sub)]
        if mixed_cubes(sub, m) == 0:
            continue
        v, fc, _, _ = measure.marching_cubes(sub, 0.0, mask=m, allow_degenerate=False)
        v = v.astype(np.float64)
        v[:, 0] += s0
        vs.append(v)
        fs.append(fc.astype(np.int64) + count)
        count += len(v)
    if not vs:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    v, faces = np.concatenate(vs), np.concatenate(fs)
    if len(vs) > 1:
        # weld the vertices on the slabs' shared planes (integer first coordinate a multiple of slab)
        x = v[:, 0]
        on = np.flatnonzero((x == np.rint(x)) & (np.rint(x) % slab == 0) & (x > 0))
        if len(on):
            _, first, inv = np.unique(v[on], axis=0, return_index=True, return_inverse=True)
            remap = np.arange(len(v))
            remap[on] = on[first[inv.ravel()]]
            keep = remap == np.arange(len(v))
            new = np.cumsum(keep) - 1
            faces = new[remap[faces]]
            v = v[keep]
    return v, faces


def _border_above(field: np.ndarray, level: float) -> bool:
    """Every value on the grid's six faces above `level` (the surface closes inside the grid)."""
    return all(bool((field[(slice(None),) * a + (i,)] > level).all()) for a in range(3) for i in (0, -1))


_INVERTED = {}


def _inverted(method: str) -> bool:
    """Whether `method` orients its faces inward for a field negative inside: its convention,
    read once off a small ball (the sign of a big mesh's volume costs a fifth of a second)."""
    if method not in _INVERTED:
        n = 9
        x = np.arange(n, dtype=np.float32) - (n - 1) / 2
        ball = np.sqrt(x[:, None, None] ** 2 + x[None, :, None] ** 2 + x[None, None, :] ** 2) - 2.6
        _INVERTED[method] = False
        _INVERTED[method] = bool(field_surface(ball, Grid(1.0, (0.0, 0.0, 0.0), (n, n, n)), method=method).volume() < 0)
    return _INVERTED[method]


def field_manifold(
    field: np.ndarray, grid: Grid, level: float = 0.0, method: str = "dual", overwrite: bool = False
) -> Manifold:
    """`field_surface` as a manifold3d.Manifold (empty Manifold for an empty field); marching-cubes
    surfaces are simplified within MC_SIMPLIFY voxels (they have two faces per voxel crossed),
    keeping their Euler characteristic: where simplifying closes a neck a hair thick (the sign
    margins leave such necks round single voxels) or drops a tiny body, the tolerance is cut to
    MC_SIMPLIFY_SAFE, and to nothing if that changes it too. `overwrite`: field_surface's."""
    return surface_manifold(field_surface(field, grid, level, method, overwrite=overwrite), grid.voxel_size, method)


def cropped_manifold(field: np.ndarray, grid: Grid, method: str, overwrite: bool = False) -> Manifold:
    """field_manifold over the box of the field's negative voxels (plus two), not the whole grid
    (`overwrite`: the field may be changed, field_surface's)."""
    box = mask_box(field < 0)
    if box is None:
        return _manifold3d().Manifold()
    lo = np.maximum(box[0] - 2, 0)
    hi = np.minimum(box[1] + 2, np.asarray(grid.shape))
    sub = Grid(
        grid.voxel_size, tuple(float(x) for x in grid.index_to_world(lo[None])[0]), tuple(int(x) for x in hi - lo)
    )
    box = field[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    return field_manifold(np.ascontiguousarray(box) if overwrite else box, sub, method=method, overwrite=overwrite)


def union(ms: list) -> Manifold:
    """The union of manifolds (None and empty ones left out) in one batch boolean; an empty
    Manifold for none."""
    mf = _manifold3d()
    ms = [m for m in ms if m is not None and not m.is_empty()]
    return mf.Manifold.batch_boolean(ms, mf.OpType.Add) if ms else mf.Manifold()


#: Directions of the nudges that move each field surface off the analysis lattice (and off each
#: other): 1 the pieces' regions, 2 the flange, 3 the plates (silicone.SPLIT_NUDGE: the coarse
#: part of a split region).
NUDGE = np.array(
    [[0.0, 0.0, 0.0], [1.0, 1.618, 2.414], [-2.236, 1.0, 1.732], [1.414, -2.646, 1.0], [2.828, 1.0, -1.618]]
)


def nudged(m: Manifold, h: float, which: int) -> Manifold:
    """A field surface moved by LATTICE_NUDGE voxels (of `h` mm) along NUDGE[which], off the
    lattice: two surfaces extracted on one lattice meet in degenerate ways (vertices on the same
    grid edges, edges in the same grid faces), which leaves touching slivers in a boolean; a
    thousandth of a voxel is enough."""
    return m.translate((config.LATTICE_NUDGE * h * NUDGE[which]).tolist())


def bounding_cube(grid: Grid) -> Manifold:
    """A cube strictly containing the grid (two voxels beyond it)."""
    mf = _manifold3d()
    lo = np.asarray(grid.origin) - 2 * grid.voxel_size
    size = grid.voxel_size * (np.asarray(grid.shape) + 3)
    return mf.Manifold.cube(size.tolist()).translate(lo.tolist())


def surface_manifold(
    s: TriMesh, voxel: float, method: str = "dual", consume: bool = False, specks: float = 0.0
) -> Manifold:
    """field_manifold's second half: a field surface (field_surface) as a Manifold, a
    marching-cubes one simplified as field_manifold says. `consume`: the surface's arrays are let
    go once the manifold is built (`s` is left empty), before simplifying, which doubles the
    manifold for a while (the pieces' surfaces have millions of faces). `specks` (mm^3): where
    simplifying pinches bodies smaller than this off the surface, they are dropped, and the rest
    is taken when it keeps the Euler characteristic (the fine part of a split piece region,
    parts/silicone.py, whose cut leaves thin wedges that the coarse part covers)."""
    mf = _manifold3d()
    if len(s.faces) == 0:
        return mf.Manifold()
    m = to_manifold(s)
    if consume:
        s.vertices, s.faces = np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    if method in ("mc", "dual0"):
        genus = m.genus()
        for tol in (config.MC_SIMPLIFY, config.MC_SIMPLIFY_SAFE):
            out = m.simplify(tol * voxel)
            if out.is_empty():
                continue
            if out.genus() == genus:
                return out
            if specks > 0 and out.genus() < genus:
                kept = [b for b in out.decompose() if abs(b.volume()) >= specks]
                out = mf.Manifold.compose(kept) if kept else mf.Manifold()
                if not out.is_empty() and out.genus() == genus:
                    return out
    return m


@dataclass
class MeshCounts:
    """What a slicer checks, counted on the mesh itself."""

    closed: bool  # every edge has exactly two faces
    manifold: bool  # closed, and every vertex's faces form one fan
    oriented: bool  # every edge is used once in each direction, and the volume is positive
    bodies: int  # connected components (faces sharing an edge)
    euler: int  # V - E + F
    volume: float  # mm^3
    area: float  # mm^2

    def to_dict(self) -> dict:
        return {
            "closed": self.closed,
            "manifold": self.manifold,
            "oriented": self.oriented,
            "bodies": self.bodies,
            "euler": self.euler,
            "volume_cm3": round(self.volume / 1000.0, 4),
            "area_cm2": round(self.area / 100.0, 3),
        }


def counts(mesh: TriMesh, welded: bool = False) -> MeshCounts:
    """Closedness, manifoldness, orientation, bodies and Euler characteristic of a mesh, as a
    slicer sees it: vertices at the same (float32) position are one vertex (`welded`: they are
    already). Counted once per mesh (cached on it), in one pass (kernels.mesh_topology)."""

    cached = getattr(mesh, "_counts", None)
    if cached is not None:
        return cached
    original = mesh
    if not (welded or getattr(mesh, "_welded", False)):
        mesh = weld(mesh)
    f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    if len(f) == 0:
        return MeshCounts(False, False, False, 0, 0, 0.0, 0.0)
    problems, unpaired, bodies, euler, fan_root = mesh_topology(f, len(mesh.vertices))
    closed = unpaired == 0 and problems == 0
    n_fans = len(np.unique(fan_root))
    n_used = int(np.count_nonzero(np.bincount(f.ravel(), minlength=len(mesh.vertices))))
    vol = mesh.volume()
    out = MeshCounts(
        closed=bool(closed),
        manifold=bool(closed and n_fans == n_used),
        oriented=bool(closed and vol > 0),
        bodies=int(bodies),
        euler=int(euler),
        volume=vol,
        area=mesh.area(),
    )
    original._counts = out
    return out


def concat(meshes: Iterable[TriMesh]) -> TriMesh:
    vs, fs, off = [], [], 0
    for m in meshes:
        vs.append(m.vertices)
        fs.append(m.faces + off)
        off += len(m.vertices)
    if not vs:
        return TriMesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    return TriMesh(np.concatenate(vs), np.concatenate(fs))


def face_components(faces: np.ndarray) -> tuple[int, np.ndarray]:
    """(number, label per face) of the face-connected components (faces sharing an edge by
    vertex index)."""

    f = np.ascontiguousarray(faces, dtype=np.int64)
    if len(f) == 0:
        return 0, np.zeros(0, np.int64)
    root = face_labels(f, int(f.max()) + 1)  # a representative face per face
    # each component numbered by the rank of its representative (np.unique's numbering, no sort)
    is_root = np.zeros(len(f), dtype=bool)
    is_root[root] = True
    rank = np.cumsum(is_root) - 1
    return int(rank[-1] + 1), rank[root]


def drop_small_bodies(mesh: TriMesh, min_volume: float) -> tuple[TriMesh, int, float]:
    """The mesh without its bodies (face-connected components) smaller than `min_volume` mm^3:
    slivers a boolean leaves where two surfaces meet exactly, crumbs a slit cuts off next to the
    object. Returns (mesh, bodies dropped, their volume mm^3)."""
    n, lab = face_components(mesh.faces)
    if n <= 1:
        return mesh, 0, 0.0
    t = mesh.vertices[mesh.faces]
    fv = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])) / 6.0
    vol = np.bincount(lab, weights=fv, minlength=n)
    small = np.abs(vol) < min_volume
    if small.all():
        return mesh, 0, 0.0
    keep = ~small[lab]
    f = mesh.faces[keep]
    used = np.zeros(len(mesh.vertices), dtype=bool)
    used[f] = True
    used = np.flatnonzero(used)
    remap = np.full(len(mesh.vertices), -1, np.int64)
    remap[used] = np.arange(len(used))
    out = TriMesh(mesh.vertices[used], remap[f])
    out._welded = getattr(mesh, "_welded", False)
    return out, int(small.sum()), float(np.abs(vol[small]).sum())


def weld(mesh: TriMesh) -> TriMesh:
    """Vertices at the same float32 position merged (what an STL reader sees)."""
    v32 = np.asarray(mesh.vertices, dtype=np.float32)
    u, first, inv = np.unique(v32.view(np.dtype((np.void, 12))).ravel(), return_index=True, return_inverse=True)
    return TriMesh(np.asarray(mesh.vertices, dtype=np.float64)[first], inv.ravel()[mesh.faces])


def unpinch(mesh: TriMesh, step: float = 1e-4) -> TriMesh:
    """Distinct vertices that a float32 STL would store at one position (a boolean can leave two
    sheets of the surface closer than float32 keeps apart): all but one of each group moved
    `step` mm inward along their normal (or along a fixed direction where the normal vanishes)."""
    v32 = np.asarray(mesh.vertices, dtype=np.float32)
    _, inv, cnt = np.unique(v32.view(np.dtype((np.void, 12))).ravel(), return_inverse=True, return_counts=True)
    inv = inv.ravel()
    shared = np.nonzero(cnt[inv] > 1)[0]
    if len(shared) == 0:
        return mesh
    shared = shared[np.argsort(inv[shared], kind="stable")]
    first = np.ones(len(shared), dtype=bool)
    first[1:] = inv[shared][1:] != inv[shared][:-1]
    move = shared[~first]
    t = mesh.vertices[mesh.faces]
    fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    vn = np.zeros_like(mesh.vertices)
    for c in range(3):
        np.add.at(vn, mesh.faces[:, c], fn)
    ln = np.linalg.norm(vn, axis=1, keepdims=True)
    vn = np.where(ln > 1e-12, vn / np.maximum(ln, 1e-300), np.array([0.577, 0.577, 0.577]))
    # within a group the k-th moved vertex moves k steps, so that no two land on one position
    k = np.arange(len(shared)) - np.maximum.accumulate(np.where(first, np.arange(len(shared)), 0))
    v = mesh.vertices.copy()
    v[move] -= (step * k[~first])[:, None] * vn[move]
    return TriMesh(v, mesh.faces)


def slicer_mesh(m: Manifold) -> TriMesh:
    """A manifold as the mesh a slicer would read from its STL (vertices joined where their
    float32 positions are equal), made sound for it: vertices that float32 would merge moved
    apart first (unpinch), then, where joining makes two parts of the surface touch at a vertex,
    the vertex split again per fan (split_pinches); last, the short edges of its sliver triangles
    collapsed (slivers.py), whose normals float32 cannot hold."""
    sm = split_pinches(weld(unpinch(from_manifold(m))))
    v, f, _, _ = collapse_slivers(sm.vertices, sm.faces)
    out = TriMesh(v, f)
    out._welded = True  # positions are distinct in float32: counts() need not weld again
    return out


def split_pinches(mesh: TriMesh, step: float = 1e-4) -> TriMesh:
    """A vertex whose faces form more than one fan (two parts of the surface touching at a point)
    split into one vertex per fan, each moved `step` mm inward along its fan's normal, so that a
    slicer, which joins vertices by position, sees a manifold surface."""

    f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    if len(f) == 0:
        return mesh
    n = len(mesh.vertices)
    *_, fan_root = mesh_topology(f, n)
    corners_v = f.ravel()
    n_fans = len(np.unique(fan_root))
    if n_fans == int(np.count_nonzero(np.bincount(corners_v, minlength=n))):
        return mesh
    # one (vertex, fan) pair per fan, sorted by vertex: a vertex's first fan keeps it, every
    # other fan gets a new vertex (at once for all fans: a loop per vertex grew as pinches x mesh)
    pairs, pair_of = np.unique(np.stack([corners_v, fan_root], axis=1), axis=0, return_inverse=True)
    pair_of = pair_of.ravel()
    first = np.ones(len(pairs), dtype=bool)
    first[1:] = pairs[1:, 0] != pairs[:-1, 0]
    extra = np.flatnonzero(~first)
    new_index = np.full(len(pairs), -1, np.int64)
    new_index[extra] = n + np.arange(len(extra))
    t = mesh.vertices[f]
    fn = np.repeat(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), 3, axis=0)  # per corner
    normal = np.stack([np.bincount(pair_of, weights=fn[:, c], minlength=len(pairs)) for c in range(3)], axis=1)[extra]
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    moved = new_index[pair_of] >= 0
    faces = corners_v.copy()
    faces[moved] = new_index[pair_of[moved]]
    v = [mesh.vertices, mesh.vertices[pairs[extra, 0]] - step * normal]
    return TriMesh(np.concatenate(v), faces.reshape(-1, 3))
