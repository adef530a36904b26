"""Sliver triangles collapsed before a part is written.

A binary STL stores float32 vertices and a normal per facet; a reader (admesh, a slicer)
recomputes the normal from the stored vertices in float32 arithmetic. For a triangle whose
height is a tiny fraction of its longest edge (a needle: two vertices a few micrometres apart,
left where manifold3d's booleans cut near an existing vertex or where slicer_mesh moves a
vertex a tenth of a micrometre apart), the float32 cross product loses its direction to
rounding: admesh "fixed" 179-262 normals per STL of the default design, every one such a
triangle or one of the micrometre triangles next to them.

Each triangle whose quality q = 2 area / (longest edge)^2 (about the sine of its smallest
angle), measured on its float32 vertices, is below SLIVER_QUALITY has its shortest edge
collapsed when that edge is shorter than SLIVER_EDGE mm (so the surface moves by at most that):
its two ends become one vertex, the two triangles on the edge go. A collapse is made only
where it keeps the surface a closed 2-manifold of the same topology (the link condition: the
ends' common neighbours are exactly the two triangles' apexes) and turns no triangle over.
A sliver left (its short edge too long to collapse, or a cap: a vertex next to the middle of
its longest edge) has its longest edge flipped, where the two triangles across it become
better ones, the new edge is not one of the mesh's already, and the surface moves by less
than SLIVER_EDGE (the height of the tetrahedron of the four corners over the new triangles).
"""

from __future__ import annotations

import numpy as np

#: Triangles below this quality (2 area / longest edge^2) are slivers: their float32 normal is
#: unreliable below about 1e-4 (float32's 6e-8 relative rounding over the cancellation).
SLIVER_QUALITY = 1e-3
#: A sliver's shortest edge is collapsed when it is shorter than this (mm).
SLIVER_EDGE = 0.02


def quality(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """2 area / longest edge^2 of each triangle, on its float32-rounded vertices (0 for a
    degenerate one)."""
    t = np.asarray(vertices, dtype=np.float32).astype(np.float64)[faces]
    e = np.linalg.norm(t[:, [1, 2, 0]] - t, axis=2)
    a2 = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    return a2 / np.maximum(e.max(axis=1) ** 2, 1e-300)


def collapse_slivers(
    vertices: np.ndarray, faces: np.ndarray, passes: int = 4
) -> tuple[np.ndarray, np.ndarray, int, int]:
    """(vertices, faces, collapses made, slivers left) of a closed oriented mesh with its
    slivers' short edges collapsed (the module's docstring); unused vertices dropped."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.array(faces, dtype=np.int64)
    made = 0
    for _ in range(passes):
        bad = np.flatnonzero(quality(v, f) < SLIVER_QUALITY)
        if len(bad) == 0:
            break
        n = _collapse_pass(v, f, bad)
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
        bad = np.flatnonzero(quality(v, f) < SLIVER_QUALITY)
        n += _flip_pass(v, f, bad)
        made += n
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
        if n == 0:
            break
    left = int(np.count_nonzero(quality(v, f) < SLIVER_QUALITY))
    used = np.unique(f)
    remap = np.full(len(v), -1, np.int64)
    remap[used] = np.arange(len(used))
    return v[used], remap[f], made, left


def _collapse_pass(v: np.ndarray, f: np.ndarray, bad: np.ndarray) -> int:
    """One pass over the slivers `bad`: each collapse marks its two triangles dead (all three
    corners one vertex) in `f`, in place; a triangle next to one collapsed this pass waits for
    the next pass. Returns the collapses made."""
    order = np.argsort(f.ravel(), kind="stable")
    start = np.searchsorted(f.ravel()[order], np.arange(len(v) + 1))
    touched = np.zeros(len(v), dtype=bool)
    made = 0

    def around(x):  # the live triangles at vertex x
        fs = order[start[x] : start[x + 1]] // 3
        return fs[(f[fs] == x).any(axis=1)]

    for b in bad:
        if touched[f[b]].any() or f[b, 0] == f[b, 1]:
            continue
        t = v[f[b]]
        e = np.linalg.norm(t[[1, 2, 0]] - t, axis=1)
        j = int(np.argmin(e))
        if e[j] >= SLIVER_EDGE:
            continue
        u, w = int(f[b, j]), int(f[b, (j + 1) % 3])
        fu, fw = around(u), around(w)
        shared = np.intersect1d(fu, fw)
        if len(shared) != 2:
            continue
        apexes = set(f[shared].ravel().tolist()) - {u, w}
        common = (set(f[fu].ravel().tolist()) - {u}) & (set(f[fw].ravel().tolist()) - {w})
        if len(apexes) != 2 or common != apexes:
            continue
        moved = np.setdiff1d(fu, shared)
        before = _normals(v, f[moved])
        after_f = np.where(f[moved] == u, w, f[moved])
        after = _normals(v, after_f)
        if np.any(np.einsum("ij,ij->i", before, after) <= 0.0):
            continue
        f[moved] = after_f
        f[shared] = w
        touched[np.unique(f[np.concatenate([fu, fw])])] = True
        touched[[u, w]] = True
        made += 1
    return made


def _flip_pass(v: np.ndarray, f: np.ndarray, bad: np.ndarray) -> int:
    """One pass of edge flips over the slivers `bad` (the module's docstring), in `f` in place;
    a triangle next to one flipped this pass waits for the next pass. Returns the flips made."""
    order = np.argsort(f.ravel(), kind="stable")
    start = np.searchsorted(f.ravel()[order], np.arange(len(v) + 1))
    done = np.zeros(len(f), dtype=bool)
    made = 0
    for b in bad:
        if done[b]:
            continue
        t = v[f[b]]
        j = int(np.argmax(np.linalg.norm(t[[1, 2, 0]] - t, axis=1)))
        a, c, p = (int(x) for x in f[b, [j, (j + 1) % 3, (j + 2) % 3]])  # longest edge a -> c, apex p
        fa = order[start[a] : start[a + 1]] // 3
        other = [int(g) for g in fa if g != b and c in f[g] and not done[g]]
        if len(other) != 1:
            continue
        g = other[0]
        d = int(next(x for x in f[g] if x != a and x != c))  # the neighbour c -> a, apex d
        fp = order[start[p] : start[p + 1]] // 3
        if d == p or (f[fp] == d).any():
            continue  # the new edge p - d is an edge already
        new = np.array([[a, d, p], [d, c, p]], dtype=np.int64)
        q_old = min(quality(v, f[[b, g]]))
        q_new = quality(v, new)
        if q_new.min() <= q_old:
            continue
        n_old = _normals(v, f[[b, g]]).sum(axis=0)
        if np.any(_normals(v, new) @ n_old <= 0.0):
            continue
        vol = abs(np.linalg.det(np.stack([v[c] - v[a], v[p] - v[a], v[d] - v[a]]))) / 6.0
        area = 0.5 * np.linalg.norm(np.cross(v[new[:, 1]] - v[new[:, 0]], v[new[:, 2]] - v[new[:, 0]]), axis=1)
        if 3.0 * vol / max(area.min(), 1e-300) >= SLIVER_EDGE:
            continue
        f[b], f[g] = new
        done[[b, g]] = True
        for x in (a, c, p, d):  # their triangles' corners changed: wait for the next pass
            done[order[start[x] : start[x + 1]] // 3] = True
        made += 1
    return made


def _normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    t = v[f]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
