"""Runs along z of a 3-d mask: the compact form the component counters work on."""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA


@njit(**NUMBA)
def z_runs(mask: np.ndarray, value: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The runs of voxels where mask == value along z, row by row (CSR): ptr (nx * ny + 1,), and
    each run's [lo, hi) along z. Row r is (r // ny, r % ny)."""
    nx, ny, nz = mask.shape
    nrows = nx * ny
    ptr = np.zeros(nrows + 1, dtype=np.int64)
    for r in range(nrows):
        i = r // ny
        j = r % ny
        c = 0
        inside = False
        for k in range(nz):
            if mask[i, j, k] == value:
                if not inside:
                    c += 1
                    inside = True
            else:
                inside = False
        ptr[r + 1] = ptr[r] + c
    nruns = ptr[nrows]
    lo = np.empty(nruns, dtype=np.int32)
    hi = np.empty(nruns, dtype=np.int32)
    for r in range(nrows):
        i = r // ny
        j = r % ny
        q = ptr[r]
        inside = False
        for k in range(nz):
            if mask[i, j, k] == value:
                if not inside:
                    lo[q] = k
                    inside = True
            elif inside:
                hi[q] = k
                q += 1
                inside = False
        if inside:
            hi[q] = nz
    return ptr, lo, hi
