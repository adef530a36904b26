"""Slow, obviously-correct reference implementations for testing the kernels."""

import numpy as np


def generalized_winding_number(points, triangles):
    """Exact generalized winding number of each point (Van Oosterom-Strackee solid angles).

    points : (n, 3); triangles : (m, 3, 3). Returns (n,) float.
    """
    out = np.empty(len(points))
    for i, x in enumerate(points):
        a = triangles[:, 0] - x
        b = triangles[:, 1] - x
        c = triangles[:, 2] - x
        la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
        det = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la
               + np.einsum("ij,ij->i", c, a) * lb)
        out[i] = 2 * np.arctan2(det, den).sum() / (4 * np.pi)
    return out


def axis_winding(points, triangles, axis):
    """Signed crossing count of the ray from -inf along `axis` up to each point (brute force)."""
    u, v = (axis + 1) % 3, (axis + 2) % 3
    out = np.zeros(len(points), dtype=int)
    for t in triangles:
        a, b, c = t
        area2 = (b[u] - a[u]) * (c[v] - a[v]) - (b[v] - a[v]) * (c[u] - a[u])
        if area2 == 0:
            continue
        for i, p in enumerate(points):
            w0 = (b[u] - a[u]) * (p[v] - a[v]) - (b[v] - a[v]) * (p[u] - a[u])
            w1 = (c[u] - b[u]) * (p[v] - b[v]) - (c[v] - b[v]) * (p[u] - b[u])
            w2 = (a[u] - c[u]) * (p[v] - c[v]) - (a[v] - c[v]) * (p[u] - c[u])
            inside = (w0 > 0 and w1 > 0 and w2 > 0) if area2 > 0 else (w0 < 0 and w1 < 0 and w2 < 0)
            if not inside:
                continue
            depth = (w1 * a[axis] + w2 * b[axis] + w0 * c[axis]) / area2
            if depth <= p[axis]:
                out[i] += -1 if area2 > 0 else 1
    return out
