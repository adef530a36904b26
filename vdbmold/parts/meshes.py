"""Closed triangle meshes for the parts: conversion to and from manifold3d, surfaces of fields,
and the counts a slicer would check (closed, manifold, oriented, bodies, Euler characteristic).

A part is a `TriMesh` (vertices (n, 3) float64 mm, faces (m, 3) int64, outward-oriented).
manifold3d (https://github.com/elalish/manifold) holds the exact booleans; it accepts only
oriented 2-manifolds and reports why it refused anything else (`Manifold.status()`), which is
how the exact path decides it cannot be used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import config
from ..errors import StageError
from ..grid import Grid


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
    try:
        import manifold3d
    except ImportError as exc:  # a declared dependency; say how to get it back
        from ..errors import EnvironmentProblem

        raise EnvironmentProblem(f"manifold3d is not importable ({exc}); run: pip install manifold3d") from None
    return manifold3d


def to_manifold(mesh: TriMesh):
    """A manifold3d.Manifold of a mesh; raises `NotManifold` (with the library's reason) when the
    mesh is not an oriented closed 2-manifold."""
    mf = _manifold3d()
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(mesh.faces, dtype=np.uint64)
    if len(f) == 0:
        raise NotManifold("the mesh has no triangles")
    m = mf.Manifold(mf.Mesh64(v, f))
    status = m.status()
    if status != mf.Error.NoError or m.is_empty():
        raise NotManifold(f"manifold3d refuses it: {str(status).split('.')[-1]}")
    return m


def from_manifold(m) -> TriMesh:
    mesh = m.to_mesh64()
    v = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    f = np.asarray(mesh.tri_verts, dtype=np.int64).reshape(-1, 3)
    return TriMesh(v.copy(), f.copy())


class NotManifold(StageError):
    """A mesh or boolean result that manifold3d cannot take as a closed oriented 2-manifold."""


def field_surface(field: np.ndarray, grid: Grid, level: float = 0.0, method: str = "dual",
                  adaptivity: float | None = None) -> TriMesh:
    """The closed surface {field = level} of a signed field (negative inside) on `grid`,
    outward-oriented. The field is padded by one voxel of 'outside' so that the surface closes at
    the grid's border.

    method "mc": marching cubes (Lewiner et al. 2003, scikit-image), whose surface has the
    topology of the trilinear interpolant: where the sign pattern at the voxel centres is
    ambiguous (a face whose diagonals have the same sign), the interpolant decides, the same way
    for a field and its negation, so the two sides of a surface are cut consistently. Used where
    the topology matters (the silicone pieces).
    method "dual": OpenVDB's volume-to-mesh (a dual method, watertight, several times faster;
    `adaptivity` > 0 merges voxels where the surface is flat, config.MESH_ADAPTIVITY by default);
    its ambiguous cells may join differently, so it serves surfaces whose topology is not subtle
    (flange, plates)."""
    f = np.asarray(field, dtype=np.float32) - np.float32(level)
    if not np.any(f < 0):
        return TriMesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    h = grid.voxel_size
    outside = float(max(np.abs(f).max(), h)) + h
    if method == "mc":
        from skimage import measure

        tiny = np.float32(1e-4 * h)
        f = np.where(np.abs(f) < tiny, tiny, f)  # a surface through a voxel centre makes degenerate faces
        f = np.pad(f, 1, constant_values=outside)
        v, faces, _, _ = measure.marching_cubes(f, 0.0, spacing=(h, h, h), allow_degenerate=False)
        v = v.astype(np.float64) - h + np.asarray(grid.origin)
    elif method == "dual":
        from .. import vdb

        f = np.pad(f, 1, constant_values=outside)
        padded = Grid(h, tuple(float(o) - h for o in grid.origin), tuple(int(n) + 2 for n in grid.shape))
        v, faces = vdb.level_set_to_mesh(f, padded, 0.0, config.MESH_ADAPTIVITY if adaptivity is None else adaptivity)
    else:
        raise ValueError(f"unknown meshing method {method!r}")
    m = TriMesh(np.asarray(v, dtype=np.float64), np.asarray(faces, dtype=np.int64))
    if m.volume() < 0:
        m = TriMesh(m.vertices, m.faces[:, ::-1].copy())
    return m


def field_manifold(field: np.ndarray, grid: Grid, level: float = 0.0, method: str = "dual"):
    """`field_surface` as a manifold3d.Manifold (empty Manifold for an empty field); marching-cubes
    surfaces are simplified within MC_SIMPLIFY voxels (their flat parts have a face per voxel)."""
    mf = _manifold3d()
    s = field_surface(field, grid, level, method)
    if len(s.faces) == 0:
        return mf.Manifold()
    m = to_manifold(s)
    if method == "mc":
        m = m.simplify(config.MC_SIMPLIFY * grid.voxel_size)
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
        return {"closed": self.closed, "manifold": self.manifold, "oriented": self.oriented,
                "bodies": self.bodies, "euler": self.euler, "volume_cm3": round(self.volume / 1000.0, 4),
                "area_cm2": round(self.area / 100.0, 3)}


def counts(mesh: TriMesh) -> MeshCounts:
    """Closedness, manifoldness, orientation, bodies and Euler characteristic of a mesh, as a
    slicer sees it: vertices at the same (float32) position are one vertex."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    mesh = weld(mesh)
    f = np.asarray(mesh.faces, dtype=np.int64)
    nv_used = np.unique(f).size
    if len(f) == 0:
        return MeshCounts(False, False, False, 0, 0, 0.0, 0.0)
    n = int(f.max()) + 1
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    und = np.sort(directed, axis=1)
    key = und[:, 0] * n + und[:, 1]
    uk, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    closed = bool(np.all(cnt == 2))
    # orientation: each undirected edge appears once as (a, b) and once as (b, a)
    dkey = directed[:, 0] * n + directed[:, 1]
    oriented_edges = closed and np.unique(dkey).size == len(dkey)
    # vertex manifoldness: the faces around each vertex are one fan (edge-connected)
    manifold = closed and _vertex_fans_ok(f, n)
    face = np.tile(np.arange(len(f)), 3)
    order = np.argsort(inv, kind="stable")
    si = inv[order]
    same = si[1:] == si[:-1]
    a, b = face[order][:-1][same], face[order][1:][same]
    g = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(len(f), len(f)))
    bodies = int(connected_components(g, directed=False)[0])
    E = len(uk)
    vol = mesh.volume()
    return MeshCounts(closed=closed, manifold=bool(manifold), oriented=bool(oriented_edges and vol > 0),
                      bodies=bodies, euler=int(nv_used - E + len(f)), volume=vol, area=mesh.area())


def _vertex_fans_ok(f, n) -> bool:
    """Every vertex's incident faces are connected through edges at that vertex (one fan)."""
    m = len(f)
    # corner (face, vertex, prev, next): the two edges at the vertex within that face
    corners_v = f.ravel()
    nxt = f[:, [1, 2, 0]].ravel()
    prv = f[:, [2, 0, 1]].ravel()
    # link graph per vertex: nodes are neighbours; each corner links prev-next. A manifold
    # vertex's link is one cycle: #edges (corners) == #distinct neighbours and connected.
    deg = np.bincount(corners_v, minlength=n)
    nb_key = np.unique(np.concatenate([corners_v * n + nxt, corners_v * n + prv]))
    nb_count = np.bincount(nb_key // n, minlength=n)
    used = deg > 0
    if np.any(nb_count[used] != deg[used]):
        return False
    # connectivity of each link cycle: union-find over corners sharing a neighbour
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    key_next = corners_v * n + nxt
    key_prev = corners_v * n + prv
    # corner i's 'next' neighbour equals corner j's 'prev' neighbour at the same vertex
    order_p = np.argsort(key_prev, kind="stable")
    pos = np.searchsorted(key_prev[order_p], key_next)
    pos = np.clip(pos, 0, len(key_prev) - 1)
    match = key_prev[order_p][pos] == key_next
    i = np.nonzero(match)[0]
    j = order_p[pos[match]]
    g = coo_matrix((np.ones(len(i), np.int8), (i, j)), shape=(3 * m, 3 * m))
    ncomp, lab = connected_components(g, directed=False)
    comps_per_vertex = np.zeros(n, np.int64)
    first = np.unique(np.stack([corners_v, lab], axis=1), axis=0)
    np.add.at(comps_per_vertex, first[:, 0], 1)
    return bool(np.all(comps_per_vertex[used] == 1))


def concat(meshes) -> TriMesh:
    vs, fs, off = [], [], 0
    for m in meshes:
        vs.append(m.vertices)
        fs.append(m.faces + off)
        off += len(m.vertices)
    if not vs:
        return TriMesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    return TriMesh(np.concatenate(vs), np.concatenate(fs))


def face_components(faces):
    """(number, label per face) of the face-connected components (faces sharing an edge by
    vertex index)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return 0, np.zeros(0, np.int64)
    n = int(f.max()) + 1
    und = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, inv = np.unique(und[:, 0] * n + und[:, 1], return_inverse=True)
    inv = inv.ravel()
    face = np.tile(np.arange(len(f)), 3)
    order = np.argsort(inv, kind="stable")
    si = inv[order]
    same = si[1:] == si[:-1]
    a, b = face[order][:-1][same], face[order][1:][same]
    g = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(len(f), len(f)))
    ncomp, lab = connected_components(g, directed=False)
    return int(ncomp), lab


def drop_small_bodies(mesh: TriMesh, min_volume: float):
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
    used = np.unique(f)
    remap = np.full(len(mesh.vertices), -1, np.int64)
    remap[used] = np.arange(len(used))
    return TriMesh(mesh.vertices[used], remap[f]), int(small.sum()), float(np.abs(vol[small]).sum())


def weld(mesh: TriMesh) -> TriMesh:
    """Vertices at the same float32 position merged (what an STL reader sees)."""
    v32 = np.asarray(mesh.vertices, dtype=np.float32)
    u, first, inv = np.unique(v32.view(np.dtype((np.void, 12))).ravel(), return_index=True, return_inverse=True)
    return TriMesh(np.asarray(mesh.vertices, dtype=np.float64)[first], inv.ravel()[mesh.faces])
