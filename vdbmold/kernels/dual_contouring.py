"""Kernel of the cut-mesh extractor: dual vertices and quads from cut edges in one pass."""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA

# cells around an edge along axis a: offsets on the two other axes (u, v), in cyclic order
RING = np.array([(0, 0), (1, 0), (1, 1), (0, 1)], dtype=np.int64)


@njit(**NUMBA)
def dual_quads(
    edges_ijk: np.ndarray, edges_axis: np.ndarray, shape: np.ndarray, origin: np.ndarray, h: float, cell_id: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dual vertices (mean of cut-edge midpoints per cell) and one quad per cut edge.

    edges_ijk : (e, 3) int64 voxel of each cut edge; edges_axis : (e,) int64 its axis
    shape : (3,) int64 grid shape; cell_id : (ncells,) int32 filled with -1 (scratch, reset
    on return). Returns (vertices (n, 3) float64, quads (e, 4) int64, cells (n,) int64).
    """
    e = edges_ijk.shape[0]
    cy = shape[2] - 1
    cx = (shape[1] - 1) * cy
    quads = np.empty((e, 4), dtype=np.int64)
    order = np.empty(4 * e, dtype=np.int64)  # cell of each new vertex, in creation order
    n = 0
    for t in range(e):
        a = edges_axis[t]
        u = (a + 1) % 3
        v = (a + 2) % 3
        for r in range(4):
            c0 = edges_ijk[t, 0]
            c1 = edges_ijk[t, 1]
            c2 = edges_ijk[t, 2]
            du = RING[r, 0]
            dv = RING[r, 1]
            if u == 0:
                c0 -= du
            elif u == 1:
                c1 -= du
            else:
                c2 -= du
            if v == 0:
                c0 -= dv
            elif v == 1:
                c1 -= dv
            else:
                c2 -= dv
            c = c0 * cx + c1 * cy + c2
            vid = cell_id[c]
            if vid < 0:
                vid = n
                cell_id[c] = n
                order[n] = c
                n += 1
            quads[t, r] = vid
    verts = np.zeros((n, 3))
    count = np.zeros(n)
    for t in range(e):
        a = edges_axis[t]
        mx = origin[0] + h * (edges_ijk[t, 0] + (0.5 if a == 0 else 0.0))
        my = origin[1] + h * (edges_ijk[t, 1] + (0.5 if a == 1 else 0.0))
        mz = origin[2] + h * (edges_ijk[t, 2] + (0.5 if a == 2 else 0.0))
        for r in range(4):
            q = quads[t, r]
            verts[q, 0] += mx
            verts[q, 1] += my
            verts[q, 2] += mz
            count[q] += 1.0
    for q in range(n):
        verts[q, 0] /= count[q]
        verts[q, 1] /= count[q]
        verts[q, 2] /= count[q]
        cell_id[order[q]] = -1
    return verts, quads, order[:n].copy()


@njit(**NUMBA)
def _a2(v, i, j, k):
    ux = v[j, 0] - v[i, 0]
    uy = v[j, 1] - v[i, 1]
    uz = v[j, 2] - v[i, 2]
    wx = v[k, 0] - v[i, 0]
    wy = v[k, 1] - v[i, 1]
    wz = v[k, 2] - v[i, 2]
    cx = uy * wz - uz * wy
    cy = uz * wx - ux * wz
    cz = ux * wy - uy * wx
    return cx * cx + cy * cy + cz * cz


@njit(**NUMBA)
def split_quads(verts: np.ndarray, quads: np.ndarray, tiny: float) -> tuple[np.ndarray, np.ndarray]:
    """Two triangles per quad, along the shorter diagonal unless that one makes a degenerate
    triangle and the other does not. Returns (faces (2e, 3) int64 — the first triangles of all
    quads, then the second ones — and keep (2e,) bool, False for what is still degenerate)."""
    e = quads.shape[0]
    faces = np.empty((2 * e, 3), dtype=np.int64)
    keep = np.empty(2 * e, dtype=np.bool_)
    for t in range(e):
        q0, q1, q2, q3 = quads[t, 0], quads[t, 1], quads[t, 2], quads[t, 3]
        d02 = ((verts[q0] - verts[q2]) ** 2).sum()
        d13 = ((verts[q1] - verts[q3]) ** 2).sum()
        a = _a2(verts, q0, q1, q2)
        b = _a2(verts, q0, q2, q3)
        c = _a2(verts, q0, q1, q3)
        d = _a2(verts, q1, q2, q3)
        ok02 = a > tiny and b > tiny
        ok13 = c > tiny and d > tiny
        use02 = d02 <= d13 if ok02 == ok13 else ok02
        if use02:
            faces[t, 0], faces[t, 1], faces[t, 2] = q0, q1, q2
            faces[e + t, 0], faces[e + t, 1], faces[e + t, 2] = q0, q2, q3
            keep[t] = a > tiny
            keep[e + t] = b > tiny
        else:
            faces[t, 0], faces[t, 1], faces[t, 2] = q0, q1, q3
            faces[e + t, 0], faces[e + t, 1], faces[e + t, 2] = q1, q2, q3
            keep[t] = c > tiny
            keep[e + t] = d > tiny
    return faces, keep
