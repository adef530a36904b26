"""Gradient noise (Perlin's improved noise, SIGGRAPH 2002) on the points of a grid.

noise(p) for p in R^3: the lattice cell of p, a pseudo-random gradient at each of its eight
corners (one of the 12 cube-edge directions, chosen by a permutation table), the dot products
of those gradients with the offsets from the corners, blended with the quintic fade
6t^5 - 15t^4 + 10t^3. The result is smooth (C2), zero at lattice points, within about
[-1, 1]. The permutation table comes from the caller (a seeded numpy generator), so the noise
is the same on every machine for the same seed.
"""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA

_GRAD = np.array(
    [
        [1, 1, 0],
        [-1, 1, 0],
        [1, -1, 0],
        [-1, -1, 0],
        [1, 0, 1],
        [-1, 0, 1],
        [1, 0, -1],
        [-1, 0, -1],
        [0, 1, 1],
        [0, -1, 1],
        [0, 1, -1],
        [0, -1, -1],
    ],
    dtype=np.float64,
)


@njit(**NUMBA)
def _noise_at(x, y, z, perm, grad):
    """The noise at one point (lattice units)."""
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
    return acc


@njit(**NUMBA)
def perlin_points(points: np.ndarray, perm: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """Noise at points (n, 3) float64 (in lattice units); perm: (512,) int64 (a permutation of
    0..255, twice); grad: (12, 3) float64. Returns (n,) float64."""
    n = points.shape[0]
    out = np.empty(n, dtype=np.float64)
    for t in range(n):
        out[t] = _noise_at(points[t, 0], points[t, 1], points[t, 2], perm, grad)
    return out


@njit(**NUMBA)
def _gradient(g, i, j, k, h):
    """(d g / dx, d g / dy, d g / dz) at voxel (i, j, k): central differences, one-sided at the
    grid's border (np.gradient's), in float64. The three axes written out in one function (a
    helper taking the axis as an argument was compiled once for each literal axis)."""
    nx, ny, nz = g.shape
    iu, idn = min(i + 1, nx - 1), max(i - 1, 0)
    ju, jdn = min(j + 1, ny - 1), max(j - 1, 0)
    ku, kdn = min(k + 1, nz - 1), max(k - 1, 0)
    d0 = (np.float64(g[iu, j, k]) - np.float64(g[idn, j, k])) / ((iu - idn) * h)
    d1 = (np.float64(g[i, ju, k]) - np.float64(g[i, jdn, k])) / ((ju - jdn) * h)
    d2 = (np.float64(g[i, j, ku]) - np.float64(g[i, j, kdn])) / ((ku - kdn) * h)
    return d0, d1, d2


@njit(**NUMBA)
def displace(
    g: np.ndarray,
    w: np.ndarray,
    zone: np.ndarray,
    origin: np.ndarray,
    h: float,
    perm: np.ndarray,
    grad: np.ndarray,
    feature: float,
    sep: np.ndarray,
    amplitude: float,
    safety: float,
    slope: float,
    eps: float,
    out: np.ndarray,
) -> tuple[float, int, int]:
    """The registration noise added to the side field g at the zone's voxels (flat indices), into
    `out` (fields.registration, which says what each step is for): the noise at the voxel's
    centre, an amplitude cut to what the surface's draft margin along `sep` allows (`safety`
    times the margin's tangent over the noise's `slope`), times the weight w; every voxel keeps its
    sign (at least `eps` either side). Returns (the largest displacement, mm; the voxels the sign
    margin clamped; those whose amplitude the draft margin cut below half)."""
    nx, ny, nz = g.shape
    nzone = zone.shape[0]
    nblocks = min(nzone, 1024)
    big = np.zeros(max(nblocks, 1))
    clamped = np.zeros(max(nblocks, 1), dtype=np.int64)
    steep = np.zeros(max(nblocks, 1), dtype=np.int64)
    half_amp = np.float32(0.5 * amplitude)
    for b in range(nblocks):
        for t in range(b * nzone // nblocks, (b + 1) * nzone // nblocks):
            f = zone[t]
            i = f // (ny * nz)
            j = (f // nz) % ny
            k = f % nz
            noise = _noise_at(
                (origin[0] + i * h) / feature, (origin[1] + j * h) / feature, (origin[2] + k * h) / feature, perm, grad
            )
            n0, n1, n2 = _gradient(g, i, j, k, h)
            ln = max(np.sqrt(n0 * n0 + n1 * n1 + n2 * n2), 1e-12)
            margin = min(max((n0 / ln) * sep[0] + (n1 / ln) * sep[1] + (n2 / ln) * sep[2], 0.0), 1.0)
            allowed = margin / np.sqrt(max(1.0 - margin**2, 1e-12)) if margin < 1.0 else np.inf
            wv = w[i, j, k]
            a = min(amplitude, safety * allowed / slope) * wv
            gz = g[i, j, k]
            free = np.float32(gz + a * noise)
            moved = min(free, -eps) if gz < 0 else max(free, eps)
            out[i, j, k] = moved
            big[b] = max(big[b], abs(a * noise))
            if moved != free:
                clamped[b] += 1
            if a < half_amp * wv:
                steep[b] += 1
    return big.max(), clamped.sum(), steep.sum()


def permutation(seed: int) -> np.ndarray:
    """The doubled permutation table for a seed (numpy's PCG64: the same on every machine)."""
    p = np.random.default_rng(int(seed)).permutation(256).astype(np.int64)
    return np.concatenate([p, p])


def perlin(points: np.ndarray, seed: int, feature: float) -> np.ndarray:
    """Noise of feature size `feature` (mm: the lattice spacing) at points (n, 3) mm."""
    pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64) / float(feature))
    return perlin_points(pts, permutation(seed), _GRAD)
