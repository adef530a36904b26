"""Kernels of --refine (analysis/refine.py): topology-preserving relabelling of voxels between the pieces.

A piece's complex (analysis/release.py) has its voxels as vertices, the uncut faces between two of its
voxels as edges, four such edges round a grid line as a square, six squares round a grid point
as a cube. Taking a voxel v out of a piece keeps the piece's homotopy type (so its Betti numbers)
when v's vertex figure in the complex is contractible: its vertices are v's edges (at most six
directions), its edges v's squares (a pair of perpendicular directions), its triangles v's cubes
(an octant). The figure lies on an octahedron (a sphere), so it is contractible exactly when it
is non-empty, connected and has Euler characteristic 1. Adding v to a piece keeps it when v is
simple in the piece with v in it. A voxel moved from one piece to the other when simple for both
changes neither piece's topology.
"""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA


@njit(**NUMBA)
def _local_links(side, cx, cy, cz, i, j, k, s, L):
    """L[a, x, y, z]: the link from local voxel (x, y, z) of the 3^3 block round (i, j, k) to its
    neighbour along a, in piece s, the centre counted in s whatever its side."""
    for a in range(3):
        for x in range(3):
            for y in range(3):
                for z in range(3):
                    L[a, x, y, z] = False
    for a in range(3):
        for x in range(3 - (a == 0)):
            for y in range(3 - (a == 1)):
                for z in range(3 - (a == 2)):
                    p0 = (x == 1 and y == 1 and z == 1) or side[i - 1 + x, j - 1 + y, k - 1 + z] == s
                    x1 = x + (a == 0)
                    y1 = y + (a == 1)
                    z1 = z + (a == 2)
                    p1 = (x1 == 1 and y1 == 1 and z1 == 1) or side[i - 1 + x1, j - 1 + y1, k - 1 + z1] == s
                    if not (p0 and p1):
                        continue
                    gi = i - 1 + x
                    gj = j - 1 + y
                    gk = k - 1 + z
                    if a == 0:
                        cut = cx[gi, gj, gk]
                    elif a == 1:
                        cut = cy[gi, gj, gk]
                    else:
                        cut = cz[gi, gj, gk]
                    L[a, x, y, z] = not cut


@njit(**NUMBA)
def _square(L, a, b, x, y, z):
    """The square in the plane (a, b) with lower corner (x, y, z): its four links."""
    xa, ya, za = x + (a == 0), y + (a == 1), z + (a == 2)
    xb, yb, zb = x + (b == 0), y + (b == 1), z + (b == 2)
    return L[a, x, y, z] and L[b, x, y, z] and L[a, xb, yb, zb] and L[b, xa, ya, za]


@njit(**NUMBA)
def _root(parent, u):
    while parent[u] != u:
        u = parent[u]
    return u


@njit(**NUMBA)
def simple(
    side: np.ndarray, cx: np.ndarray, cy: np.ndarray, cz: np.ndarray, i: int, j: int, k: int, s: int, L: np.ndarray
) -> bool:
    """Whether voxel (i, j, k) is simple in piece s (counted in it): its vertex figure in the
    piece's complex is contractible. L: a (3, 3, 3, 3) bool scratch array."""
    _local_links(side, cx, cy, cz, i, j, k, s, L)
    # figure vertices: 2 a + (sign > 0)
    vert = np.zeros(6, dtype=np.bool_)
    for a in range(3):
        lo = [1, 1, 1]
        lo[a] = 0
        vert[2 * a] = L[a, lo[0], lo[1], lo[2]]
        vert[2 * a + 1] = L[a, 1, 1, 1]
    nv = 0
    for u in range(6):
        if vert[u]:
            nv += 1
    if nv == 0:
        return False
    parent = np.arange(6)
    ne = 0
    for a in range(3):
        for b in range(a + 1, 3):
            for sa in range(2):
                for sb in range(2):
                    c = [1, 1, 1]
                    c[a] -= 1 - sa
                    c[b] -= 1 - sb
                    if _square(L, a, b, c[0], c[1], c[2]):
                        ne += 1
                        ru = _root(parent, 2 * a + sa)
                        rv = _root(parent, 2 * b + sb)
                        if ru != rv:
                            parent[ru] = rv
    nf = 0
    for sx in range(2):
        for sy in range(2):
            for sz in range(2):
                x, y, z = sx, sy, sz  # the octant's lower corner in the local block
                if (
                    _square(L, 0, 1, x, y, z)
                    and _square(L, 0, 1, x, y, z + 1)
                    and _square(L, 0, 2, x, y, z)
                    and _square(L, 0, 2, x, y + 1, z)
                    and _square(L, 1, 2, x, y, z)
                    and _square(L, 1, 2, x + 1, y, z)
                ):
                    nf += 1
    roots = 0
    for u in range(6):
        if vert[u] and _root(parent, u) == u:
            roots += 1
    return roots == 1 and nv - ne + nf == 1


@njit(**NUMBA)
def flip_simple(
    side: np.ndarray,
    cx: np.ndarray,
    cy: np.ndarray,
    cz: np.ndarray,
    cand: np.ndarray,
    target: np.ndarray,
    max_passes: int,
) -> int:
    """Move each candidate voxel cand[c] (m, 3) to the piece target[c] where it is simple in both
    its piece and the target piece, in passes over the candidates until none moves (or
    max_passes). side is changed in place; returns how many voxels moved. Voxels on the grid
    border are left alone."""
    L = np.zeros((3, 3, 3, 3), dtype=np.bool_)
    m = cand.shape[0]
    done = np.zeros(m, dtype=np.bool_)
    nx, ny, nz = side.shape
    moved = 0
    for _ in range(max_passes):
        changed = 0
        for c in range(m):
            if done[c]:
                continue
            i, j, k = cand[c, 0], cand[c, 1], cand[c, 2]
            if i < 1 or j < 1 or k < 1 or i > nx - 2 or j > ny - 2 or k > nz - 2:
                done[c] = True
                continue
            s = side[i, j, k]
            t = target[c]
            if s == t or s <= 0 or t <= 0:
                done[c] = True
                continue
            if simple(side, cx, cy, cz, i, j, k, s, L) and simple(side, cx, cy, cz, i, j, k, t, L):
                side[i, j, k] = t
                done[c] = True
                changed += 1
        moved += changed
        if changed == 0:
            break
    return moved


@njit(**NUMBA)
def fins(side: np.ndarray, within: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The voxels of `within` whose two neighbours along some axis are both of the other piece
    (a fin one voxel thick), one pass: (m, 3) int64 indices and (m,) int8 the other piece."""
    nx, ny, nz = side.shape
    count = 0
    for step in range(2):
        if step == 1:
            ijk = np.empty((count, 3), dtype=np.int64)
            to = np.empty(count, dtype=np.int8)
            count = 0
        for i in range(1, nx - 1):
            for j in range(1, ny - 1):
                for k in range(1, nz - 1):
                    s = side[i, j, k]
                    if s <= 0 or not within[i, j, k]:
                        continue
                    t = 3 - s
                    if (
                        (side[i - 1, j, k] == t and side[i + 1, j, k] == t)
                        or (side[i, j - 1, k] == t and side[i, j + 1, k] == t)
                        or (side[i, j, k - 1] == t and side[i, j, k + 1] == t)
                    ):
                        if step == 1:
                            ijk[count, 0] = i
                            ijk[count, 1] = j
                            ijk[count, 2] = k
                            to[count] = t
                        count += 1
    return ijk, to
