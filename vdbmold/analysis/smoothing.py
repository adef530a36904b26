"""Stage 8: constrained smoothing of the cut mesh C (the paper's two alternating steps).

(a) Feature polylines — the edges of C not shared by exactly two faces: open boundaries where C
    meets M or dH or ends in the silicone, and junctions where three or more patches meet — are
    smoothed along themselves (each vertex towards the mean of its two polyline neighbours;
    polyline ends and corners stay), then vertices classed on M or dH are projected back there.
(b) The other vertices are smoothed towards the mean of their mesh neighbours, polylines fixed;
    those classed on M or dH are projected back.
Damping 0.5, the paper's value. A vertex move that would flip a face against its original normal is
undone, so no face flips.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from vdbmold.analysis.cut_mesh import CLASS_HULL, CLASS_OBJECT, CutMesh, project
from vdbmold.errors import InputError
from vdbmold.grid import Grid


def _edges(faces):
    """Unique undirected edges (k, 2) and how many faces use each."""
    e = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    n = int(faces.max()) + 1 if len(faces) else 1
    key, count = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    return np.stack([key // n, key % n], axis=1), count


def _adjacency(n, edges):
    a = sparse.coo_matrix(
        (np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]])), shape=(n, n)
    ).tocsr()
    a.data[:] = 1.0
    return a


def _normals(v, f):
    a = v[f[:, 0]]
    u = v[f[:, 1]] - a
    w = v[f[:, 2]] - a
    return np.stack(
        [
            u[:, 1] * w[:, 2] - u[:, 2] * w[:, 1],
            u[:, 2] * w[:, 0] - u[:, 0] * w[:, 2],
            u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0],
        ],
        axis=1,
    )


def feature_vertices(
    mesh: CutMesh, edges: np.ndarray | None = None, count: np.ndarray | None = None
) -> tuple[np.ndarray, sparse.csr_matrix, np.ndarray]:
    """(is_feature (n,) bool, feature adjacency csr, feature degree (n,))."""
    n = len(mesh.vertices)
    if edges is None:
        edges, count = _edges(mesh.faces)
    fe = edges[count != 2]
    adj = _adjacency(n, fe) if len(fe) else sparse.csr_matrix((n, n))
    deg = np.asarray(adj.sum(axis=1)).ravel()
    return deg > 0, adj, deg


def smooth(
    mesh: CutMesh,
    grid: Grid,
    object_sdf: np.ndarray | None = None,
    hull_sdf: np.ndarray | None = None,
    iterations: int = 10,
    damping: float = 0.5,
) -> CutMesh:
    """A smoothed copy of C (faces, tags and classes unchanged)."""
    if not 0 < damping <= 1:
        raise InputError(f"damping must be in (0, 1], got {damping}")
    if iterations < 0:
        raise InputError(f"iterations must be >= 0, got {iterations}")
    v = np.array(mesh.vertices, dtype=np.float64)
    f = mesh.faces
    n = len(v)
    if n == 0 or iterations == 0:
        return CutMesh(v, f.copy(), mesh.tags.copy(), mesh.vertex_class.copy(), mesh.cells.copy(), mesh.face_edge)
    edges, count = _edges(f)
    is_feat, fadj, fdeg = feature_vertices(mesh, edges, count)
    adj = _adjacency(n, edges)
    deg = np.asarray(adj.sum(axis=1)).ravel()
    n0 = _normals(v, f)
    on_m = mesh.vertex_class == CLASS_OBJECT
    on_h = mesh.vertex_class == CLASS_HULL
    chain = is_feat & (fdeg == 2)  # polyline vertices that move along the polyline
    free = ~is_feat

    def reproject(p, mask):
        if object_sdf is not None and np.any(mask & on_m):
            p[mask & on_m] = project(p[mask & on_m], object_sdf, grid)
        if hull_sdf is not None and np.any(mask & on_h):
            p[mask & on_h] = project(p[mask & on_h], hull_sdf, grid)
        return p

    def step(p, movable, mean):
        q = p.copy()
        q[movable] += damping * (mean[movable] - p[movable])
        q = reproject(q, movable)
        # undo moves that flip a face against its original orientation
        for _ in range(8):
            flipped = np.einsum("ij,ij->i", _normals(q, f), n0) <= 0
            if not flipped.any():
                break
            bad = np.zeros(n, dtype=bool)
            bad[f[flipped].ravel()] = True
            bad &= movable
            if not bad.any():
                break
            q[bad] = p[bad]
        return q

    for _ in range(iterations):
        if chain.any():
            mean_f = (fadj @ v) / np.maximum(fdeg, 1)[:, None]
            v = step(v, chain, mean_f)
        if free.any():
            mean = (adj @ v) / np.maximum(deg, 1)[:, None]
            v = step(v, free, mean)
    return CutMesh(v, f.copy(), mesh.tags.copy(), mesh.vertex_class.copy(), mesh.cells.copy(), mesh.face_edge)
