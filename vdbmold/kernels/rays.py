"""Rays against a triangle mesh: a bounding volume hierarchy and the first hit along segments.

The wall-thickness check casts a few thousand segments into each part; one manifold3d ray cast
per segment from Python (it holds the GIL) and a fresh Manifold per part to cast them on took
8 s of the knot's parts at 0.5 mm. Here the triangles go into a BVH (split at the middle of the
longest extent of their centroids, at most LEAF triangles a leaf) and the segments are traced in
parallel, each against the boxes its segment crosses, with the Moller-Trumbore test on both faces
of a triangle.
"""

import numpy as np
from numba import njit, prange

from vdbmold.config import NUMBA, NUMBA_PARALLEL

LEAF = 4


@njit(**NUMBA)
def build_bvh(tri: np.ndarray) -> tuple:
    """A BVH of triangles tri (F, 3, 3) float64.

    Returns (lo (n, 3), hi (n, 3): node boxes; child (n,) int64: the first of a node's two
    children (the second follows it), -1 at a leaf; start (n,), count (n,): a leaf's range in
    `order`; order (F,) int64: triangle indices; depth: the tree's depth)."""
    F = tri.shape[0]
    blo = np.empty((F, 3))
    bhi = np.empty((F, 3))
    cen = np.empty((F, 3))
    for f in range(F):
        for a in range(3):
            x0, x1, x2 = tri[f, 0, a], tri[f, 1, a], tri[f, 2, a]
            blo[f, a] = min(x0, x1, x2)
            bhi[f, a] = max(x0, x1, x2)
            cen[f, a] = (x0 + x1 + x2) / 3.0
    order = np.arange(F)
    cap = max(2 * F, 1)
    lo = np.empty((cap, 3))
    hi = np.empty((cap, 3))
    child = np.full(cap, -1, dtype=np.int64)
    start = np.zeros(cap, dtype=np.int64)
    count = np.zeros(cap, dtype=np.int64)
    # work stack of (node, s, e, level)
    st = np.empty((cap, 4), dtype=np.int64)
    st[0, 0], st[0, 1], st[0, 2], st[0, 3] = 0, 0, F, 1
    sp = 1
    nn = 1
    depth = 1
    while sp > 0:
        sp -= 1
        node, s, e, level = st[sp, 0], st[sp, 1], st[sp, 2], st[sp, 3]
        depth = max(depth, level)
        clo = np.full(3, np.inf)
        chi = np.full(3, -np.inf)
        for a in range(3):
            lo[node, a] = np.inf
            hi[node, a] = -np.inf
        for i in range(s, e):
            f = order[i]
            for a in range(3):
                lo[node, a] = min(lo[node, a], blo[f, a])
                hi[node, a] = max(hi[node, a], bhi[f, a])
                clo[a] = min(clo[a], cen[f, a])
                chi[a] = max(chi[a], cen[f, a])
        ax = 0
        for a in range(1, 3):
            if chi[a] - clo[a] > chi[ax] - clo[ax]:
                ax = a
        mid = 0.5 * (clo[ax] + chi[ax])
        if e - s <= LEAF or not (clo[ax] < mid):  # small, or every centroid at one point
            start[node] = s
            count[node] = e - s
            continue
        # partition order[s:e]: centroids below mid first (at least one each side: min < mid <= max)
        i, j = s, e - 1
        while i <= j:
            if cen[order[i], ax] < mid:
                i += 1
            else:
                order[i], order[j] = order[j], order[i]
                j -= 1
        left = nn
        nn += 2
        child[node] = left
        st[sp, 0], st[sp, 1], st[sp, 2], st[sp, 3] = left, s, i, level + 1
        st[sp + 1, 0], st[sp + 1, 1], st[sp + 1, 2], st[sp + 1, 3] = left + 1, i, e, level + 1
        sp += 2
    return lo[:nn].copy(), hi[:nn].copy(), child[:nn].copy(), start[:nn].copy(), count[:nn].copy(), order, depth


@njit(**NUMBA)
def _box_entry(lo, hi, node, o, d, tmax):
    """The segment o + t d (0 <= t <= tmax) meets the node's box: its entry t, or inf."""
    t0 = 0.0
    t1 = tmax
    for a in range(3):
        if d[a] == 0.0:
            if o[a] < lo[node, a] or o[a] > hi[node, a]:
                return np.inf
            continue
        ta = (lo[node, a] - o[a]) / d[a]
        tb = (hi[node, a] - o[a]) / d[a]
        if ta > tb:
            ta, tb = tb, ta
        t0 = max(t0, ta)
        t1 = min(t1, tb)
        if t0 > t1:
            return np.inf
    return t0


@njit(**NUMBA)
def _triangle_t(tri, f, o, d):
    """Moller-Trumbore: the t of o + t d on triangle f (either face), or inf."""
    e1x = tri[f, 1, 0] - tri[f, 0, 0]
    e1y = tri[f, 1, 1] - tri[f, 0, 1]
    e1z = tri[f, 1, 2] - tri[f, 0, 2]
    e2x = tri[f, 2, 0] - tri[f, 0, 0]
    e2y = tri[f, 2, 1] - tri[f, 0, 1]
    e2z = tri[f, 2, 2] - tri[f, 0, 2]
    px = d[1] * e2z - d[2] * e2y
    py = d[2] * e2x - d[0] * e2z
    pz = d[0] * e2y - d[1] * e2x
    det = e1x * px + e1y * py + e1z * pz
    if det == 0.0:
        return np.inf
    inv = 1.0 / det
    sx = o[0] - tri[f, 0, 0]
    sy = o[1] - tri[f, 0, 1]
    sz = o[2] - tri[f, 0, 2]
    u = (sx * px + sy * py + sz * pz) * inv
    if u < 0.0 or u > 1.0:
        return np.inf
    qx = sy * e1z - sz * e1y
    qy = sz * e1x - sx * e1z
    qz = sx * e1y - sy * e1x
    v = (d[0] * qx + d[1] * qy + d[2] * qz) * inv
    if v < 0.0 or u + v > 1.0:
        return np.inf
    return (e2x * qx + e2y * qy + e2z * qz) * inv


@njit(**NUMBA_PARALLEL)
def first_hits(
    tri: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    child: np.ndarray,
    start: np.ndarray,
    count: np.ndarray,
    order: np.ndarray,
    depth: int,
    origins: np.ndarray,
    vectors: np.ndarray,
    tmin: float,
) -> np.ndarray:
    """For each segment origins[r] + t vectors[r], 0 <= t <= 1: the smallest t > tmin where it
    meets a triangle, or inf. (r,) float64."""
    R = origins.shape[0]
    out = np.full(R, np.inf)
    for r in prange(R):
        o = origins[r]
        d = vectors[r]
        stack = np.empty(depth + 1, dtype=np.int64)
        best = np.inf
        stack[0] = 0
        sp = 1
        while sp > 0:
            sp -= 1
            node = stack[sp]
            if _box_entry(lo, hi, node, o, d, min(best, 1.0)) == np.inf:
                continue
            c = child[node]
            if c < 0:
                for i in range(start[node], start[node] + count[node]):
                    t = _triangle_t(tri, order[i], o, d)
                    if tmin < t <= 1.0 and t < best:
                        best = t
            else:
                stack[sp] = c
                stack[sp + 1] = c + 1
                sp += 2
        out[r] = best
    return out
