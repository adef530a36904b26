"""Fields moved between lattices in one pass each: trilinear resampling onto another grid, the
lattice twice as fine, and a coarse field upsampled and blended into a fine one (parts/fields.py)."""

import numpy as np
from numba import njit, prange

from vdbmold.config import NUMBA, NUMBA_PARALLEL


@njit(**NUMBA_PARALLEL)
def resample_trilinear(field: np.ndarray, start: np.ndarray, step: float, shape: np.ndarray) -> np.ndarray:
    """`field` at the points start + step * (i, j, k) of its own index space (a grid of `shape`
    points), by trilinear interpolation, the field extended by its border values beyond it
    (scipy.ndimage.map_coordinates, order 1, mode "nearest"). Returns float32."""
    nx, ny, nz = field.shape
    out = np.empty((shape[0], shape[1], shape[2]), dtype=np.float32)
    for i in prange(shape[0]):
        x = min(max(start[0] + step * i, 0.0), nx - 1.0)
        x0 = min(int(x), nx - 2) if nx > 1 else 0
        tx = x - x0 if nx > 1 else 0.0
        x1 = x0 + 1 if nx > 1 else 0
        for j in range(shape[1]):
            y = min(max(start[1] + step * j, 0.0), ny - 1.0)
            y0 = min(int(y), ny - 2) if ny > 1 else 0
            ty = y - y0 if ny > 1 else 0.0
            y1 = y0 + 1 if ny > 1 else 0
            for k in range(shape[2]):
                z = min(max(start[2] + step * k, 0.0), nz - 1.0)
                z0 = min(int(z), nz - 2) if nz > 1 else 0
                tz = z - z0 if nz > 1 else 0.0
                z1 = z0 + 1 if nz > 1 else 0
                c00 = field[x0, y0, z0] * (1.0 - tz) + field[x0, y0, z1] * tz
                c01 = field[x0, y1, z0] * (1.0 - tz) + field[x0, y1, z1] * tz
                c10 = field[x1, y0, z0] * (1.0 - tz) + field[x1, y0, z1] * tz
                c11 = field[x1, y1, z0] * (1.0 - tz) + field[x1, y1, z1] * tz
                c0 = c00 * (1.0 - ty) + c01 * ty
                c1 = c10 * (1.0 - ty) + c11 * ty
                out[i, j, k] = c0 * (1.0 - tx) + c1 * tx
    return out


@njit(**NUMBA)
def doubled_field(F: np.ndarray) -> np.ndarray:
    """F on the lattice twice as fine (2n - 1 points per axis): the original values at the even
    points, at the others the mean of the two values either side along x, then along y, then
    along z, in float32 (fields.doubled's order, so the values are the same to the bit)."""
    nx, ny, nz = F.shape
    out = np.empty((2 * nx - 1, 2 * ny - 1, 2 * nz - 1), dtype=np.float32)
    half = np.float32(0.5)
    for x in range(2 * nx - 1):
        i0 = x // 2
        i1 = (x + 1) // 2
        for y in range(2 * ny - 1):
            j0 = y // 2
            j1 = (y + 1) // 2
            for z in range(2 * nz - 1):
                k0 = z // 2
                k1 = (z + 1) // 2
                # along x at the four (j, k) corners, then along y, then along z
                v00 = F[i0, j0, k0] if i0 == i1 else half * (F[i0, j0, k0] + F[i1, j0, k0])
                if j0 == j1:
                    w0 = v00
                else:
                    v10 = F[i0, j1, k0] if i0 == i1 else half * (F[i0, j1, k0] + F[i1, j1, k0])
                    w0 = half * (v00 + v10)
                if k0 == k1:
                    out[x, y, z] = w0
                else:
                    v01 = F[i0, j0, k1] if i0 == i1 else half * (F[i0, j0, k1] + F[i1, j0, k1])
                    if j0 == j1:
                        w1 = v01
                    else:
                        v11 = F[i0, j1, k1] if i0 == i1 else half * (F[i0, j1, k1] + F[i1, j1, k1])
                        w1 = half * (v01 + v11)
                    out[x, y, z] = half * (w0 + w1)
    return out


@njit(**NUMBA)
def blend_upsampled(
    G: np.ndarray, coarse: np.ndarray, factor: float, inside: np.ndarray, ph: np.ndarray, keep: float
) -> np.ndarray:
    """Outside `inside`, G blended towards the trilinear interpolation s of `coarse` at
    (i, j, k) / factor: G <- (1 - a) G + a s, a = smoothstep((ph - keep) / keep) (ph the hull's
    distance, so that G stays itself within `keep` of H and becomes s beyond 2 keep). In place;
    one pass, no full-grid temporaries."""
    nx, ny, nz = G.shape
    cx, cy, cz = coarse.shape
    for i in range(nx):
        fx = i / factor
        x0 = min(int(fx), cx - 2)
        tx = fx - x0
        for j in range(ny):
            fy = j / factor
            y0 = min(int(fy), cy - 2)
            ty = fy - y0
            for k in range(nz):
                if inside[i, j, k]:
                    continue
                t = (ph[i, j, k] - keep) / keep
                t = min(max(t, 0.0), 1.0)
                a = t * t * (3.0 - 2.0 * t)
                if a == 0.0:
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
                G[i, j, k] = (1.0 - a) * G[i, j, k] + a * (c0 * (1 - tz) + c1 * tz)
    return G
