"""Kernels of the marching-cubes surfaces (parts/meshes.field_surface) and of the silicone pieces'
doubled fields they mesh (parts/fields.enforce_complex)."""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA


@njit(**NUMBA)
def lift_near_zero(f: np.ndarray, tiny: float) -> int:
    """Every value of `f` strictly between -tiny and tiny set to tiny, in place (a surface through
    a sample makes degenerate faces). Returns how many were set."""
    nx, ny, nz = f.shape
    count = 0
    for i in range(nx):
        n = 0
        for j in range(ny):
            for k in range(nz):
                v = f[i, j, k]
                if v < tiny and v > -tiny:
                    f[i, j, k] = tiny
                    n += 1
        count += n
    return count


@njit(**NUMBA)
def mixed_cubes(f: np.ndarray, mask: np.ndarray) -> int:
    """The cubes of `f` (samples (i..i+1, j..j+1, k..k+1)) with a corner above 0 and one at or
    below it, the cubes marching cubes puts faces in, marked at their upper corner, as
    scikit-image's marching cubes reads its `mask`: mask[i + 1, j + 1, k + 1] (the first row of
    each axis False). Returns how many."""
    nx, ny, nz = f.shape
    count = 0
    for i in range(nx):
        n = 0
        for j in range(ny):
            for k in range(nz):
                if i == 0 or j == 0 or k == 0:
                    mask[i, j, k] = False
                    continue
                pos = 0
                for a in range(2):
                    for b in range(2):
                        for c in range(2):
                            if f[i - a, j - b, k - c] > 0:
                                pos += 1
                m = pos > 0 and pos < 8
                mask[i, j, k] = m
                if m:
                    n += 1
        count += n
    return count


@njit(**NUMBA)
def _complex_row(D, inside, zone, eps, i):
    """complex_signs on the points 2 i and 2 i + 1 of the first axis; returns the sign changes."""
    nx, ny, nz = inside.shape
    n = 0
    for j in range(ny):
        for k in range(nz):
            near = False  # a zone voxel among i .. i + 1: else no cell of this corner touches it
            for dx in range(2):
                for dy in range(2):
                    for dz in range(2):
                        if i + dx < nx and j + dy < ny and k + dz < nz and zone[i + dx, j + dy, k + dz]:
                            near = True
            if not near:
                continue
            for px in range(min(2, nx - i)):
                for py in range(min(2, ny - j)):
                    for pz in range(min(2, nz - k)):
                        touches = False
                        member = True
                        for dx in range(px + 1):
                            for dy in range(py + 1):
                                for dz in range(pz + 1):
                                    if zone[i + dx, j + dy, k + dz]:
                                        touches = True
                                    if not inside[i + dx, j + dy, k + dz]:
                                        member = False
                        if touches:
                            x, y, z = 2 * i + px, 2 * j + py, 2 * k + pz
                            old = D[x, y, z]
                            new = min(old, -eps) if member else max(old, eps)
                            if (new > 0) != (old > 0) or (new < 0) != (old < 0):
                                n += 1
                            D[x, y, z] = new
    return n


@njit(**NUMBA)
def complex_signs(D: np.ndarray, inside: np.ndarray, zone: np.ndarray, eps: float) -> int:
    """The doubled field D (2 n - 1 points per axis of the voxel masks, n per axis) given the
    signs of the voxel complex of `inside` at the points whose cell touches `zone` (in place):
    the point 2 i + p (p 0 or 1 per axis) stands for the cell of the voxels i .. i + p - a voxel,
    a link, a square or a cube -, which touches the zone when one of its voxels is in it, and is
    in the complex when all of them are inside: there D <- min(D, -eps), elsewhere max(D, eps).
    Returns how many points changed sign (parts/fields.enforce_complex)."""
    changed = 0
    for i in range(inside.shape[0]):
        changed += _complex_row(D, inside, zone, eps, i)
    return changed
