"""Shortest-path kernels on the voxel grid: an indexed binary heap, 26-neighbour Dijkstra,
weighted fast marching, and competitive region growing on the hull's boundary voxels.

Voxels of the domain are numbered 0..n-1 (`node`, a compact index); `grid_id` maps a grid voxel
to its node or -1. Every solver carries, with the front, the label (exit id) of the source each
node's path started from and a parent pointer (the node it was reached from), so that labels
and paths are exact by construction, not looked up afterwards.
"""

import numpy as np
from numba import njit

from ..config import NUMBA

INF = np.inf

# the 26 neighbour offsets, their lengths (in voxels)
_OFF = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
                 if (a, b, c) != (0, 0, 0)], dtype=np.int64)
OFFSETS26 = _OFF
LENGTHS26 = np.sqrt((_OFF ** 2).sum(axis=1)).astype(np.float64)
OFFSETS6 = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)], dtype=np.int64)


@njit(**NUMBA)
def _sift_up(heap, pos, key, i):
    node = heap[i]
    k = key[node]
    while i > 0:
        p = (i - 1) >> 1
        q = heap[p]
        if key[q] <= k:
            break
        heap[i] = q
        pos[q] = i
        i = p
    heap[i] = node
    pos[node] = i


@njit(**NUMBA)
def _sift_down(heap, pos, key, i, size):
    node = heap[i]
    k = key[node]
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and key[heap[c + 1]] < key[heap[c]]:
            c += 1
        q = heap[c]
        if key[q] >= k:
            break
        heap[i] = q
        pos[q] = i
        i = c
    heap[i] = node
    pos[node] = i


@njit(**NUMBA)
def _push_or_decrease(heap, pos, key, node, size):
    """Insert `node` (key already lowered) or restore order after its key decreased."""
    if pos[node] < 0:
        heap[size] = node
        pos[node] = size
        _sift_up(heap, pos, key, size)
        return size + 1
    _sift_up(heap, pos, key, pos[node])
    return size


@njit(**NUMBA)
def _pop(heap, pos, key, size):
    top = heap[0]
    pos[top] = -2  # done
    size -= 1
    if size > 0:
        heap[0] = heap[size]
        pos[heap[0]] = 0
        _sift_down(heap, pos, key, 0, size)
    return top, size


@njit(**NUMBA)
def dijkstra26(grid_id, nodes_ijk, phi, eps, h, src_node, src_dist, src_label):
    """Multi-source Dijkstra on the 26-neighbour graph of the domain.

    Edge (u, v) costs h * |offset| / (phi_mid^2 + eps), phi_mid = (phi_u + phi_v) / 2.
    grid_id : (nx, ny, nz) int32; nodes_ijk : (n, 3) int64; phi : (n,) float64 (per node)
    src_node, src_dist, src_label : (s,) sources, their starting distances and labels.
    Returns dist (n,) float64 (inf = unreached), label (n,) int32, parent (n,) int32 (-1 at a
    source or unreached).
    """
    n = nodes_ijk.shape[0]
    nx, ny, nz = grid_id.shape
    dist = np.full(n, INF)
    label = np.full(n, -1, dtype=np.int32)
    parent = np.full(n, -1, dtype=np.int32)
    heap = np.empty(n, dtype=np.int32)
    pos = np.full(n, -1, dtype=np.int32)
    size = 0
    for s in range(src_node.shape[0]):
        u = src_node[s]
        if src_dist[s] < dist[u]:
            dist[u] = src_dist[s]
            label[u] = src_label[s]
            size = _push_or_decrease(heap, pos, dist, u, size)
    while size > 0:
        u, size = _pop(heap, pos, dist, size)
        i, j, k = nodes_ijk[u, 0], nodes_ijk[u, 1], nodes_ijk[u, 2]
        du = dist[u]
        pu = phi[u]
        for o in range(26):
            a = i + OFFSETS26[o, 0]
            b = j + OFFSETS26[o, 1]
            c = k + OFFSETS26[o, 2]
            if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                continue
            v = grid_id[a, b, c]
            if v < 0 or pos[v] == -2:
                continue
            pm = 0.5 * (pu + phi[v])
            nd = du + h * LENGTHS26[o] / (pm * pm + eps)
            if nd < dist[v]:
                dist[v] = nd
                label[v] = label[u]
                parent[v] = u
                size = _push_or_decrease(heap, pos, dist, v, size)
    return dist, label, parent


@njit(**NUMBA)
def _solve_eikonal(t1, t2, t3, f):
    """Smallest T with sum_i max(T - t_i, 0)^2 = f^2 (t sorted ascending; h = 1 units)."""
    T = t1 + f
    if T <= t2:
        return T
    s = t1 + t2
    d = 2 * f * f - (t1 - t2) ** 2
    T = 0.5 * (s + np.sqrt(d)) if d >= 0 else t2 + f
    if T <= t3:
        return T
    s = t1 + t2 + t3
    q = t1 * t1 + t2 * t2 + t3 * t3
    d = s * s - 3 * (q - f * f)
    if d < 0:
        return T
    return (s + np.sqrt(d)) / 3.0


@njit(**NUMBA)
def fast_marching(grid_id, nodes_ijk, cost, h, src_node, src_dist, src_label):
    """Weighted fast marching, |grad T| = cost (first-order upwind, 6 neighbours).

    cost : (n,) float64 per node, 1/mm. The label and parent of a node are those of its upwind
    neighbour with the smallest arrival time.
    """
    n = nodes_ijk.shape[0]
    nx, ny, nz = grid_id.shape
    T = np.full(n, INF)
    label = np.full(n, -1, dtype=np.int32)
    parent = np.full(n, -1, dtype=np.int32)
    heap = np.empty(n, dtype=np.int32)
    pos = np.full(n, -1, dtype=np.int32)
    size = 0
    for s in range(src_node.shape[0]):
        u = src_node[s]
        if src_dist[s] < T[u]:
            T[u] = src_dist[s]
            label[u] = src_label[s]
            size = _push_or_decrease(heap, pos, T, u, size)
    tt = np.empty(3)
    while size > 0:
        u, size = _pop(heap, pos, T, size)
        i, j, k = nodes_ijk[u, 0], nodes_ijk[u, 1], nodes_ijk[u, 2]
        for o in range(6):
            a = i + OFFSETS6[o, 0]
            b = j + OFFSETS6[o, 1]
            c = k + OFFSETS6[o, 2]
            if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                continue
            v = grid_id[a, b, c]
            if v < 0 or pos[v] == -2:
                continue
            # the smallest accepted neighbour value along each axis
            best_nb = -1
            best_t = INF
            for ax in range(3):
                m = INF
                for sgn in (-1, 1):
                    p0 = a + (sgn if ax == 0 else 0)
                    p1 = b + (sgn if ax == 1 else 0)
                    p2 = c + (sgn if ax == 2 else 0)
                    if p0 < 0 or p1 < 0 or p2 < 0 or p0 >= nx or p1 >= ny or p2 >= nz:
                        continue
                    w = grid_id[p0, p1, p2]
                    if w >= 0 and pos[w] == -2 and T[w] < m:
                        m = T[w]
                        if m < best_t:
                            best_t = m
                            best_nb = w
                tt[ax] = m
            tt.sort()
            nt = _solve_eikonal(tt[0], tt[1], tt[2], h * cost[v])
            if nt < T[v]:
                T[v] = nt
                label[v] = label[best_nb]
                parent[v] = best_nb
                size = _push_or_decrease(heap, pos, T, v, size)
    return T, label, parent


@njit(**NUMBA)
def grow_regions(grid_id, nodes_ijk, score, seed_node, seed_side, n_sides, by_distance):
    """Competitive region growing on a voxel set (26-neighbours).

    score : (n, n_sides) float64 — how much a node wants each side (higher first). Seeds start
    their side; then, repeatedly, the unlabelled node next to a region with the highest score
    for that region's side joins it. With `by_distance`, the score is ignored and the node
    nearest to a region (path length in voxels over the set) joins it: a geodesic Voronoi split.
    Returns side (n,) int8 (0 where unreachable).
    """
    n = nodes_ijk.shape[0]
    nx, ny, nz = grid_id.shape
    side = np.zeros(n, dtype=np.int8)
    # one heap per side, keys = -score; nodes may wait in several heaps
    key = np.full((n_sides, n), INF)
    heap = np.empty((n_sides, n), dtype=np.int32)
    pos = np.full((n_sides, n), -1, dtype=np.int32)
    size = np.zeros(n_sides, dtype=np.int64)
    for s in range(seed_node.shape[0]):
        u = seed_node[s]
        sd = seed_side[s] - 1
        key[sd, u] = 0.0 if by_distance else -1e30
        size[sd] = _push_or_decrease(heap[sd], pos[sd], key[sd], u, size[sd])
    while True:
        best = -1
        bk = INF
        for sd in range(n_sides):
            if size[sd] > 0 and key[sd, heap[sd, 0]] < bk:
                bk = key[sd, heap[sd, 0]]
                best = sd
        if best < 0:
            break
        u, size[best] = _pop(heap[best], pos[best], key[best], size[best])
        if side[u] != 0:
            continue
        side[u] = best + 1
        i, j, k = nodes_ijk[u, 0], nodes_ijk[u, 1], nodes_ijk[u, 2]
        for o in range(26):
            a = i + OFFSETS26[o, 0]
            b = j + OFFSETS26[o, 1]
            c = k + OFFSETS26[o, 2]
            if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                continue
            v = grid_id[a, b, c]
            if v < 0 or side[v] != 0 or pos[best, v] == -2:
                continue
            kv = key[best, u] + LENGTHS26[o] if by_distance else -score[v, best]
            if kv < key[best, v]:
                key[best, v] = kv
                size[best] = _push_or_decrease(heap[best], pos[best], key[best], v, size[best])
    return side
