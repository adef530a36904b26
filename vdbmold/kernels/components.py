"""6-connected components of a voxel mask, from its runs along z (runs.z_runs) joined by
union-find: how many there are, and the enclosed regions that hold seeds (the parts' container
checks). Memory goes with the runs, not the voxels."""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA
from vdbmold.kernels.runs import z_runs
from vdbmold.kernels.unionfind import find as _find
from vdbmold.kernels.unionfind import union as _union


@njit(**NUMBA)
def joined_runs(mask: np.ndarray, value: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The runs along z of the voxels where mask == value (runs.z_runs: ptr, lo, hi), each joined
    (union-find) to the runs it overlaps in the rows before it along x and along y: `parent`, whose
    roots are the 6-connected components."""
    nx, ny, nz = mask.shape
    nrows = nx * ny
    ptr, lo, hi = z_runs(mask, value)
    parent = np.arange(ptr[nrows])
    for r in range(nrows):
        i = r // ny
        j = r % ny
        for other in range(2):
            if other == 0:
                if i == 0:
                    continue
                o = r - ny
            else:
                if j == 0:
                    continue
                o = r - 1
            a, a_end = ptr[r], ptr[r + 1]
            b, b_end = ptr[o], ptr[o + 1]
            while a < a_end and b < b_end:
                if lo[a] < hi[b] and lo[b] < hi[a]:
                    _union(parent, a, b)
                if hi[a] < hi[b]:
                    a += 1
                else:
                    b += 1
    return ptr, lo, hi, parent


@njit(**NUMBA)
def count_components(mask: np.ndarray) -> int:
    """The number of 6-connected components of the True voxels of `mask` (nx, ny, nz), from its
    runs along z: each run is joined (union-find) to the runs it overlaps in the rows before it
    along x and along y. Memory goes with the runs, not the voxels (scipy's int32 labels of a
    piece's doubled lattice at 0.5 mm are a gigabyte), and the voxels are read once, in order."""
    ptr, lo, hi, parent = joined_runs(mask, np.bool_(True))
    nruns = len(parent)
    n = 0
    for q in range(nruns):
        if _find(parent, q) == q:
            n += 1
    return n


@njit(**NUMBA)
def seeded_mask(solid: np.ndarray, seeds: np.ndarray, at: np.ndarray, min_size: int) -> tuple[np.ndarray, np.ndarray]:
    """The regions of the voxels not in `solid` (6-connected) that hold a voxel of `seeds` (a
    bool mask over a box of the grid, its voxel 0 at the grid's voxel `at` (3,) int64: a piece's
    box, not a whole grid of it), do not reach the grid's border and have at least `min_size`
    voxels. From the
    runs of the free voxels along z: each run joined (union-find) to those it overlaps in the
    rows before it along x and y, a region open where one of its runs lies on the grid's border,
    seeded where one holds a seed. The voxels are read twice, in order (a breadth-first walk from
    every seed: 12 s of the parts' checks' 49 on the knot at 0.5 mm); memory goes with
    the runs and the output, a byte a voxel (int32 labels: four).
    Returns (mask (nx, ny, nz) bool; sizes (n + 1,) int64, sizes[c] the voxels of the c-th
    enclosed seeded region, whatever its size; sizes[0] = 0)."""
    nx, ny, nz = solid.shape
    nrows = nx * ny
    ptr, lo, hi, parent = joined_runs(solid, np.bool_(False))
    nruns = len(parent)
    is_open = np.zeros(nruns, dtype=np.bool_)
    seeded = np.zeros(nruns, dtype=np.bool_)
    size = np.zeros(nruns, dtype=np.int64)
    root = np.empty(nruns, dtype=np.int64)
    si, sj, sk = at[0], at[1], at[2]
    bx, by, bz = seeds.shape
    for r in range(nrows):
        i = r // ny
        j = r % ny
        edge_row = i == 0 or j == 0 or i == nx - 1 or j == ny - 1
        in_box = si <= i < si + bx and sj <= j < sj + by
        for q in range(ptr[r], ptr[r + 1]):
            c = _find(parent, q)
            root[q] = c
            if edge_row or lo[q] == 0 or hi[q] == nz:
                is_open[c] = True
            size[c] += hi[q] - lo[q]
            if in_box and not seeded[c]:
                for k in range(max(lo[q], sk), min(hi[q], sk + bz)):
                    if seeds[i - si, j - sj, k - sk]:
                        seeded[c] = True
                        break
    ident = np.zeros(nruns, dtype=np.int32)
    sizes = np.zeros(nruns + 1, dtype=np.int64)
    n = 0
    for q in range(nruns):
        if root[q] == q and seeded[q] and not is_open[q]:
            n += 1
            ident[q] = n
            sizes[n] = size[q]
    sizes = sizes[: n + 1]
    mask = np.zeros((nx, ny, nz), dtype=np.bool_)
    for r in range(nrows):
        i = r // ny
        j = r % ny
        for q in range(ptr[r], ptr[r + 1]):
            v = ident[root[q]]
            if v > 0 and sizes[v] >= min_size:
                for k in range(lo[q], hi[q]):
                    mask[i, j, k] = True
    return mask, sizes
