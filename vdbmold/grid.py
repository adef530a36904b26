"""The voxel grid every stage shares: voxel size, origin and shape.

Voxel (i, j, k) has its centre at ``origin + voxel_size * (i, j, k)`` (mm, the input's frame);
arrays on the grid are indexed ``[i, j, k]`` = ``[x, y, z]``. The grid covers the mold's
bounding box: the object's box grown by the silicone thickness, the shell thickness and a
two-voxel pad, so the outer boundary of the silicone and the shell around it fit inside.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import config
from .errors import InputError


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

    def index_to_world(self, ijk) -> np.ndarray:
        """(n, 3) voxel indices (int or fractional) to (n, 3) points, mm."""
        return np.asarray(self.origin) + self.voxel_size * np.asarray(ijk, dtype=np.float64)

    def world_to_index(self, xyz) -> np.ndarray:
        """(n, 3) points, mm, to fractional voxel indices."""
        return (np.asarray(xyz, dtype=np.float64) - np.asarray(self.origin)) / self.voxel_size

    def centers(self) -> tuple:
        """Broadcastable x, y, z coordinate arrays (open mesh grid), mm."""
        return np.meshgrid(self.axis(0), self.axis(1), self.axis(2), indexing="ij", sparse=True)

    def to_dict(self) -> dict:
        return {"voxel_size": self.voxel_size, "shape": list(self.shape), "origin": list(self.origin)}


def grid_for_bounds(bounds, margin: float, voxel_size: float | None = None,
                    resolution: int | None = None, max_voxels: int = config.MAX_GRID_VOXELS) -> Grid:
    """The grid that covers `bounds` grown by `margin` (mm) on every side.

    Either `voxel_size` (mm) or `resolution` (voxels on the longest side of the grown box) sets
    the voxel size; `voxel_size` wins when both are given.
    """
    bounds = np.asarray(bounds, dtype=np.float64)
    if bounds.shape != (2, 3) or not np.all(np.isfinite(bounds)):
        raise InputError(f"bounds must be a finite (2, 3) array, got shape {bounds.shape}")
    if margin < 0:
        raise InputError(f"grid margin must be >= 0 mm, got {margin}")
    lo, hi = bounds[0] - margin, bounds[1] + margin
    extent = hi - lo
    if voxel_size is None:
        if resolution is None:
            resolution = config.DEFAULTS["resolution"]
        if int(resolution) < 8:
            raise InputError(f"resolution must be >= 8 voxels, got {resolution}")
        voxel_size = float(extent.max()) / (int(resolution) - 4)
    voxel_size = float(voxel_size)
    if not np.isfinite(voxel_size) or voxel_size <= 0:
        raise InputError(f"voxel_size must be > 0 mm, got {voxel_size}")
    shape = np.ceil(extent / voxel_size).astype(np.int64) + 5  # two-voxel pad each side
    n = int(np.prod(shape))
    if n > max_voxels:
        suggestion = float(extent.max()) / (round(max_voxels ** (1 / 3)) - 5)
        raise InputError(
            f"a {voxel_size:.3g} mm voxel gives a {shape[0]}x{shape[1]}x{shape[2]} grid "
            f"({n / 1e6:.0f} M voxels), more than the {max_voxels / 1e6:.0f} M allowed; "
            f"use --voxel-size {suggestion:.2g} or larger")
    centre = (lo + hi) / 2
    origin = centre - voxel_size * (shape - 1) / 2
    return Grid(voxel_size, tuple(float(x) for x in origin), tuple(int(x) for x in shape))
