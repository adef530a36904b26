"""Gradient noise (Perlin's improved noise, SIGGRAPH 2002) on the points of a grid.

noise(p) for p in R^3: the lattice cell of p, a pseudo-random gradient at each of its eight
corners (one of the 12 cube-edge directions, chosen by a permutation table), the dot products
of those gradients with the offsets from the corners, blended with the quintic fade
6t^5 - 15t^4 + 10t^3. The result is smooth (C2), zero at lattice points, within about
[-1, 1]. The permutation table comes from the caller (a seeded numpy generator), so the noise
is the same on every machine for the same seed.
"""

import numpy as np
from numba import njit, prange

from ..config import NUMBA_PARALLEL

_GRAD = np.array([[1, 1, 0], [-1, 1, 0], [1, -1, 0], [-1, -1, 0], [1, 0, 1], [-1, 0, 1], [1, 0, -1],
                  [-1, 0, -1], [0, 1, 1], [0, -1, 1], [0, 1, -1], [0, -1, -1]], dtype=np.float64)


@njit(**NUMBA_PARALLEL)
def perlin_points(points, perm, grad):
    """Noise at points (n, 3) float64 (in lattice units); perm: (512,) int64 (a permutation of
    0..255, twice); grad: (12, 3) float64. Returns (n,) float64."""
    n = points.shape[0]
    out = np.empty(n, dtype=np.float64)
    for t in prange(n):
        x, y, z = points[t, 0], points[t, 1], points[t, 2]
        fx, fy, fz = np.floor(x), np.floor(y), np.floor(z)
        X, Y, Z = int(fx) & 255, int(fy) & 255, int(fz) & 255
        x -= fx
        y -= fy
        z -= fz
        u = x * x * x * (x * (x * 6.0 - 15.0) + 10.0)
        v = y * y * y * (y * (y * 6.0 - 15.0) + 10.0)
        w = z * z * z * (z * (z * 6.0 - 15.0) + 10.0)
        acc = 0.0
        for c in range(8):
            dx, dy, dz = c & 1, (c >> 1) & 1, (c >> 2) & 1
            hsh = perm[perm[perm[X + dx] + Y + dy] + Z + dz] % 12
            g = grad[hsh, 0] * (x - dx) + grad[hsh, 1] * (y - dy) + grad[hsh, 2] * (z - dz)
            wx = u if dx else 1.0 - u
            wy = v if dy else 1.0 - v
            wz = w if dz else 1.0 - w
            acc += wx * wy * wz * g
        out[t] = acc
    return out


def permutation(seed: int) -> np.ndarray:
    """The doubled permutation table for a seed (numpy's PCG64: the same on every machine)."""
    p = np.random.default_rng(int(seed)).permutation(256).astype(np.int64)
    return np.concatenate([p, p])


def perlin(points, seed: int, feature: float) -> np.ndarray:
    """Noise of feature size `feature` (mm: the lattice spacing) at points (n, 3) mm."""
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64) / float(feature))
    return perlin_points(pts, permutation(seed), _GRAD)
