"""Sliver triangles of a closed oriented mesh: their quality, the faces round each vertex, and one
pass of short-edge collapses or of longest-edge flips over them (parts/slivers.py says when a
collapse or a flip is made). The passes edit the faces in place and visit the slivers in the
order given, so the result is that of the plain loop (tests/naive.py `collapse_slivers`)."""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA


@njit(**NUMBA)
def face_quality(vr: np.ndarray, f: np.ndarray) -> np.ndarray:
    """2 area / longest edge^2 of each triangle of `f` on the vertices `vr` (float64 holding the
    float32-rounded positions); 0 for a degenerate one."""
    q = np.empty(f.shape[0])
    for i in range(f.shape[0]):
        q[i] = _quality(vr, f[i, 0], f[i, 1], f[i, 2])
    return q


@njit(**NUMBA)
def vertex_faces(f: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """(faces, start): the faces with a corner at vertex x are faces[start[x]:start[x + 1]], in
    increasing order (a face once per corner there)."""
    start = np.zeros(n_vertices + 1, dtype=np.int64)
    for i in range(f.shape[0]):
        for k in range(3):
            start[f[i, k] + 1] += 1
    for x in range(n_vertices):
        start[x + 1] += start[x]
    fill = start[:-1].copy()
    faces = np.empty(3 * f.shape[0], dtype=np.int64)
    for i in range(f.shape[0]):
        for k in range(3):
            x = f[i, k]
            faces[fill[x]] = i
            fill[x] += 1
    return faces, start


@njit(**NUMBA)
def collapse_pass(
    v: np.ndarray, f: np.ndarray, bad: np.ndarray, adj: np.ndarray, start: np.ndarray, max_edge: float
) -> int:
    """One pass of collapses over the slivers `bad` (their shortest edge, when shorter than
    `max_edge`, the link condition holds and no triangle turns over); a collapse marks its two
    triangles dead (all corners one vertex) in `f`; a triangle next to one changed this pass waits
    for the next pass. `adj`, `start`: vertex_faces(f) before the pass. Returns the collapses made."""
    touched = np.zeros(v.shape[0], dtype=np.bool_)
    made = 0
    for b in bad:
        if touched[f[b, 0]] or touched[f[b, 1]] or touched[f[b, 2]] or f[b, 0] == f[b, 1]:
            continue
        j = 0
        best = np.inf
        for k in range(3):
            e = _dist(v, f[b, k], f[b, (k + 1) % 3])
            if e < best:
                best = e
                j = k
        if best >= max_edge:
            continue
        u = f[b, j]
        w = f[b, (j + 1) % 3]
        fu = _around(f, adj, start, u)
        fw = _around(f, adj, start, w)
        shared = _common(fu, fw)
        if shared.shape[0] != 2 or not _link_ok(f, fu, fw, shared, u, w):
            continue
        ok = True
        for g in fu:
            if g == shared[0] or g == shared[1]:
                continue
            a0 = w if f[g, 0] == u else f[g, 0]
            a1 = w if f[g, 1] == u else f[g, 1]
            a2 = w if f[g, 2] == u else f[g, 2]
            if _dot(_normal(v, f[g, 0], f[g, 1], f[g, 2]), _normal(v, a0, a1, a2)) <= 0.0:
                ok = False
                break
        if not ok:
            continue
        for g in fu:
            for k in range(3):
                if f[g, k] == u:
                    f[g, k] = w
        for g in shared:
            f[g, 0] = w
            f[g, 1] = w
            f[g, 2] = w
        for g in fu:
            for k in range(3):
                touched[f[g, k]] = True
        for g in fw:
            for k in range(3):
                touched[f[g, k]] = True
        touched[u] = True
        touched[w] = True
        made += 1
    return made


@njit(**NUMBA)
def flip_pass(
    v: np.ndarray,
    vr: np.ndarray,
    f: np.ndarray,
    bad: np.ndarray,
    adj: np.ndarray,
    start: np.ndarray,
    max_move: float,
) -> int:
    """One pass of flips of the slivers' longest edges (where both new triangles beat the worse
    old one, the new edge is not an edge yet, no normal turns over against the old pair's and the
    surface moves less than `max_move`), in `f` in place; a triangle next to one flipped this pass
    waits for the next pass. `vr`: the float32-rounded vertices the qualities are measured on;
    `adj`, `start`: vertex_faces(f) before the pass. Returns the flips made."""
    done = np.zeros(f.shape[0], dtype=np.bool_)
    made = 0
    for b in bad:
        if done[b]:
            continue
        j = 0
        best = -1.0
        for k in range(3):
            e = _dist(v, f[b, k], f[b, (k + 1) % 3])
            if e > best:
                best = e
                j = k
        a, c, p = f[b, j], f[b, (j + 1) % 3], f[b, (j + 2) % 3]  # longest edge a -> c, apex p
        g = -1
        n_other = 0
        for i in range(start[a], start[a + 1]):
            h = adj[i]
            if h != b and not done[h] and (f[h, 0] == c or f[h, 1] == c or f[h, 2] == c):
                g = h
                n_other += 1
        if n_other != 1:
            continue
        d = -1
        for k in range(3):
            if f[g, k] != a and f[g, k] != c:
                d = f[g, k]
                break
        if d == p or _has_vertex(f, adj, start, p, d):
            continue  # the new edge p - d is an edge already
        q_old = min(_quality(vr, f[b, 0], f[b, 1], f[b, 2]), _quality(vr, f[g, 0], f[g, 1], f[g, 2]))
        if min(_quality(vr, a, d, p), _quality(vr, d, c, p)) <= q_old:
            continue
        n1 = _normal(v, f[b, 0], f[b, 1], f[b, 2])
        n2 = _normal(v, f[g, 0], f[g, 1], f[g, 2])
        n_old = (n1[0] + n2[0], n1[1] + n2[1], n1[2] + n2[2])
        if _dot(_normal(v, a, d, p), n_old) <= 0.0 or _dot(_normal(v, d, c, p), n_old) <= 0.0:
            continue
        area = min(_area(v, a, d, p), _area(v, d, c, p))
        if 3.0 * _volume(v, a, c, p, d) / max(area, 1e-300) >= max_move:
            continue
        f[b, 0], f[b, 1], f[b, 2] = a, d, p
        f[g, 0], f[g, 1], f[g, 2] = d, c, p
        done[b] = True
        done[g] = True
        for x in (a, c, p, d):  # their triangles' corners changed: wait for the next pass
            for i in range(start[x], start[x + 1]):
                done[adj[i]] = True
        made += 1
    return made


@njit(**NUMBA)
def _around(f, adj, start, x):
    """The faces of adj at x that still have a corner at x (increasing, each once)."""
    out = np.empty(start[x + 1] - start[x], dtype=np.int64)
    n = 0
    for i in range(start[x], start[x + 1]):
        g = adj[i]
        if (f[g, 0] == x or f[g, 1] == x or f[g, 2] == x) and (n == 0 or out[n - 1] != g):
            out[n] = g
            n += 1
    return out[:n]


@njit(**NUMBA)
def _common(a, b):
    out = np.empty(min(a.shape[0], b.shape[0]), dtype=np.int64)
    n = 0
    for x in a:
        for y in b:
            if x == y:
                out[n] = x
                n += 1
                break
    return out[:n]


@njit(**NUMBA)
def _link_ok(f, fu, fw, shared, u, w):
    """The link condition of edge u - w: the two triangles on it have two apexes, and they are
    exactly the vertices (other than u and w) that u and w both neighbour."""
    ap = np.empty(6, dtype=np.int64)
    na = 0
    for g in shared:
        for k in range(3):
            x = f[g, k]
            if x != u and x != w and not _in(ap[:na], x):
                ap[na] = x
                na += 1
    if na != 2:
        return False
    nu = np.empty(3 * fu.shape[0], dtype=np.int64)
    n = 0
    for g in fu:
        for k in range(3):
            if f[g, k] != u:
                nu[n] = f[g, k]
                n += 1
    nu = nu[:n]
    for g in fw:
        for k in range(3):
            x = f[g, k]
            if x != w and _in(nu, x) and not _in(ap[:na], x):
                return False
    return True


@njit(**NUMBA)
def _in(a, x):
    return np.any(a == x)


@njit(**NUMBA)
def _has_vertex(f, adj, start, p, d):
    """Whether a face of adj at p has a corner at d."""
    for i in range(start[p], start[p + 1]):
        g = adj[i]
        if f[g, 0] == d or f[g, 1] == d or f[g, 2] == d:
            return True
    return False


@njit(**NUMBA)
def _dist(v, i, j):
    return np.sqrt((v[j, 0] - v[i, 0]) ** 2 + (v[j, 1] - v[i, 1]) ** 2 + (v[j, 2] - v[i, 2]) ** 2)


@njit(**NUMBA)
def _cross3(v, i, j, k):
    """(v[j] - v[i]) x (v[k] - v[i]) as three scalars (no array made)."""
    ax, ay, az = v[j, 0] - v[i, 0], v[j, 1] - v[i, 1], v[j, 2] - v[i, 2]
    bx, by, bz = v[k, 0] - v[i, 0], v[k, 1] - v[i, 1], v[k, 2] - v[i, 2]
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(**NUMBA)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(**NUMBA)
def _area(v, i, j, k):
    x, y, z = _cross3(v, i, j, k)
    return 0.5 * np.sqrt(x * x + y * y + z * z)


@njit(**NUMBA)
def _normal(v, i, j, k):
    x, y, z = _cross3(v, i, j, k)
    n = max(np.sqrt(x * x + y * y + z * z), 1e-300)
    return x / n, y / n, z / n


@njit(**NUMBA)
def _volume(v, a, c, p, d):
    """|det(c - a, p - a, d - a)| / 6: the tetrahedron of the four corners."""
    x, y, z = _cross3(v, a, p, d)
    return abs((v[c, 0] - v[a, 0]) * x + (v[c, 1] - v[a, 1]) * y + (v[c, 2] - v[a, 2]) * z) / 6.0


@njit(**NUMBA)
def _quality(vr, i, j, k):
    x, y, z = _cross3(vr, i, j, k)
    e = max(_dist(vr, i, j), _dist(vr, j, k), _dist(vr, k, i))
    return np.sqrt(x * x + y * y + z * z) / max(e * e, 1e-300)
