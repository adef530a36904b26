"""Stage 1b: the object as a signed distance field phi_M on the grid (mm, negative inside).

Method
------
1. Distances near the surface: OpenVDB's mesh-to-level-set gives the exact distance to the
   closest triangle in a narrow band (VDB_HALF_WIDTH voxels).
2. Inside or outside: ray-stab winding numbers along x, y and z with a majority vote
   (kernels/solid.py). They are exact at voxel centres for a closed mesh, and survive the
   cracks, overlapping shells and non-manifold pieces of a repaired scan. OpenVDB's own sign
   is not used: on closed meshes it is wrong in walls thinner than its band (measured: 30-310
   voxels on fertility, armadillo and the goblet at 128 voxels across, every one confirmed
   wrong by exact generalized winding numbers); its error count is reported for clean meshes.
3. Through the whole grid: the closest point on the surface of every seed voxel (|phi| below
   EXTENSION_SEED_BAND voxels, within two voxels of a sign change) is p = x - phi * grad(phi);
   every voxel then takes the closest point of its nearest seed (Euclidean feature transform,
   scipy), and EXTENSION_PASSES passes over the 6 face neighbours let it take a neighbour's
   closest point when that one is nearer (kernels/solid.py, `refine_nearest`). This is the
   closest-point extension of a level set: exact next to the surface, within a third of a voxel
   far from it (tests/test_solid.py measures it against analytic distances on a sphere, a
   torus and a box).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from . import config, vdb
from .errors import StageError
from .grid import Grid
from .kernels.solid import RAY_JITTER, refine_nearest, winding_along_axis


def winding_inside(vertices, faces, grid: Grid, votes_needed: int = 2) -> np.ndarray:
    """Voxel centres inside the mesh by ray-stab winding numbers, voted over x, y, z.

    Returns an (nx, ny, nz) bool array: inside where at least `votes_needed` of the three
    axes give a non-zero winding number.
    """
    tri = grid.world_to_index(np.asarray(vertices, dtype=np.float64))[np.asarray(faces)]
    tri = np.ascontiguousarray(tri)
    shape = np.asarray(grid.shape, dtype=np.int64)
    votes = np.zeros(grid.shape, dtype=np.int8)
    for axis in range(3):
        w = winding_along_axis(tri, axis, shape, RAY_JITTER[0], RAY_JITTER[1])
        votes += (w != 0)
        del w
    return votes >= votes_needed


def gradient_at(field: np.ndarray, idx: np.ndarray, h: float) -> np.ndarray:
    """Unit gradient of `field` at voxels `idx` (n, 3) by central differences (one-sided at
    the grid border); zero where the difference vanishes. (n, 3) float64."""
    shape = field.shape
    grad = np.empty((len(idx), 3), dtype=np.float64)
    for a in range(3):
        up = idx.copy()
        dn = idx.copy()
        up[:, a] = np.minimum(up[:, a] + 1, shape[a] - 1)
        dn[:, a] = np.maximum(dn[:, a] - 1, 0)
        span = (up[:, a] - dn[:, a]).astype(np.float64) * h
        grad[:, a] = (field[tuple(up.T)].astype(np.float64) - field[tuple(dn.T)]) / np.maximum(span, h)
    norm = np.linalg.norm(grad, axis=1)
    ok = norm > 1e-12
    grad[ok] /= norm[ok, None]
    grad[~ok] = 0.0
    return grad


def extend_distance(band: np.ndarray, inside: np.ndarray, grid: Grid) -> np.ndarray:
    """Signed distance through the whole grid from narrow-band distances and a sign.

    band : (nx, ny, nz) float32, mm — |band| is the distance to the surface near it
    inside : (nx, ny, nz) bool
    Returns (nx, ny, nz) float32, mm, negative inside.
    """
    h = grid.voxel_size
    mag = np.abs(band)
    # seeds: band voxels within one voxel (26-neighbourhood) of a sign change; a surface
    # without a sign change across it (a dropped crumb, an inner face) seeds nothing.
    # (a 5^3 window holding both signs: within two voxels of a sign change; separable filters)
    u8 = inside.view(np.uint8)
    near = ndimage.maximum_filter(u8, 5) != ndimage.minimum_filter(u8, 5)
    seeds = near & (mag < config.EXTENSION_SEED_BAND * h)
    if not seeds.any():
        raise StageError("the surface passes between no two voxel centres at this voxel size; "
                         "use a smaller --voxel-size")
    signed = np.where(inside, -mag, mag)
    si = np.nonzero(seeds)
    idx = np.stack(si, axis=1)
    grad = gradient_at(signed, idx, h)
    x = grid.index_to_world(idx)
    cp = x - signed[si][:, None].astype(np.float64) * grad
    # Every voxel: the nearest seed (feature transform), then the distance to its closest point.
    seed_id = np.full(grid.shape, -1, dtype=np.int32)
    seed_id[si] = np.arange(len(idx), dtype=np.int32)
    nearest = ndimage.distance_transform_edt(~seeds, return_distances=False, return_indices=True)
    nid = seed_id[nearest[0], nearest[1], nearest[2]]
    del nearest, seed_id
    origin = np.asarray(grid.origin, dtype=np.float64)
    for _ in range(config.EXTENSION_PASSES):
        nid, out = refine_nearest(nid, cp, origin, h)
    del nid
    out[si] = mag[si]
    np.negative(out, out=out, where=inside)
    return out


def solidify(vertices, faces, grid: Grid, clean: bool, debris: float = config.DEFAULTS["debris"]):
    """phi_M on `grid` and a report of how its sign was found.

    Returns (sdf (nx, ny, nz) float32 mm, report dict).
    """
    band = vdb.mesh_to_level_set(vertices, faces, grid, config.VDB_HALF_WIDTH)
    inside = winding_inside(vertices, faces, grid)
    report = {"sign": "winding numbers"}
    if clean:
        # OpenVDB's own sign, for the record: on closed meshes it goes wrong in walls thinner
        # than its band (checked against exact generalized winding numbers in the tests).
        # Centres within 5 % of a voxel of the surface may go either way and do not count.
        off = (band < 0) != inside
        off &= np.abs(band) >= 0.05 * grid.voxel_size
        report["openvdb_sign_errors"] = int(off.sum())
        del off
    # solid parts smaller than the debris threshold (crumbs of a repaired scan) are dropped
    labels, n = ndimage.label(inside)
    if n == 0:
        raise StageError(
            f"no voxel centre lies inside the object at {grid.voxel_size:.3g} mm voxels: it is "
            f"thinner than a voxel, or its surface is open; use a smaller --voxel-size "
            f"(e.g. {grid.voxel_size / 4:.2g}) or close the surface")
    sizes = np.bincount(labels.ravel())[1:]
    crumbs = sizes < debris * sizes.max()
    report["solid_parts"] = int(n - crumbs.sum())
    if crumbs.any():
        inside = inside & ~np.isin(labels, np.nonzero(crumbs)[0] + 1)
        report["dropped_crumbs"] = int(crumbs.sum())
    del labels
    sdf = extend_distance(band, inside, grid)
    report["volume_mm3"] = float(inside.sum() * grid.voxel_size ** 3)
    return sdf, report
