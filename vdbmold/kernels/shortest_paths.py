"""Shortest-path kernels on the voxel grid: an indexed binary heap, 26-neighbour Dijkstra,
weighted fast marching, and competitive region growing on the hull's boundary voxels.

The solvers work on the flat (C-order) grid: a voxel's neighbours are fixed index offsets, so
no indirection and no bounds checks (domain voxels never touch the grid border). The region
growing on hull voxels uses a compact numbering instead (`grid_id` maps a voxel to its node or
-1). Every solver carries, with the front, the label (exit id) of the source each
node's path started from and a parent pointer (the node it was reached from), so that labels
and paths are exact by construction, not looked up afterwards.
"""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA
from vdbmold.kernels.unionfind import find as _find
from vdbmold.kernels.unionfind import union as _union

INF = np.inf

# the 26 neighbour offsets, their lengths (in voxels)
_OFF = np.array(
    [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)], dtype=np.int64
)
OFFSETS26 = _OFF
LENGTHS26 = np.sqrt((_OFF**2).sum(axis=1)).astype(np.float64)


# The heap keeps each entry's key beside it (hk), so sifting reads contiguous memory;
# pos[v] is v's place in the heap, -1 when never queued, -2 once finished.


@njit(**NUMBA)
def _sift_up(hk, hv, pos, i, k, node):
    while i > 0:
        p = (i - 1) >> 1
        if hk[p] <= k:
            break
        hk[i] = hk[p]
        hv[i] = hv[p]
        pos[hv[i]] = i
        i = p
    hk[i] = k
    hv[i] = node
    pos[node] = i


@njit(**NUMBA)
def _sift_down(hk, hv, pos, i, size, k, node):
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and hk[c + 1] < hk[c]:
            c += 1
        if hk[c] >= k:
            break
        hk[i] = hk[c]
        hv[i] = hv[c]
        pos[hv[i]] = i
        i = c
    hk[i] = k
    hv[i] = node
    pos[node] = i


@njit(**NUMBA)
def heap_push_or_decrease(hk: np.ndarray, hv: np.ndarray, pos: np.ndarray, node: int, k: float, size: int) -> int:
    """Insert `node` with key k, or lower its key to k. Returns the new heap size."""
    p = pos[node]
    if p < 0:
        _sift_up(hk, hv, pos, size, k, node)
        return size + 1
    _sift_up(hk, hv, pos, p, k, node)
    return size


@njit(**NUMBA)
def heap_pop(hk: np.ndarray, hv: np.ndarray, pos: np.ndarray, size: int) -> tuple[int, int]:
    """Remove the smallest entry; returns (node, new size)."""
    top = hv[0]
    pos[top] = -2
    size -= 1
    if size > 0:
        _sift_down(hk, hv, pos, 0, size, hk[size], hv[size])
    return top, size


@njit(**NUMBA)
def _init_sources(dist, label, hk, hv, pos, src, src_dist, src_label):
    size = 0
    for s in range(src.shape[0]):
        u = src[s]
        if src_dist[s] < dist[u]:
            dist[u] = src_dist[s]
            label[u] = src_label[s]
            size = heap_push_or_decrease(hk, hv, pos, u, dist[u], size)
    return size


@njit(**NUMBA)
def dijkstra26(
    domain: np.ndarray,
    shape: np.ndarray,
    phi: np.ndarray,
    eps: float,
    h: float,
    src: np.ndarray,
    src_dist: np.ndarray,
    src_label: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Multi-source Dijkstra on the 26-neighbour graph of the domain voxels.

    Works on the flat (C-order) grid directly: domain (N,) bool — no domain voxel may lie on the
    grid border; phi (N,) float32; src (s,) int64 flat indices with starting distances and labels.
    Edge (u, v) costs h * |offset| / (phi_mid^2 + eps), phi_mid = (phi_u + phi_v) / 2.
    Returns dist (N,) float64 (inf outside or unreached), label (N,) int32, parent (N,) int32
    (flat index of the previous voxel on the path, -1 at sources and outside).
    """
    n = domain.shape[0]
    sy = shape[2]
    sx = shape[1] * shape[2]
    off = np.empty(26, dtype=np.int64)
    wl = np.empty(26, dtype=np.float64)
    for o in range(26):
        off[o] = OFFSETS26[o, 0] * sx + OFFSETS26[o, 1] * sy + OFFSETS26[o, 2]
        wl[o] = h * LENGTHS26[o]
    dist = np.full(n, INF)
    label = np.full(n, -1, dtype=np.int32)
    parent = np.full(n, -1, dtype=np.int32)
    pos = np.full(n, -1, dtype=np.int32)
    cap = int(domain.sum()) + 1
    hk = np.empty(cap)
    hv = np.empty(cap, dtype=np.int32)
    size = _init_sources(dist, label, hk, hv, pos, src, src_dist, src_label)
    while size > 0:
        u, size = heap_pop(hk, hv, pos, size)
        du = dist[u]
        pu = phi[u]
        lu = label[u]
        for o in range(26):
            v = u + off[o]
            if not domain[v] or pos[v] == -2:
                continue
            pm = 0.5 * (pu + phi[v])
            nd = du + wl[o] / (pm * pm + eps)
            if nd < dist[v]:
                dist[v] = nd
                label[v] = lu
                parent[v] = u
                size = heap_push_or_decrease(hk, hv, pos, v, nd, size)
    return dist, label, parent


@njit(**NUMBA)
def _solve_eikonal(t1, t2, t3, f):
    """Smallest T with sum_i max(T - t_i, 0)^2 = f^2 (t sorted ascending; h = 1 units)."""
    T = t1 + f
    if t2 >= T:
        return T
    s = t1 + t2
    d = 2 * f * f - (t1 - t2) ** 2
    T = 0.5 * (s + np.sqrt(d)) if d >= 0 else t2 + f
    if t3 >= T:
        return T
    s = t1 + t2 + t3
    q = t1 * t1 + t2 * t2 + t3 * t3
    d = s * s - 3 * (q - f * f)
    if d < 0:
        return T
    return (s + np.sqrt(d)) / 3.0


@njit(**NUMBA)
def _upwind(T, v, s):
    """The smaller arrival time of v's two neighbours along one axis (step s) and that neighbour
    (the lower one on a tie); INF where neither is accepted."""
    m = T[v - s]
    nb = v - s
    a = T[v + s]
    if a < m:
        m = a
        nb = v + s
    return m, nb


@njit(**NUMBA)
def fast_marching(
    domain: np.ndarray,
    shape: np.ndarray,
    phi: np.ndarray,
    eps: float,
    h: float,
    src: np.ndarray,
    src_dist: np.ndarray,
    src_label: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted fast marching, |grad T| = 1 / (phi^2 + eps), first-order upwind, 6 neighbours.

    Same grid conventions as `dijkstra26`. The label and parent of a voxel are those of its
    accepted neighbour with the smallest arrival time.

    T holds a voxel's time only once it is accepted (INF before: an update reads its neighbours'
    T alone, outside the domain included, and never the domain or the heap), a trial voxel's time
    lives in the heap, and pos says what a voxel is: its heap place, -1 (in the domain, never
    queued), -2 (accepted) or -3 (outside the domain). The same updates, in the same order, as
    reading the domain and the state of each neighbour: the answers are equal to the bit, in about
    nine tenths of the time (the knot at 0.5 mm, 14.8 M voxels).
    """
    n = domain.shape[0]
    sy = shape[2]
    sx = shape[1] * shape[2]
    T = np.full(n, INF)
    label = np.full(n, -1, dtype=np.int32)
    parent = np.full(n, -1, dtype=np.int32)
    pos = np.empty(n, dtype=np.int32)
    cap = 1
    for i in range(n):
        if domain[i]:
            pos[i] = -1
            cap += 1
        else:
            pos[i] = -3
    hk = np.empty(cap)
    hv = np.empty(cap, dtype=np.int32)
    size = 0
    for s in range(src.shape[0]):
        u = src[s]
        p = pos[u]
        if src_dist[s] < (hk[p] if p >= 0 else INF):
            label[u] = src_label[s]
            size = heap_push_or_decrease(hk, hv, pos, u, src_dist[s], size)
    while size > 0:
        u = hv[0]
        T[u] = hk[0]
        u, size = heap_pop(hk, hv, pos, size)
        for q in range(6):
            ax = q >> 1
            st = sx if ax == 0 else (sy if ax == 1 else 1)
            v = u + st if q & 1 else u - st
            pv = pos[v]
            if pv < -1:  # accepted, or outside the domain
                continue
            t0, best_nb = _upwind(T, v, sx)
            best_t = t0
            t1, nb = _upwind(T, v, sy)
            if t1 < best_t:
                best_t = t1
                best_nb = nb
            t2, nb = _upwind(T, v, np.int64(1))  # an int64 as sx and sy: one compiled _upwind
            if t2 < best_t:
                best_t = t2
                best_nb = nb
            # sort three values
            if t0 > t1:
                t0, t1 = t1, t0
            if t1 > t2:
                t1, t2 = t2, t1
            if t0 > t1:
                t0, t1 = t1, t0
            pp = phi[v]
            nt = _solve_eikonal(t0, t1, t2, h / (pp * pp + eps))
            if nt < (hk[pv] if pv >= 0 else INF):
                label[v] = label[best_nb]
                parent[v] = best_nb
                size = heap_push_or_decrease(hk, hv, pos, v, nt, size)
    return T, label, parent


@njit(**NUMBA)
def _neighbour26(grid_id, nodes_ijk, u, o):
    """The node at node u's o-th 26-neighbour (OFFSETS26) by grid_id, -1 off the grid or where
    no node is."""
    a = nodes_ijk[u, 0] + OFFSETS26[o, 0]
    b = nodes_ijk[u, 1] + OFFSETS26[o, 1]
    c = nodes_ijk[u, 2] + OFFSETS26[o, 2]
    nx, ny, nz = grid_id.shape
    if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
        return -1
    return grid_id[a, b, c]


@njit(**NUMBA)
def grow_regions(
    grid_id: np.ndarray,
    nodes_ijk: np.ndarray,
    score: np.ndarray,
    seed_node: np.ndarray,
    seed_side: np.ndarray,
    n_sides: int,
    by_distance: bool,
) -> np.ndarray:
    """Competitive region growing on a voxel set (26-neighbours).

    score : (n, n_sides) float64 — how much a node wants each side (higher first). Seeds start
    their side; then, repeatedly, the unlabelled node next to a region with the highest score
    for that region's side joins it. With `by_distance`, the score is ignored and the node
    nearest to a region (path length in voxels over the set) joins it: a geodesic Voronoi split.
    Returns side (n,) int8 (0 where unreachable).
    """
    n = nodes_ijk.shape[0]
    side = np.zeros(n, dtype=np.int8)
    # one heap per side, keys = -score; nodes may wait in several heaps
    key = np.full((n_sides, n), INF)
    hk = np.empty((n_sides, n))
    hv = np.empty((n_sides, n), dtype=np.int32)
    pos = np.full((n_sides, n), -1, dtype=np.int32)
    size = np.zeros(n_sides, dtype=np.int64)
    for s in range(seed_node.shape[0]):
        u = seed_node[s]
        sd = seed_side[s] - 1
        key[sd, u] = 0.0 if by_distance else -1e30
        size[sd] = heap_push_or_decrease(hk[sd], hv[sd], pos[sd], u, key[sd, u], size[sd])
    while True:
        best = -1
        bk = INF
        for sd in range(n_sides):
            if size[sd] > 0 and hk[sd, 0] < bk:
                bk = hk[sd, 0]
                best = sd
        if best < 0:
            break
        u, size[best] = heap_pop(hk[best], hv[best], pos[best], size[best])
        if side[u] != 0:
            continue
        side[u] = best + 1
        for o in range(26):
            v = _neighbour26(grid_id, nodes_ijk, u, o)
            if v < 0 or side[v] != 0 or pos[best, v] == -2:
                continue
            kv = key[best, u] + LENGTHS26[o] if by_distance else -score[v, best]
            if kv < key[best, v]:
                key[best, v] = kv
                size[best] = heap_push_or_decrease(hk[best], hv[best], pos[best], v, kv, size[best])
    return side


@njit(**NUMBA)
def node_components26(grid_id: np.ndarray, nodes_ijk: np.ndarray, member: np.ndarray) -> tuple[np.ndarray, int]:
    """26-connected components of the nodes with `member` set, nodes at nodes_ijk with their ids
    in grid_id (-1 elsewhere): per node its component's label, 1, 2, ... in the order of each
    component's first node (0 for the others), and the count. With nodes in C order, the labels
    of scipy's ndimage.label of the nodes' voxels with a 3 x 3 x 3 structure, without a pass
    over the whole grid."""
    n = nodes_ijk.shape[0]
    parent = np.arange(n)
    for u in range(n):
        if not member[u]:
            continue
        for o in range(26):
            v = _neighbour26(grid_id, nodes_ijk, u, o)
            if v >= 0 and member[v]:
                _union(parent, u, v)
    label = np.zeros(n, dtype=np.int32)
    count = 0
    for u in range(n):
        if member[u]:
            r = _find(parent, u)  # the smallest node of the component: its first
            if r == u:
                count += 1
                label[u] = count
            else:
                label[u] = label[r]
    return label, count
