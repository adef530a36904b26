"""Ray-stab winding numbers on a voxel grid.

For one axis a, every grid line parallel to a (through voxel centres) is a ray from -inf. Each
triangle the ray crosses adds +1 (entering: normal against the ray) or -1 (leaving) to the
winding number of every voxel past the crossing. A voxel is inside along that axis when its
winding number is non-zero (the non-zero rule: overlapping shells give a union, a component
with all its faces flipped still counts as solid). Voting over the three axes makes the sign
survive small holes and cracks: a ray that slips through a hole spoils one axis, not three.

The crossings are written as +-1 into a delta array at the first voxel past the crossing and
summed along the axis, so no per-ray sorting is needed: O(triangles + voxels) per axis.
Rays are shifted by a tiny irrational offset so that no ray hits a shared edge or vertex
exactly (each crossing is then counted once).
"""

import numpy as np
from numba import njit, prange

from vdbmold.config import NUMBA, NUMBA_PARALLEL

RAY_JITTER = (1.234567e-5, 2.345678e-5)


@njit(**NUMBA)
def winding_along_axis(
    tri_idx: np.ndarray, axis: int, shape: np.ndarray, jitter_u: float, jitter_v: float
) -> np.ndarray:
    """Winding numbers along `axis` for triangles given in voxel index space.

    tri_idx : (m, 3, 3) float64 — triangle vertices in fractional voxel indices
    axis : int 0, 1 or 2
    shape : (3,) int64
    Returns an (nx, ny, nz) int16 array of winding numbers.
    """
    u_ax = (axis + 1) % 3
    v_ax = (axis + 2) % 3
    nw = shape[axis]
    nu = shape[u_ax]
    nv = shape[v_ax]
    delta = np.zeros((shape[0], shape[1], shape[2]), dtype=np.int16)
    for t in range(tri_idx.shape[0]):
        au = tri_idx[t, 0, u_ax]
        av = tri_idx[t, 0, v_ax]
        aw = tri_idx[t, 0, axis]
        bu = tri_idx[t, 1, u_ax]
        bv = tri_idx[t, 1, v_ax]
        bw = tri_idx[t, 1, axis]
        cu = tri_idx[t, 2, u_ax]
        cv = tri_idx[t, 2, v_ax]
        cw = tri_idx[t, 2, axis]
        area2 = (bu - au) * (cv - av) - (bv - av) * (cu - au)
        if area2 == 0.0:
            continue
        # positive area2: the normal has a positive `axis` component -> the ray leaves.
        step = -1 if area2 > 0.0 else 1
        umin = min(au, bu, cu) - jitter_u
        umax = max(au, bu, cu) - jitter_u
        vmin = min(av, bv, cv) - jitter_v
        vmax = max(av, bv, cv) - jitter_v
        i0 = max(int(np.ceil(umin)), 0)
        i1 = min(int(np.floor(umax)), nu - 1)
        j0 = max(int(np.ceil(vmin)), 0)
        j1 = min(int(np.floor(vmax)), nv - 1)
        for i in range(i0, i1 + 1):
            pu = i + jitter_u
            for j in range(j0, j1 + 1):
                pv = j + jitter_v
                w0 = (bu - au) * (pv - av) - (bv - av) * (pu - au)
                w1 = (cu - bu) * (pv - bv) - (cv - bv) * (pu - bu)
                w2 = (au - cu) * (pv - cv) - (av - cv) * (pu - cu)
                if area2 > 0.0:
                    if w0 <= 0.0 or w1 <= 0.0 or w2 <= 0.0:
                        continue
                else:
                    if w0 >= 0.0 or w1 >= 0.0 or w2 >= 0.0:
                        continue
                # barycentric depth of the crossing
                depth = (w1 * aw + w2 * bw + w0 * cw) / area2
                k = int(np.ceil(depth))
                if k < 0:
                    k = 0
                if k >= nw:
                    continue
                if axis == 0:
                    delta[k, i, j] += step
                elif axis == 1:
                    delta[j, k, i] += step
                else:
                    delta[i, j, k] += step
    # prefix sums along the axis
    if axis == 0:
        for a in range(1, shape[0]):
            for b in range(shape[1]):
                for c in range(shape[2]):
                    delta[a, b, c] += delta[a - 1, b, c]
    elif axis == 1:
        for a in range(shape[0]):
            for b in range(1, shape[1]):
                for c in range(shape[2]):
                    delta[a, b, c] += delta[a, b - 1, c]
    else:
        for a in range(shape[0]):
            for b in range(shape[1]):
                for c in range(1, shape[2]):
                    delta[a, b, c] += delta[a, b, c - 1]
    return delta


@njit(**NUMBA_PARALLEL)
def refine_nearest(nid: np.ndarray, cp: np.ndarray, origin: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """One pass of closest-point propagation.

    nid : (nx, ny, nz) int32 — per voxel, the seed whose surface point is its current guess
    cp : (s, 3) float64 — the surface point of each seed, mm
    Each voxel takes, among its own guess and the guesses of its 6 face neighbours, the surface
    point closest to its centre (three such passes match two over 26 neighbours in accuracy,
    at 40 % of the cost). Returns (new nid, distance float32 mm).
    """
    nx, ny, nz = nid.shape
    out_id = np.empty_like(nid)
    out_d = np.empty((nx, ny, nz), dtype=np.float32)
    for i in prange(nx):
        x = origin[0] + h * i
        for j in range(ny):
            y = origin[1] + h * j
            for k in range(nz):
                z = origin[2] + h * k
                best = nid[i, j, k]
                dx = x - cp[best, 0]
                dy = y - cp[best, 1]
                dz = z - cp[best, 2]
                bd = dx * dx + dy * dy + dz * dz
                for o in range(6):
                    a = i + (o == 0) - (o == 1)
                    b = j + (o == 2) - (o == 3)
                    c = k + (o == 4) - (o == 5)
                    if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                        continue
                    s = nid[a, b, c]
                    if s == best:
                        continue
                    dx = x - cp[s, 0]
                    dy = y - cp[s, 1]
                    dz = z - cp[s, 2]
                    d = dx * dx + dy * dy + dz * dz
                    if d < bd:
                        bd = d
                        best = s
                out_id[i, j, k] = best
                out_d[i, j, k] = np.sqrt(bd)
    return out_id, out_d


@njit(**NUMBA)
def seeds_near_sign_change(inside: np.ndarray, mag: np.ndarray, below: float, reach: int) -> np.ndarray:
    """The extension's seeds (solid.extend_distance): voxels with mag < below whose window of
    (2 reach + 1)^3 voxels, clipped to the grid, holds both an inside and an outside voxel (the
    maximum and minimum filters of `inside` differ there; scipy's reflected border gives the
    clipped window). Only the voxels below the threshold read their window (a band round the
    surface), instead of two filters over the whole grid. Returns bool (nx, ny, nz)."""
    nx, ny, nz = inside.shape
    out = np.zeros((nx, ny, nz), dtype=np.bool_)
    for i in range(nx):
        i0 = max(i - reach, 0)
        i1 = min(i + reach + 1, nx)
        for j in range(ny):
            j0 = max(j - reach, 0)
            j1 = min(j + reach + 1, ny)
            for k in range(nz):
                if not mag[i, j, k] < below:
                    continue
                k0 = max(k - reach, 0)
                k1 = min(k + reach + 1, nz)
                first = inside[i, j, k]
                found = False
                for a in range(i0, i1):
                    for b in range(j0, j1):
                        for c in range(k0, k1):
                            if inside[a, b, c] != first:
                                found = True
                                break
                        if found:
                            break
                    if found:
                        break
                out[i, j, k] = found
    return out
