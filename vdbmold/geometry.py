"""Small geometry helpers that several stages share: frames and directions on the sphere, the
vertex clustering that coarsens a surface (the pouring stage's, the report's 3D view), and the
closest point of a triangle (the gaps between the input's bodies, the parts' fidelity check).

Directions are unit vectors in the input's frame; nothing here depends on a grid.
"""

from __future__ import annotations

import numpy as np

from vdbmold.errors import InputError


def candidate_directions(k: int) -> np.ndarray:
    """(k, 3) unit vectors: +-x, +-y, +-z, then a Fibonacci sphere (deterministic)."""
    if k < 2:
        raise InputError(f"need at least 2 candidate directions, got {k}")
    axes = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    if k <= 6:
        return axes[:k]
    n = k - 6
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    r = np.sqrt(1 - z * z)
    fib = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    return np.concatenate([axes, fib])


def view_basis(
    direction: np.ndarray, up: tuple[float, float, float] = (0.0, 0.0, 1.0)
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right, up and forward unit vectors of a camera looking along `direction`."""
    f = np.asarray(direction, dtype=np.float64)
    f = f / np.linalg.norm(f)
    u = np.asarray(up, dtype=np.float64)
    if abs(f @ u) > 0.99:
        u = np.array([0.0, 1.0, 0.0]) if abs(f[1]) < 0.99 else np.array([1.0, 0.0, 0.0])
    r = np.cross(f, u)
    r /= np.linalg.norm(r)
    return r, np.cross(r, f), f


def orthonormal_basis(u: np.ndarray) -> np.ndarray:
    """Rows e1, e2, u: a right-handed orthonormal basis whose third axis is u."""
    u = np.asarray(u, dtype=np.float64)
    u = u / np.linalg.norm(u)
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, u)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(u, e1), u])


def cluster_vertices(vertices: np.ndarray, faces: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering on a grid of `cell` mm from the vertices' lowest corner: one vertex per
    occupied cell at the mean position of its vertices (cells numbered in the order of their
    indices), faces that collapse or repeat another dropped (the first kept, in order). Every
    cell keeps its vertex, used or not. Returns (vertices (n, 3) float64, faces (m, 3) int64)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    key = np.floor((v - v.min(axis=0)) / cell).astype(np.int64)
    # cells and faces numbered by one int64 each, in the order of their rows (np.unique over
    # rows, axis=0, sorts them as records: three times as long)
    _, cid, counts = unique_rows(key, return_inverse=True, return_counts=True)
    cid = cid.reshape(-1)
    nv = np.stack([np.bincount(cid, weights=v[:, c]) for c in range(3)], axis=1) / counts[:, None]
    nf = cid[f]
    ok = (nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 2] != nf[:, 0])
    nf = nf[ok]
    _, first = unique_rows(np.sort(nf, axis=1), return_index=True)
    return nv, nf[np.sort(first)]


def unique_rows(rows: np.ndarray, **kw: bool) -> tuple:
    """np.unique(rows, axis=0, **kw) of a (n, 3) array of non-negative ints (its extra outputs;
    the unique rows themselves are not returned in their place), from one int64 key per row
    ordered as the rows are."""
    span = rows.max(axis=0).astype(np.int64) + 1 if len(rows) else np.ones(3, np.int64)
    if float(span[0]) * float(span[1]) * float(span[2]) >= 2.0**62:
        return np.unique(rows, axis=0, **kw)
    return np.unique((rows[:, 0] * span[1] + rows[:, 1]) * span[2] + rows[:, 2], **kw)


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The closest point of each triangle (a, b, c) to each p, row by row (Ericson, Real-Time
    Collision Detection, 5.1.5: by the Voronoi region of the triangle that p projects into)."""

    def dot(u, v):
        return np.einsum("ij,ij->i", u, v)

    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp = p - b
    d3, d4 = dot(ab, bp), dot(ac, bp)
    cp = p - c
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        out = a + v[:, None] * ab + w[:, None] * ac  # inside the face
        # edges (checked before vertices, which override them)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        on_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        out = np.where(on_bc[:, None], b + np.nan_to_num(t_bc)[:, None] * (c - b), out)
        t_ac = d2 / (d2 - d6)
        on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        out = np.where(on_ac[:, None], a + np.nan_to_num(t_ac)[:, None] * ac, out)
        t_ab = d1 / (d1 - d3)
        on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        out = np.where(on_ab[:, None], a + np.nan_to_num(t_ab)[:, None] * ab, out)
    out = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, out)
    out = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, out)
    out = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, out)
    return out
