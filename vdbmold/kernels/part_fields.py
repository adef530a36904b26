"""Signed fields of the parts, each in one pass over its grid: the prism's plane distance,
|grad G| and the flange (parts/prism.py, parts/shell.py), a silicone piece's region field and
the raise of its doubled field outside the fine zone of a split region (parts/silicone.py)."""

import numpy as np
from numba import njit, prange

from vdbmold.config import NUMBA, NUMBA_PARALLEL


@njit(**NUMBA_PARALLEL)
def planes_max(origin: np.ndarray, h: float, shape: np.ndarray, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """max_j (n_j . x - o_j) at every voxel centre x = origin + h * (i, j, k): the signed
    distance of a convex polytope given by its face planes (exact inside and over its faces).
    Returns (nx, ny, nz) float32."""
    out = np.empty((shape[0], shape[1], shape[2]), dtype=np.float32)
    m = normals.shape[0]
    for i in prange(shape[0]):
        x = origin[0] + h * i
        for j in range(shape[1]):
            y = origin[1] + h * j
            for k in range(shape[2]):
                z = origin[2] + h * k
                best = -1e30
                for p in range(m):
                    d = normals[p, 0] * x + normals[p, 1] * y + normals[p, 2] * z - offsets[p]
                    if d > best:
                        best = d
                out[i, j, k] = best
    return out


@njit(**NUMBA)
def gradient_norm(G: np.ndarray, h: float) -> np.ndarray:
    """|grad G| at every voxel, float32, by np.gradient's differences (central inside, one-sided
    at the border), in one pass without the three component grids."""
    nx, ny, nz = G.shape
    out = np.empty((nx, ny, nz), dtype=np.float32)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if i == 0:
                    gx = (G[1, j, k] - G[0, j, k]) / h
                elif i == nx - 1:
                    gx = (G[i, j, k] - G[i - 1, j, k]) / h
                else:
                    gx = (G[i + 1, j, k] - G[i - 1, j, k]) / (2.0 * h)
                if j == 0:
                    gy = (G[i, 1, k] - G[i, 0, k]) / h
                elif j == ny - 1:
                    gy = (G[i, j, k] - G[i, j - 1, k]) / h
                else:
                    gy = (G[i, j + 1, k] - G[i, j - 1, k]) / (2.0 * h)
                if k == 0:
                    gz = (G[i, j, 1] - G[i, j, 0]) / h
                elif k == nz - 1:
                    gz = (G[i, j, k] - G[i, j, k - 1]) / h
                else:
                    gz = (G[i, j, k + 1] - G[i, j, k - 1]) / (2.0 * h)
                out[i, j, k] = np.sqrt(gx * gx + gy * gy + gz * gz)
    return out


@njit(**NUMBA)
def flange_field(
    sdf_p: np.ndarray, G: np.ndarray, gnorm: np.ndarray, width: float, wall: float, inner: float
) -> np.ndarray:
    """max(-sdf_p - inner, sdf_p - width, |G| / max(|grad G|, 1e-3) - wall) at every voxel,
    float32, in one pass: the flange's signed field (parts/shell.py)."""
    nx, ny, nz = G.shape
    out = np.empty((nx, ny, nz), dtype=np.float32)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                s = sdf_p[i, j, k]
                v = max(-s - inner, s - width)
                d = abs(G[i, j, k]) / max(gnorm[i, j, k], 1e-3) - wall
                out[i, j, k] = max(v, d)
    return out


@njit(**NUMBA)
def piece_region_field(
    g: np.ndarray,
    phi_m: np.ndarray,
    phi_h: np.ndarray,
    unreached: np.ndarray,
    half: float,
    layer: float,
    overlap: float,
    margin: float,
) -> np.ndarray:
    """silicone.PieceFields.field in one pass (float32 throughout, the same maxima):
    E = max(g, -phi_m - layer, phi_h - overlap), raised to `margin` where
    F = max(g, -phi_m, phi_h) (at least `half` on the unreached voxels) is not negative."""
    nx, ny, nz = g.shape
    out = np.empty((nx, ny, nz), dtype=np.float32)
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                a = g[i, j, k]
                m = -phi_m[i, j, k]
                p = phi_h[i, j, k]
                f = max(max(a, m), p)
                if unreached[i, j, k]:
                    f = max(f, half)
                e = max(max(a, m - layer), p - overlap)
                if f >= 0:
                    e = max(e, margin)
                out[i, j, k] = e
    return out


@njit(**NUMBA)
def outside_zone(D: np.ndarray, zone: np.ndarray, value: float) -> int:
    """On the doubled lattice D (2n - 1 points per axis of the voxel mask `zone`, n per axis),
    every point whose voxels (the one or two nearest along each axis: a point between two voxels
    belongs to both) are all outside the zone raised to at least `value` (in place); returns how
    many points lie outside the zone."""
    nx, ny, nz = D.shape
    count = 0
    for x in range(nx):
        i0 = x // 2
        i1 = (x + 1) // 2
        n = 0
        for y in range(ny):
            j0 = y // 2
            j1 = (y + 1) // 2
            for z in range(nz):
                k0 = z // 2
                k1 = (z + 1) // 2
                if not (
                    zone[i0, j0, k0]
                    or zone[i1, j0, k0]
                    or zone[i0, j1, k0]
                    or zone[i1, j1, k0]
                    or zone[i0, j0, k1]
                    or zone[i1, j0, k1]
                    or zone[i0, j1, k1]
                    or zone[i1, j1, k1]
                ):
                    if D[x, y, z] < value:
                        D[x, y, z] = value
                    n += 1
        count += n
    return count
