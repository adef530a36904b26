"""Euler characteristics of voxel sets' cubical complexes: the counts of their cells, and where a
smooth field on the doubled lattice adds Euler characteristic to a voxel complex
(parts/fields.complex_counts, parts/fields.topology_places)."""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA


@njit(**NUMBA)
def cubical_counts(s: np.ndarray) -> tuple[int, int, int, int]:
    """(V, E, F, C) of a voxel set's cubical complex: its voxels, the links between 6-neighbours
    in it, the squares of four and the cubes of eight, in one pass over the grid (the numpy
    version makes a boolean temporary per term, on the pieces' doubled lattices)."""
    nx, ny, nz = s.shape
    V = 0
    E = 0
    F = 0
    C = 0
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if not s[i, j, k]:
                    continue
                V += 1
                xi = i + 1 < nx and s[i + 1, j, k]
                yj = j + 1 < ny and s[i, j + 1, k]
                zk = k + 1 < nz and s[i, j, k + 1]
                E += xi + yj + zk
                xy = xi and yj and s[i + 1, j + 1, k]
                xz = xi and zk and s[i + 1, j, k + 1]
                yz = yj and zk and s[i, j + 1, k + 1]
                F += xy + xz + yz
                if xy and xz and yz and s[i + 1, j + 1, k + 1]:
                    C += 1
    return V, E, F, C


@njit(**NUMBA)
def _member(N, x, y, z):
    """Whether doubled point (x, y, z) stands for a cell of the voxel complex of N: every voxel at
    its corners (floor and ceil of half its coordinates) in N."""
    for i in range(x // 2, (x + 1) // 2 + 1):
        for j in range(y // 2, (y + 1) // 2 + 1):
            for k in range(z // 2, (z + 1) // 2 + 1):
                if not N[i, j, k]:
                    return False
    return True


@njit(**NUMBA)
def euler_excess(D: np.ndarray, N: np.ndarray) -> np.ndarray:
    """Where the doubled field's negative set adds Euler characteristic to the voxel complex of N
    (the voxels F < 0 that D doubles). A doubled point is `extra` where D < 0 but its cell is not
    all in N; the complex's own doubled set is D < 0 without the extra points (where every corner
    is in N the interpolated field is negative, and cut stars are positive in both). Every cell of
    the doubled cubical complex (point, link, square, cube) that holds an extra point and has all
    its points in D < 0 is in the one set only: it is counted once, (-1)^dim, at the analysis voxel
    of its lower corner (half its lower corner's coordinates). Returns (nx, ny, nz) int16 of N's
    shape: its sum is chi(D < 0) - chi(complex); places where the smooth field changes the
    topology are the clusters of non-zero voxels whose sum is not 0."""
    X, Y, Z = D.shape
    out = np.zeros(N.shape, dtype=np.int16)
    for x in range(X):
        for y in range(Y):
            for z in range(Z):
                if not D[x, y, z] < 0 or _member(N, x, y, z):
                    continue
                # the 27 cells holding (x, y, z): lower corner q = p - o, extent e >= o
                for ex in range(2):
                    for ey in range(2):
                        for ez in range(2):
                            sign = 1 - 2 * ((ex + ey + ez) % 2)
                            for ox in range(ex + 1):
                                for oy in range(ey + 1):
                                    for oz in range(ez + 1):
                                        qx, qy, qz = x - ox, y - oy, z - oz
                                        if qx < 0 or qy < 0 or qz < 0 or qx + ex >= X or qy + ey >= Y or qz + ez >= Z:
                                            continue
                                        ok = True
                                        first = True  # (x, y, z) is the cell's first extra point
                                        for a in range(qx, qx + ex + 1):
                                            for b in range(qy, qy + ey + 1):
                                                for c in range(qz, qz + ez + 1):
                                                    if not D[a, b, c] < 0:
                                                        ok = False
                                                    elif first and (a, b, c) < (x, y, z) and not _member(N, a, b, c):
                                                        first = False
                                        if ok and first:
                                            out[qx // 2, qy // 2, qz // 2] += sign
    return out
