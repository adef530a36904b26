"""Slow, obviously-correct reference implementations for testing the kernels."""

import heapq

import numpy as np
from scipy import ndimage

from vdbmold.analysis.release import _complex
from vdbmold.parts.slivers import SLIVER_EDGE as _SE
from vdbmold.parts.slivers import SLIVER_QUALITY as _SQ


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
        den = (
            la * lb * lc
            + np.einsum("ij,ij->i", a, b) * lc
            + np.einsum("ij,ij->i", b, c) * la
            + np.einsum("ij,ij->i", c, a) * lb
        )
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


def splat(points, vectors, origin, h, shape):
    """Trilinear splat of vectors (n, 3) at points (n, 3) onto voxel centres, one point at a time."""
    out = np.zeros((3,) + tuple(shape))
    for p, a in zip(points, vectors):
        x = np.clip((np.asarray(p) - origin) / h, 0, np.asarray(shape) - 1.000001)
        i0 = np.floor(x).astype(int)
        fr = x - i0
        for di in (0, 1):
            for dj in (0, 1):
                for dk in (0, 1):
                    w = (fr[0] if di else 1 - fr[0]) * (fr[1] if dj else 1 - fr[1]) * (fr[2] if dk else 1 - fr[2])
                    out[:, i0[0] + di, i0[1] + dj, i0[2] + dk] += w * np.asarray(a)
    return out


def bbox_voxels(triangles, origin, h, shape):
    """Voxels whose centre lies in a triangle's bounding box grown to whole voxels."""
    out = np.zeros(tuple(shape), bool)
    for t in triangles:
        lo = np.maximum(np.floor((t.min(axis=0) - origin) / h).astype(int), 0)
        hi = np.minimum(np.ceil((t.max(axis=0) - origin) / h).astype(int), np.asarray(shape) - 1)
        out[lo[0] : hi[0] + 1, lo[1] : hi[1] + 1, lo[2] : hi[2] + 1] = True
    return out


def ambiguous_corners(s):
    """The corners of every checkerboard face and of every 2x2x2 cell with two opposite corners
    unlike the other six, cell by cell."""
    s = np.asarray(s, bool)
    mark = np.zeros(s.shape, bool)
    n = s.shape
    for i, j, k in np.ndindex(n):
        for a in range(3):  # the face normal to axis a with its lower corner here
            b, c = [x for x in range(3) if x != a]
            p = np.array([i, j, k])
            eb, ec = np.eye(3, dtype=int)[b], np.eye(3, dtype=int)[c]
            q = [p, p + eb, p + ec, p + eb + ec]
            if any(np.any(x >= n) for x in q):
                continue
            A, B, C, D = (s[tuple(x)] for x in q)
            if A == D and B == C and A != B:
                for x in q:
                    mark[tuple(x)] = True
        if i + 1 < n[0] and j + 1 < n[1] and k + 1 < n[2]:
            cell = s[i : i + 2, j : j + 2, k : k + 2]
            cnt = int(cell.sum())
            for c in np.ndindex(2, 2, 2):
                o = tuple(1 - x for x in c)
                if (cnt == 2 and cell[c] and cell[o]) or (cnt == 6 and not cell[c] and not cell[o]):
                    mark[i : i + 2, j : j + 2, k : k + 2] = True
    return mark


def doubled(F):
    """Trilinear refinement by two, one axis after another (x, then y, then z), in float32."""
    out = np.asarray(F, dtype=np.float32)
    for a in range(3):
        n = out.shape[a]
        shape = list(out.shape)
        shape[a] = 2 * n - 1
        up = np.empty(shape, dtype=np.float32)
        up[(slice(None),) * a + (slice(0, None, 2),)] = out
        lo = np.take(out, np.arange(n - 1), axis=a)
        hi = np.take(out, np.arange(1, n), axis=a)
        up[(slice(None),) * a + (slice(1, None, 2),)] = 0.5 * (lo + hi)
        out = up
    return out


def doubled_zone(zone):
    """A voxel mask on the doubled lattice: a point belongs when any voxel nearest it along
    every axis (one at an even point, the two either side at an odd one) does."""
    out = np.asarray(zone, dtype=bool)
    for a in range(3):
        n = out.shape[a]
        shape = list(out.shape)
        shape[a] = 2 * n - 1
        up = np.empty(shape, dtype=bool)
        up[(slice(None),) * a + (slice(0, None, 2),)] = out
        up[(slice(None),) * a + (slice(1, None, 2),)] = np.take(out, np.arange(n - 1), axis=a) | np.take(
            out, np.arange(1, n), axis=a
        )
        out = up
    return out


def cubical_counts(s):
    """(voxels, links, squares, cubes) of a voxel set, each cell tested on its own."""
    s = np.asarray(s, bool)
    n = s.shape
    V = E = F = C = 0
    for p in np.ndindex(n):
        for ext in np.ndindex(2, 2, 2):
            hi = [p[a] + ext[a] for a in range(3)]
            if any(hi[a] >= n[a] for a in range(3)):
                continue
            if s[p[0] : hi[0] + 1, p[1] : hi[1] + 1, p[2] : hi[2] + 1].all():
                d = sum(ext)
                if d == 0:
                    V += 1
                elif d == 1:
                    E += 1
                elif d == 2:
                    F += 1
                else:
                    C += 1
    return V, E, F, C


def membrane_candidates(side, exit_, exit_points, parting_cuts, shape, threshold):
    """Per axis, (u, v, exit of u, exit of v) of the same-side uncut edges whose exit points lie
    more than `threshold` mm apart (numpy slices)."""
    out = []
    for a in range(3):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[a], hi[a] = slice(0, -1), slice(1, None)
        s0, s1 = side[tuple(lo)], side[tuple(hi)]
        e0, e1 = exit_[tuple(lo)], exit_[tuple(hi)]
        same = (s0 > 0) & (s0 == s1) & (e0 >= 0) & (e1 >= 0) & ~parting_cuts[a]
        idx = np.nonzero(same)
        far = np.linalg.norm(exit_points[e0[idx]] - exit_points[e1[idx]], axis=1) > threshold
        ijk = tuple(x[far] for x in idx)
        nxt = list(ijk)
        nxt[a] = nxt[a] + 1
        out.append((np.ravel_multi_index(ijk, shape), np.ravel_multi_index(tuple(nxt), shape), e0[ijk], e1[ijk]))
    return out


def complex_signs(D, inside, zone, eps):
    """kernels.meshing.complex_signs one cell parity at a time, in numpy (in place; returns the
    points whose sign changed)."""
    n = np.asarray(inside.shape)
    changed = 0
    for par in np.ndindex(2, 2, 2):
        member = np.ones(tuple(n - par), dtype=bool)
        touches = np.zeros_like(member)
        for d in np.ndindex(*(p + 1 for p in par)):
            s = tuple(slice(d[a], d[a] + n[a] - par[a]) for a in range(3))
            member &= inside[s]
            touches |= zone[s]
        view = D[tuple(slice(par[a], None, 2) for a in range(3))]  # a view: written through
        old = view[touches]
        new = np.where(member[touches], np.minimum(old, -eps), np.maximum(old, eps))
        changed += int((np.sign(new) != np.sign(old)).sum())
        view[touches] = new
    return changed


def fast_marching(domain, phi, eps, h, src, src_dist):
    """kernels.shortest_paths.fast_marching in plain Python on a 3D grid: a heap of (time, voxel) with
    stale entries skipped, each trial voxel solved from its accepted 6-neighbours (the smaller of
    the two along each axis), its label and parent those of the accepted neighbour with the
    smallest time. Returns (T, label, parent) flat, as the kernel does."""
    shape = domain.shape
    n = domain.size
    T = np.full(n, np.inf)
    trial = np.full(n, np.inf)
    label = np.full(n, -1, dtype=np.int64)
    parent = np.full(n, -1, dtype=np.int64)
    done = np.zeros(n, dtype=bool)
    flat_dom = domain.ravel()
    strides = [shape[1] * shape[2], shape[2], 1]
    heap = []
    for s, (u, d) in enumerate(zip(src, src_dist)):
        if d < trial[u]:
            trial[u], label[u] = d, s
            heapq.heappush(heap, (d, u))
    while heap:
        t, u = heapq.heappop(heap)
        if done[u] or t > trial[u]:
            continue
        done[u], T[u] = True, t
        for st in strides:
            for v in (u - st, u + st):
                if not flat_dom[v] or done[v]:
                    continue
                ts, nbs = [], []
                for st2 in strides:
                    cand = [(T[w], w) for w in (v - st2, v + st2) if done[w]]
                    if cand:
                        m = min(cand, key=lambda c: c[0])
                        ts.append(m[0])
                        nbs.append(m)
                p = phi[v]  # float32, squared in float32 as the kernel does
                f = h / (float(p * p) + eps)
                ts = sorted(ts)
                new = np.inf
                for k in range(1, len(ts) + 1):  # the upwind solution with the k smallest times
                    a = ts[:k]
                    s1, s2 = sum(a), sum(x * x for x in a)
                    disc = s1 * s1 - k * (s2 - f * f)
                    if disc < 0:
                        break
                    cand = (s1 + np.sqrt(disc)) / k
                    if k < len(ts) and cand > ts[k]:
                        new = cand
                        continue
                    new = cand
                    break
                if new < trial[v]:
                    trial[v] = new
                    nb = min(nbs, key=lambda c: c[0])[1]
                    label[v], parent[v] = label[nb], nb
                    heapq.heappush(heap, (new, v))
    return T, label, parent


def first_hits(tri, origins, vectors, tmin):
    """kernels.rays.first_hits against every triangle at once (numpy, no hierarchy): the smallest
    t in (tmin, 1] of each segment o + t v on a triangle (either face), or inf."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    e1, e2 = b - a, c - a
    out = np.full(len(origins), np.inf)
    for r, (o, v) in enumerate(zip(origins, vectors)):
        p = np.cross(v, e2)
        det = np.einsum("ij,ij->i", e1, p)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = o - a
            u = np.einsum("ij,ij->i", s, p) / det
            q = np.cross(s, e1)
            w = (q @ v) / det
            t = np.einsum("ij,ij->i", e2, q) / det
        ok = (det != 0) & (u >= 0) & (u <= 1) & (w >= 0) & (u + w <= 1) & (t > tmin) & (t <= 1)
        if ok.any():
            out[r] = t[ok].min()
    return out


def displace(g, w, zone, origin, h, seed, feature, sep, amplitude, safety, slope, eps):
    """kernels.noise.displace in numpy, all zone voxels at once (fields.registration's loop over
    the zone, as whole arrays): returns (out, biggest, clamped, steep)."""
    from vdbmold.kernels.noise import perlin
    from vdbmold.parts.fields import gradient_at

    out = g.copy()
    gf, of, wf = g.reshape(-1), out.reshape(-1), w.reshape(-1)
    ijk = np.stack(np.unravel_index(zone, g.shape), axis=1)
    n = perlin(np.asarray(origin) + h * ijk.astype(np.float64), seed, feature)
    ng = gradient_at(g, ijk, h)
    ng /= np.maximum(np.linalg.norm(ng, axis=1, keepdims=True), 1e-12)
    margin = np.clip(ng @ sep, 0.0, 1.0)
    allowed = np.where(margin < 1.0, margin / np.sqrt(np.maximum(1.0 - margin**2, 1e-12)), np.inf)
    a = np.minimum(amplitude, safety * allowed / slope)
    a *= wf[zone]
    gz = gf[zone]
    free = (gz + a * n).astype(np.float32)
    moved = np.where(gz < 0, np.minimum(free, -eps), np.maximum(free, eps))
    of[zone] = moved
    return (
        out,
        float(np.abs(a * n).max()),
        int(np.count_nonzero(moved != free)),
        int(np.count_nonzero(a < 0.5 * amplitude * wf[zone])),
    )


def _trilinear(f, shape, origin, h, p):
    """kernels.loop_test._trilinear in plain Python: the trilinear value of the flat field f at p."""
    g = [min(max((p[a] - origin[a]) / h, 0.0), shape[a] - 1.000001) for a in range(3)]
    i, j, k = (int(x) for x in g)
    fx, fy, fz = g[0] - i, g[1] - j, g[2] - k
    sy, sx = shape[2], shape[1] * shape[2]
    b = i * sx + j * sy + k
    v = [float(f[b + o]) for o in (0, sx, 1, sx + 1, sy, sx + sy, sy + 1, sx + sy + 1)]
    c00 = v[0] * (1 - fx) + v[1] * fx
    c01 = v[2] * (1 - fx) + v[3] * fx
    c10 = v[4] * (1 - fx) + v[5] * fx
    c11 = v[6] * (1 - fx) + v[7] * fx
    return (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz


def loop_test(u, v, eu, ev, parent, exit_points, phi_m, phi_h, shape, origin, h, max_loop):
    """kernels.loop_test.loop_test one candidate at a time in plain Python: u's path to its exit, the
    exit-to-exit segment every half voxel with two Newton steps onto phi_H = 0, v's path back,
    and every ray of the fan from the loop's centroid marched from the centroid itself
    (1 hits, 0 misses, -1 more than max_loop points)."""

    def path(w):
        out = []
        while w >= 0:
            i, r = divmod(int(w), shape[1] * shape[2])
            j, k = divmod(r, shape[2])
            out.append([origin[0] + h * i, origin[1] + h * j, origin[2] + h * k])
            w = parent[w]
        return out

    def project(p):
        for _ in range(2):
            f = _trilinear(phi_h, shape, origin, h, p)
            grad = []
            for a in range(3):
                hi, lo = list(p), list(p)
                hi[a] += 0.5 * h
                lo[a] -= 0.5 * h
                grad.append((_trilinear(phi_h, shape, origin, h, hi) - _trilinear(phi_h, shape, origin, h, lo)) / h)
            g2 = grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2]
            if g2 < 1e-12:
                return p
            p = [p[a] - f * grad[a] / g2 for a in range(3)]
        return p

    result = np.zeros(len(u), dtype=np.int8)
    for t in range(len(u)):
        wu, wv = exit_points[eu[t]], exit_points[ev[t]]
        d = [wv[a] - wu[a] for a in range(3)]
        steps = int(np.ceil(np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) / (0.5 * h))) + 1
        segment = [project([wu[a] + s / steps * d[a] for a in range(3)]) for s in range(steps + 1)]
        loop = path(u[t]) + segment + path(v[t])[::-1]
        if len(loop) > max_loop:
            result[t] = -1
            continue
        n = len(loop)
        c = [sum(q[a] for q in loop) / n for a in range(3)]
        hit = False
        for s in range(2 * n):
            a = s // 2
            q = loop[a] if s % 2 == 0 else [0.5 * (loop[a][x] + loop[(a + 1) % n][x]) for x in range(3)]
            r = [q[x] - c[x] for x in range(3)]
            length = np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
            if length == 0.0:
                continue
            r = [x / length for x in r]
            along = 0.0
            while along < length and not hit:
                f = _trilinear(phi_m, shape, origin, h, [c[x] + along * r[x] for x in range(3)])
                hit = f < 0.0
                along += max(f, 0.25 * h)
            if hit:
                break
        result[t] = 1 if hit else 0
    return result


def edge_cells(cut, a, du, dv, shape):
    """release._edge_cells from the indices of the cut edges: each edge (i, j, k)
    of axis a marks the cell at (i, j, k) minus du along the next axis and dv along the one
    after, where that cell exists."""
    u, v = (a + 1) % 3, (a + 2) % 3
    cell_shape = [n - 1 for n in shape]
    out = np.zeros(cell_shape, dtype=bool)
    c = np.argwhere(cut)
    c[:, u] -= du
    c[:, v] -= dv
    ok = np.all((c >= 0) & (c < np.array(cell_shape)), axis=1)
    out[tuple(c[ok].T)] = True
    return out


def betti_numbers(piece, cuts):
    """release.betti_numbers with whole-grid numpy arrays: the links, squares and cubes
    (release._complex), b0 by union-find over the linked voxels, b2 from the complement of the
    complex drawn on the doubled grid of the piece's box, labelled by scipy (26-connected)."""
    piece = np.asarray(piece, dtype=bool)
    if not piece.any():
        return (0, 0, 0)
    L, sq, cube, chi = _complex(piece, cuts)
    idx = np.argwhere(piece)
    lo, hi = idx.min(axis=0), idx.max(axis=0) + 1
    V = int(piece.sum())
    ids = np.full(piece.shape, -1, dtype=np.int64)
    ids[piece] = np.arange(V)
    parent = np.arange(V)

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a in range(3):
        lo_sl = [slice(None)] * 3
        hi_sl = [slice(None)] * 3
        lo_sl[a], hi_sl[a] = slice(0, -1), slice(1, None)
        for u, v in zip(ids[tuple(lo_sl)][L[a]], ids[tuple(hi_sl)][L[a]]):
            ru, rv = find(u), find(v)
            if ru != rv:
                parent[max(ru, rv)] = min(ru, rv)
    b0 = sum(1 for x in range(V) if find(x) == x)
    n = hi - lo
    D = np.zeros(tuple(2 * n + 1), dtype=bool)
    D[1::2, 1::2, 1::2] = piece[tuple(slice(l, h) for l, h in zip(lo, hi))]
    for a in range(3):
        sl = [slice(1, None, 2)] * 3
        sl[a] = slice(2, -1, 2)
        D[tuple(sl)] = L[a][tuple(slice(l, h - (1 if ax == a else 0)) for ax, (l, h) in enumerate(zip(lo, hi)))]
    for (a, b), s in sq.items():
        sl = [slice(1, None, 2)] * 3
        sl[a] = slice(2, -1, 2)
        sl[b] = slice(2, -1, 2)
        D[tuple(sl)] = s[tuple(slice(l, h - (1 if ax in (a, b) else 0)) for ax, (l, h) in enumerate(zip(lo, hi)))]
    D[2:-1:2, 2:-1:2, 2:-1:2] = cube[tuple(slice(l, h - 1) for l, h in zip(lo, hi))]
    b2 = ndimage.label(~D, structure=np.ones((3, 3, 3), bool))[1] - 1
    return (b0, b0 + b2 - chi, b2)


def piece_region_field(g, phi_m, phi_h, unreached, half, layer, overlap, margin):
    """silicone.PieceFields.field (kernels.part_fields.piece_region_field) as whole-array numpy maxima."""
    F = np.maximum(np.maximum(g, -phi_m), phi_h)
    F[unreached] = np.maximum(F[unreached], half)
    E = np.maximum(np.maximum(g, -phi_m - layer), phi_h - overlap)
    out = F >= 0
    E[out] = np.maximum(E[out], margin)
    return E


def _sliver_quality(vertices, faces):
    t = np.asarray(vertices, dtype=np.float32).astype(np.float64)[faces]
    e = np.linalg.norm(t[:, [1, 2, 0]] - t, axis=2)
    a2 = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    return a2 / np.maximum(e.max(axis=1) ** 2, 1e-300)


def collapse_slivers(vertices, faces, passes=4):
    """parts/slivers.py collapse_slivers as a plain loop, one sliver after another."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.array(faces, dtype=np.int64)
    made = 0
    for _ in range(passes):
        bad = np.flatnonzero(_sliver_quality(v, f) < _SQ)
        if len(bad) == 0:
            break
        n = _sliver_collapse_pass(v, f, bad)
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
        bad = np.flatnonzero(_sliver_quality(v, f) < _SQ)
        n += _sliver_flip_pass(v, f, bad)
        made += n
        f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
        if n == 0:
            break
    left = int(np.count_nonzero(_sliver_quality(v, f) < _SQ))
    used = np.unique(f)
    remap = np.full(len(v), -1, np.int64)
    remap[used] = np.arange(len(used))
    return v[used], remap[f], made, left


def _sliver_collapse_pass(v: np.ndarray, f: np.ndarray, bad: np.ndarray) -> int:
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
        if e[j] >= _SE:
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
        before = _sliver_normals(v, f[moved])
        after_f = np.where(f[moved] == u, w, f[moved])
        after = _sliver_normals(v, after_f)
        if np.any(np.einsum("ij,ij->i", before, after) <= 0.0):
            continue
        f[moved] = after_f
        f[shared] = w
        touched[np.unique(f[np.concatenate([fu, fw])])] = True
        touched[[u, w]] = True
        made += 1
    return made


def _sliver_flip_pass(v: np.ndarray, f: np.ndarray, bad: np.ndarray) -> int:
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
        q_old = min(_sliver_quality(v, f[[b, g]]))
        q_new = _sliver_quality(v, new)
        if q_new.min() <= q_old:
            continue
        n_old = _sliver_normals(v, f[[b, g]]).sum(axis=0)
        if np.any(_sliver_normals(v, new) @ n_old <= 0.0):
            continue
        vol = abs(np.dot(v[c] - v[a], np.cross(v[p] - v[a], v[d] - v[a]))) / 6.0
        area = 0.5 * np.linalg.norm(np.cross(v[new[:, 1]] - v[new[:, 0]], v[new[:, 2]] - v[new[:, 0]]), axis=1)
        if 3.0 * vol / max(area.min(), 1e-300) >= _SE:
            continue
        f[b], f[g] = new
        done[[b, g]] = True
        for x in (a, c, p, d):  # their triangles' corners changed: wait for the next pass
            done[order[start[x] : start[x + 1]] // 3] = True
        made += 1
    return made


def _sliver_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    t = v[f]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
