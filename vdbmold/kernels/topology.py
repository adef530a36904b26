"""Topology-preserving region growing: cut a silicone piece into a topological ball.

A piece is the cubical complex of its voxels, linked along uncut grid edges (see
`vdbmold.release`). The region R grows from a seed one voxel at a time, in the order of the
voxels' distance from the seed along links (Dijkstra; a step costs more in thin silicone, so the
fronts crawl through necks). A voxel v joins R with a set S of its links to voxels already in
R; the cells it brings are v, those links, and the squares and cubes they complete. R keeps the
homotopy type of a point exactly when the link of v, the simplicial complex on the directions
in S (an edge per completed square at v, a triangle per completed cube), is contractible; as a
subcomplex of the octahedron, that is: connected and Euler characteristic 1. v takes the
largest such S, and the links it leaves out are cut. One link always qualifies (a point), so
the piece stays connected, and when every voxel has joined, R is the whole piece and a ball.
Cuts appear only where two fronts that went round a ring meet again, across the ring.

Flat C-order arrays of a box with one empty voxel of margin: neighbours are fixed offsets.
`cut` holds bit a when the edge from a voxel to its +a neighbour is cut.
"""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA
from vdbmold.kernels.runs import z_runs
from vdbmold.kernels.shortest_paths import heap_pop, heap_push_or_decrease
from vdbmold.kernels.unionfind import union as _union

# directions 0..5: +x, -x, +y, -y, +z, -z
_AXIS = np.array([0, 0, 1, 1, 2, 2], dtype=np.int64)
_SIGN = np.array([1, -1, 1, -1, 1, -1], dtype=np.int64)
# pairs of directions on different axes (the squares at a voxel) and triples on three axes (cubes)
_PAIRS = np.array([(a, b) for a in range(6) for b in range(a + 1, 6) if a // 2 != b // 2], dtype=np.int64)
_TRIPLES = np.array([(a, b, c) for a in (0, 1) for b in (2, 3) for c in (4, 5)], dtype=np.int64)
# subsets of the six directions, largest first
_MASKS = np.array(sorted(range(1, 64), key=lambda m: (-bin(m).count("1"), m)), dtype=np.int64)


@njit(**NUMBA)
def _linked(piece, cut, off, v, d):
    w = v + off[d]
    if piece[w] == 0:
        return False
    base = v if _SIGN[d] > 0 else w
    return ((cut[base] >> _AXIS[d]) & 1) == 0


@njit(**NUMBA)
def _find(par, a):
    while par[a] != a:
        a = par[a]
    return a


@njit(**NUMBA)
def _contractible(mask, sq, cube):
    """Is the link on the directions in `mask` contractible (connected, chi = 1)?"""
    par = np.arange(6)
    nv = 0
    for d in range(6):
        if (mask >> d) & 1:
            nv += 1
    ne = 0
    comps = nv
    for p in range(_PAIRS.shape[0]):
        a = _PAIRS[p, 0]
        b = _PAIRS[p, 1]
        if sq[p] and (mask >> a) & 1 and (mask >> b) & 1:
            ne += 1
            ra = _find(par, a)
            rb = _find(par, b)
            if ra != rb:
                par[ra] = rb
                comps -= 1
    nf = 0
    for t in range(8):
        if cube[t] and (mask >> _TRIPLES[t, 0]) & 1 and (mask >> _TRIPLES[t, 1]) & 1 and (mask >> _TRIPLES[t, 2]) & 1:
            nf += 1
    return comps == 1 and nv - ne + nf == 1


@njit(**NUMBA)
def grow_ball(
    piece: np.ndarray, cut: np.ndarray, cost: np.ndarray, shape: np.ndarray, seeds: np.ndarray
) -> tuple[np.ndarray, int]:
    """Grow a ball through the piece from each seed in turn (a seed already reached is skipped).

    piece : uint8 flat, 1 inside (never on the box border); cut : uint8 flat cut bits, updated
    in place with the new cuts; cost : float64 flat cost of a step through each voxel (a link
    costs the mean of its two ends); seeds : flat indices. Voxels join in the order of their
    distance from the seed along links. Returns (uint8 flat new-cut bits, voxels reached).
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    sx = ny * nz
    sy = nz
    off = np.array([sx, -sx, sy, -sy, 1, -1], dtype=np.int64)
    n_all = nx * ny * nz
    new = np.zeros(n_all, dtype=np.uint8)
    in_r = np.zeros(n_all, dtype=np.uint8)
    dist = np.full(n_all, np.inf)
    pos = np.full(n_all, -1, dtype=np.int32)
    size = 0
    for i in range(n_all):
        size += piece[i]
    hk = np.empty(size + 1)
    hv = np.empty(size + 1, dtype=np.int32)
    reached = 0
    sq = np.zeros(_PAIRS.shape[0], dtype=np.bool_)
    cube = np.zeros(8, dtype=np.bool_)
    for s in range(seeds.shape[0]):
        v0 = seeds[s]
        if pos[v0] != -1 or piece[v0] == 0:
            continue
        dist[v0] = 0.0
        n = heap_push_or_decrease(hk, hv, pos, v0, 0.0, 0)
        while n > 0:
            v, n = heap_pop(hk, hv, pos, n)
            # links to voxels already in R
            avail = 0
            for d in range(6):
                if in_r[v + off[d]] and _linked(piece, cut, off, v, d):
                    avail |= 1 << d
            if avail:
                for p in range(_PAIRS.shape[0]):
                    a = _PAIRS[p, 0]
                    b = _PAIRS[p, 1]
                    c = v + off[a] + off[b]
                    sq[p] = (
                        in_r[c] == 1
                        and (avail >> a) & 1 == 1
                        and (avail >> b) & 1 == 1
                        and _linked(piece, cut, off, v + off[a], b)
                        and _linked(piece, cut, off, v + off[b], a)
                    )
                for t in range(8):
                    a = _TRIPLES[t, 0]
                    b = _TRIPLES[t, 1]
                    c = _TRIPLES[t, 2]
                    corner = v + off[a] + off[b] + off[c]
                    ok = in_r[corner] == 1
                    if ok:
                        # the squares at v on (a, b), (a, c), (b, c)
                        for p in range(_PAIRS.shape[0]):
                            x = _PAIRS[p, 0]
                            y = _PAIRS[p, 1]
                            if (x == a or x == b or x == c) and (y == a or y == b or y == c) and not sq[p]:  # noqa: SIM109 (numba)
                                ok = False
                    if ok:
                        ok = (
                            _linked(piece, cut, off, v + off[a] + off[b], c)
                            and _linked(piece, cut, off, v + off[a] + off[c], b)
                            and _linked(piece, cut, off, v + off[b] + off[c], a)
                        )
                    cube[t] = ok
                take = 0
                for m in range(_MASKS.shape[0]):
                    mask = _MASKS[m]
                    if mask & avail == mask and _contractible(mask, sq, cube):
                        take = mask
                        break
                for d in range(6):
                    if (avail >> d) & 1 and not (take >> d) & 1:
                        base = v if _SIGN[d] > 0 else v + off[d]
                        cut[base] |= np.uint8(1 << _AXIS[d])
                        new[base] |= np.uint8(1 << _AXIS[d])
            in_r[v] = 1
            reached += 1
            for d in range(6):
                w = v + off[d]
                if piece[w] and pos[w] != -2 and _linked(piece, cut, off, v, d):
                    nd = dist[v] + 0.5 * (cost[v] + cost[w])
                    if nd < dist[w]:
                        dist[w] = nd
                        n = heap_push_or_decrease(hk, hv, pos, w, nd, n)
    return new, reached


@njit(**NUMBA)
def count_components26(mask: np.ndarray, value: bool) -> int:
    """The number of 26-connected components of the voxels where mask == value, from their runs
    along z: each run is joined (union-find) to the runs it touches, diagonally included, in the
    rows (i - 1, j - 1..j + 1) and (i, j - 1). Memory goes with the runs, not the voxels."""
    nx, ny, nz = mask.shape
    nrows = nx * ny
    ptr, lo, hi = z_runs(mask, value)
    nruns = ptr[nrows]
    parent = np.arange(nruns)
    for r in range(nrows):
        i = r // ny
        j = r % ny
        for other in range(4):
            if other < 3:
                oi = i - 1
                oj = j - 1 + other
            else:
                oi = i
                oj = j - 1
            if oi < 0 or oj < 0 or oj >= ny:
                continue
            o = oi * ny + oj
            a, a_end = ptr[r], ptr[r + 1]
            b, b_end = ptr[o], ptr[o + 1]
            while a < a_end and b < b_end:
                # [lo, hi) runs touch (26-neighbours) when they overlap once grown by one voxel
                if lo[a] <= hi[b] and lo[b] <= hi[a]:
                    _union(parent, a, b)
                if hi[a] < hi[b]:
                    a += 1
                else:
                    b += 1
    n = 0
    for q in range(nruns):
        if _find(parent, q) == q:
            n += 1
    return n


@njit(**NUMBA)
def doubled_complex(
    piece: np.ndarray, cx: np.ndarray, cy: np.ndarray, cz: np.ndarray, lo: np.ndarray, hi: np.ndarray, D: np.ndarray
) -> tuple[int, int, int, int]:
    """A piece's cubical complex (release: voxels, uncut links, squares, cubes) over the voxel
    box [lo, hi) drawn into D, the box's doubled grid with one empty cell of margin (shape
    2 (hi - lo) + 1): voxel (i, j, k) at 2 ((i, j, k) - lo) + 1, its link, square or cube towards
    +a one cell further along a. Returns its counts (V, E, F, C). Every cell of D is written.
    One pass, each voxel reading its cube's eight voxels and twelve edges (flat indices, written
    out: with a helper per link on the 3D arrays the pass took three times as long), instead of
    the links', squares' and cubes' arrays over the whole grid. All arrays C-contiguous."""
    nx, ny, nz = piece.shape
    P = piece.ravel()
    CX = cx.ravel()
    CY = cy.ravel()
    CZ = cz.ravel()
    m0, m1, m2 = D.shape
    Df = D.ravel()
    n0, n1, n2 = hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]
    sx = ny * nz
    yx = (ny - 1) * nz  # cy's step along x
    zx = ny * (nz - 1)  # cz's steps along x and y
    zy = nz - 1
    counts = np.zeros((n0, 4), dtype=np.int64)
    Df[: m1 * m2] = False
    for a in range(n0):
        i = lo[0] + a
        x_in = a + 1 < n0
        for r in range(2 * a + 1, 2 * a + 3):
            for y in range(m1):
                Df[(r * m1 + y) * m2] = False
            for z in range(m2):
                Df[r * m1 * m2 + z] = False
        v = 0
        e = 0
        f = 0
        cu = 0
        for b in range(n1):
            j = lo[1] + b
            y_in = b + 1 < n1
            row = (i * ny + j) * nz
            row_y = (i * (ny - 1) + j) * nz
            row_z = (i * ny + j) * (nz - 1)
            for c in range(n2):
                k = lo[2] + c
                z_in = c + 1 < n2
                q = row + k
                qy = row_y + k
                qz = row_z + k
                p = P[q]
                lx = x_in and p and P[q + sx] and not CX[q]
                ly = y_in and p and P[q + nz] and not CY[qy]
                lz = z_in and p and P[q + 1] and not CZ[qz]
                sxy = lx and ly and P[q + sx + nz] and not CX[q + nz] and not CY[qy + yx]
                sxz = lx and lz and P[q + sx + 1] and not CX[q + 1] and not CZ[qz + zx]
                syz = ly and lz and P[q + nz + 1] and not CY[qy + 1] and not CZ[qz + zy]
                # the three squares at the lower corner hold nine of the cube's twelve edges
                cube = (
                    sxy
                    and sxz
                    and syz
                    and P[q + sx + nz + 1]
                    and not CX[q + nz + 1]
                    and not CY[qy + yx + 1]
                    and not CZ[qz + zx + zy]
                )
                d = ((2 * a + 1) * m1 + 2 * b + 1) * m2 + 2 * c + 1
                Df[d] = p
                Df[d + m1 * m2] = lx
                Df[d + m2] = ly
                Df[d + 1] = lz
                Df[d + m1 * m2 + m2] = sxy
                Df[d + m1 * m2 + 1] = sxz
                Df[d + m2 + 1] = syz
                Df[d + m1 * m2 + m2 + 1] = cube
                v += p
                e += lx + ly + lz
                f += sxy + sxz + syz
                cu += cube
        counts[a, 0] = v
        counts[a, 1] = e
        counts[a, 2] = f
        counts[a, 3] = cu
    out = np.zeros(4, dtype=np.int64)
    for a in range(n0):
        for t in range(4):
            out[t] += counts[a, t]
    return out[0], out[1], out[2], out[3]
