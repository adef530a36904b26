"""Exact Euclidean distance transforms on voxel grids, parallel (Felzenszwalb and Huttenlocher,
"Distance Transforms of Sampled Functions", Theory of Computing 8, 2012).

The squared distance to the nearest seed voxel is separable: a scan along z gives each voxel its
distance to the nearest seed in its row; along y and then x, the lower envelope of the parabolas
(q - p)^2 + f(p) of the line's points gives the minimum over the line of what the previous pass
left. Each pass is linear in the line's length, the lines of a pass are independent (numba's
prange over them, on every core), and the nearest seed itself rides along (its flat index), for
nearest-label extensions. scipy's distance_transform_edt, single-threaded, took 20 s on the
knot's 43.5 M-voxel grid at 0.5 mm, and its feature transform three int32 per voxel.
"""

import numpy as np
from numba import njit, prange

from vdbmold.config import NUMBA, NUMBA_PARALLEL

#: The squared distance of a voxel no seed reaches (float32; exact integers stay below 2^24).
FAR = np.float32(1e30)


@njit(**NUMBA)
def _envelope(f, feat, n, v, z, out_f, out_feat, track):
    """One line of the general pass: out_f[q] = min_p (q - p)^2 + f[p] over the points p with a
    finite f (f < FAR / 2), out_feat[q] = feat[p] of that p (when `track`). v (n) and z (n + 1)
    are scratch."""
    k = -1
    for q in range(n):
        fq = f[q]
        if fq >= 5e29:
            continue
        if k < 0:
            k = 0
            v[0] = q
            z[0] = -np.inf
            z[1] = np.inf
            continue
        while True:
            p = v[k]
            s = ((fq + q * q) - (f[p] + p * p)) / (2.0 * (q - p))
            if s <= z[k]:
                k -= 1  # z[0] is -inf: the first parabola is never popped
            else:
                break
        k += 1
        v[k] = q
        z[k] = s
        z[k + 1] = np.inf
    if k < 0:
        for q in range(n):
            out_f[q] = FAR
            if track:
                out_feat[q] = -1
        return
    j = 0
    for q in range(n):
        while z[j + 1] < q:
            j += 1
        p = v[j]
        out_f[q] = (q - p) * (q - p) + f[p]
        if track:
            out_feat[q] = feat[p]


@njit(**NUMBA_PARALLEL)
def _pass(d, feat, track):
    """The general pass along the second axis of d (and feat), in place: for every (i, k), the
    line d[i, :, k] through _envelope, the lines of one i after another, the i in parallel."""
    n0, n1, n2 = d.shape
    for i in prange(n0):
        f = np.empty(n1, dtype=np.float64)
        fe = np.empty(n1, dtype=np.int32)
        of = np.empty(n1, dtype=np.float64)
        ofe = np.empty(n1, dtype=np.int32)
        v = np.empty(n1, dtype=np.int64)
        z = np.empty(n1 + 1, dtype=np.float64)
        for k in range(n2):
            for j in range(n1):
                f[j] = d[i, j, k]
                if track:
                    fe[j] = feat[i, j, k]
            _envelope(f, fe, n1, v, z, of, ofe, track)
            for j in range(n1):
                d[i, j, k] = of[j]
                if track:
                    feat[i, j, k] = ofe[j]


@njit(**NUMBA_PARALLEL)
def _squared(seeds, track):
    """Squared distance (voxels^2, float32) from every voxel to the nearest True voxel of
    `seeds`, and (when `track`) that voxel's flat index (int32; -1 where there is no seed)."""
    nx, ny, nz = seeds.shape
    d = np.empty((nx, ny, nz), dtype=np.float32)
    feat = np.empty((nx, ny, nz) if track else (1, 1, 1), dtype=np.int32)
    # along z: the nearest seed in the row, by a scan each way
    for i in prange(nx):
        for j in range(ny):
            last = -1
            base = (i * ny + j) * nz
            for k in range(nz):
                if seeds[i, j, k]:
                    last = k
                if last >= 0:
                    d[i, j, k] = (k - last) * (k - last)
                    if track:
                        feat[i, j, k] = base + last
                else:
                    d[i, j, k] = FAR
                    if track:
                        feat[i, j, k] = -1
            last = -1
            for k in range(nz - 1, -1, -1):
                if seeds[i, j, k]:
                    last = k
                if last >= 0 and (last - k) * (last - k) < d[i, j, k]:
                    d[i, j, k] = (last - k) * (last - k)
                    if track:
                        feat[i, j, k] = base + last
    # along y, plane by plane; then along x: the same pass on the grid seen as (y, x, z), for
    # each y over consecutive z (so that the cache lines of a column are shared). Both as views
    # of any layout (the identity transpose): _pass is compiled once, not once per layout
    _pass(d.transpose(0, 1, 2), feat.transpose(0, 1, 2), track)
    _pass(d.transpose(1, 0, 2), feat.transpose(1, 0, 2), track)
    return d, feat


@njit(**NUMBA)
def _sqrt_inplace(d, scale):
    flat = d.reshape(-1)
    for q in range(flat.size):
        x = flat[q]
        flat[q] = np.inf if x >= 5e29 else np.sqrt(x) * scale
    return d


def _as_seeds(mask):
    m = np.ascontiguousarray(mask, dtype=bool)
    if m.ndim != 3:
        raise ValueError(f"a 3-D voxel mask is needed, got {m.ndim} dimensions")
    if m.size >= 2**31:
        raise ValueError(f"a grid of {m.size} voxels is too large for int32 voxel indices")
    return m


def distance(mask: np.ndarray, sampling: float = 1.0) -> np.ndarray:
    """scipy.ndimage.distance_transform_edt(mask) as float32: at each True voxel, the distance
    (voxels x `sampling`) to the nearest False voxel; 0 at the False voxels; inf everywhere when
    there is none."""
    m = _as_seeds(mask)
    d, _ = _squared(~m, False)
    return _sqrt_inplace(d, np.float32(sampling))


def nearest(seeds: np.ndarray, sampling: float = 1.0, distances: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
    """The nearest True voxel of `seeds` to every voxel: (distance float32 (voxels x `sampling`)
    or None, flat index int32 into the grid). Where two seeds are equally near, either may be
    the one. Raises ValueError when there is no seed."""
    m = _as_seeds(seeds)
    if not m.any():
        raise ValueError("no seed voxel to measure the distance to")
    d, feat = _squared(m, True)
    if not distances:
        return None, feat
    return _sqrt_inplace(d, np.float32(sampling)), feat
