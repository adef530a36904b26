"""Kernels of the fabrication stage (vdbmold/parts)."""

import numpy as np
from numba import njit, prange

from ..config import NUMBA_PARALLEL


@njit(**NUMBA_PARALLEL)
def planes_max(origin, h, shape, normals, offsets):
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


@njit(**NUMBA_PARALLEL)
def upsample_where(coarse, factor, mask, out):
    """out[i, j, k] = trilinear interpolation of `coarse` at (i, j, k) / factor wherever
    mask[i, j, k]; elsewhere out is left as it is."""
    nx, ny, nz = out.shape
    cx, cy, cz = coarse.shape
    for i in prange(nx):
        fx = i / factor
        x0 = min(int(fx), cx - 2)
        tx = fx - x0
        for j in range(ny):
            fy = j / factor
            y0 = min(int(fy), cy - 2)
            ty = fy - y0
            for k in range(nz):
                if not mask[i, j, k]:
                    continue
                fz = k / factor
                z0 = min(int(fz), cz - 2)
                tz = fz - z0
                c00 = coarse[x0, y0, z0] * (1 - tx) + coarse[x0 + 1, y0, z0] * tx
                c10 = coarse[x0, y0 + 1, z0] * (1 - tx) + coarse[x0 + 1, y0 + 1, z0] * tx
                c01 = coarse[x0, y0, z0 + 1] * (1 - tx) + coarse[x0 + 1, y0, z0 + 1] * tx
                c11 = coarse[x0, y0 + 1, z0 + 1] * (1 - tx) + coarse[x0 + 1, y0 + 1, z0 + 1] * tx
                c0 = c00 * (1 - ty) + c10 * ty
                c1 = c01 * (1 - ty) + c11 * ty
                out[i, j, k] = c0 * (1 - tz) + c1 * tz
    return out
