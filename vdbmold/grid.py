"""The voxel grid every stage shares: voxel size, origin and shape.

Voxel (i, j, k) has its centre at ``origin + voxel_size * (i, j, k)`` (mm, the input's frame);
arrays on the grid are indexed ``[i, j, k]`` = ``[x, y, z]``. The grid covers the mold's
bounding box: the object's box grown by the silicone thickness, the shell thickness and a
two-voxel pad, so the outer boundary of the silicone and the shell around it fit inside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vdbmold.errors import InputError


@dataclass(frozen=True)
class Grid:
    """A regular grid of voxel centres.

    Parameters
    ----------
    voxel_size : float, mm
    origin : (3,) float64, mm — centre of voxel (0, 0, 0)
    shape : (3,) int — voxels along x, y, z
    """

    voxel_size: float
    origin: tuple
    shape: tuple

    @property
    def n_voxels(self) -> int:
        return int(np.prod(self.shape))

    def axis(self, a: int) -> np.ndarray:
        """Centres along axis `a`, (shape[a],) float64, mm."""
        return self.origin[a] + self.voxel_size * np.arange(self.shape[a])

    def index_to_world(self, ijk: np.ndarray) -> np.ndarray:
        """(n, 3) voxel indices (int or fractional) to (n, 3) points, mm."""
        return np.asarray(self.origin) + self.voxel_size * np.asarray(ijk, dtype=np.float64)

    def world_to_index(self, xyz: np.ndarray) -> np.ndarray:
        """(n, 3) points, mm, to fractional voxel indices."""
        return (np.asarray(xyz, dtype=np.float64) - np.asarray(self.origin)) / self.voxel_size

    def centers(self) -> tuple:
        """Broadcastable x, y, z coordinate arrays (open mesh grid), mm."""
        return np.meshgrid(self.axis(0), self.axis(1), self.axis(2), indexing="ij", sparse=True)

    def to_dict(self) -> dict:
        return {"voxel_size": self.voxel_size, "shape": list(self.shape), "origin": list(self.origin)}


#: The most voxels a grid may have: the kernels index voxels with int32 (escape.Escape.parent
#: holds flat grid indices). Memory, not this, is the practical limit (memory.py, --max-memory).
MAX_INDEXABLE_VOXELS = 2**31 - 1


def grid_extent(bounds: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the box `bounds` grown by `margin` (mm) on every side; checks both."""
    bounds = np.asarray(bounds, dtype=np.float64)
    if bounds.shape != (2, 3) or not np.all(np.isfinite(bounds)):
        raise InputError(f"bounds must be a finite (2, 3) array, got shape {bounds.shape}")
    if margin < 0:
        raise InputError(f"grid margin must be >= 0 mm, got {margin}")
    return bounds[0] - margin, bounds[1] + margin


def grid_shape(extent: np.ndarray, voxel_size: float) -> tuple[int, int, int]:
    """Voxels along x, y, z of the grid over a box of `extent` (3,) mm: the box plus a two-voxel pad
    each side. Python ints (no overflow, however small the voxel)."""
    counts = [float(e) / voxel_size for e in extent]
    if not all(math.isfinite(c) for c in counts):
        raise InputError(f"a {voxel_size:.3g} mm voxel gives a grid too large to count; use a larger --voxel-size")
    return tuple(int(math.ceil(c)) + 5 for c in counts)


def grid_for_bounds(
    bounds: np.ndarray, margin: float, voxel_size: float | None = None, resolution: int | None = None
) -> Grid:
    """The grid that covers `bounds` grown by `margin` (mm) on every side.

    Either `voxel_size` (mm) or `resolution` (voxels on the longest side of the grown box) sets
    the voxel size; `voxel_size` wins when both are given, and one of them must be. Whether its
    arrays fit in memory is memory.py's question (asked by the pipeline before any is
    allocated); here only grids the kernels cannot index (MAX_INDEXABLE_VOXELS) are refused.
    """
    lo, hi = grid_extent(bounds, margin)
    extent = hi - lo
    if voxel_size is None:
        if resolution is None:
            raise InputError("give a voxel size or a resolution for the grid")
        if int(resolution) < 8:
            raise InputError(f"resolution must be >= 8 voxels, got {resolution}")
        voxel_size = float(extent.max()) / (int(resolution) - 4)
    voxel_size = float(voxel_size)
    if not np.isfinite(voxel_size) or voxel_size <= 0:
        raise InputError(f"voxel_size must be > 0 mm, got {voxel_size}")
    shape = grid_shape(extent, voxel_size)
    n = math.prod(shape)
    if n > MAX_INDEXABLE_VOXELS:
        raise InputError(
            f"a {voxel_size:.3g} mm voxel gives a {shape[0]}x{shape[1]}x{shape[2]} grid ({n:.3g} voxels), more "
            f"than the {MAX_INDEXABLE_VOXELS:.3g} the kernels can index; use a larger --voxel-size"
        )
    centre = (lo + hi) / 2
    origin = centre - voxel_size * (np.asarray(shape, dtype=np.float64) - 1) / 2
    return Grid(voxel_size, tuple(float(x) for x in origin), tuple(int(x) for x in shape))


def mask_box(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Index box (lo, hi) of a 3D mask's True voxels, (3,) int64 each (hi exclusive), or None when
    there are none. From the mask's projections onto the axes (three reductions), not from the
    indices of every True voxel: `np.argwhere` of a silicone piece at 0.5 mm makes a 170 MB
    index array to take its minimum and maximum."""
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 3:
        raise InputError(f"mask must be a 3-d array, got {mask.ndim} dimension(s)")
    lo = np.zeros(3, dtype=np.int64)
    hi = np.zeros(3, dtype=np.int64)
    for a in range(3):
        hit = np.flatnonzero(mask.any(axis=tuple(b for b in range(3) if b != a)))
        if len(hit) == 0:
            return None
        lo[a], hi[a] = hit[0], hit[-1] + 1
    return lo, hi
