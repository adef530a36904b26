"""Checks on the parts themselves (not only on the voxels): what a slicer and a mold maker need.

- Every part: closed, manifold, oriented outward, positive volume, one body (meshes.counts).
- Each silicone piece as it is cast: one body with Euler characteristic 2, i.e. a ball's
  surface, slits and registration noise included, with its channels plugged (with them open,
  each channel through the piece is one straight bore and adds one handle, which is counted:
  the resin in it is a sprue that is cut before demoulding).
- No overlaps: the intersection volume of the pieces with each other, with the object and
  with the shells (exact booleans) below OVERLAP_TOLERANCE of the piece's volume; the pieces,
  the object and the slits and channels fill H (volume within FILL_TOLERANCE).
- Containers: shell k + metamold k, voxelised (ray-stab winding numbers) with their pins in
  and their silicone holes plugged, enclose one cavity that matches piece k voxel for voxel
  (up to CONTAINER_TOLERANCE of its volume); with the silicone pour hole open it reaches the
  outside. The final mold (both shells, both pieces) with the resin channels plugged encloses
  the object's cavity, and with them open the cavity reaches the outside.
- Walls: the local thickness of each part from rays cast inward from its surface (manifold3d),
  against the minimums in config.
- Fidelity of the cavity: the distance from the input surface to the pieces' inner faces
  (samples of the input's triangles, away from slits and channels), from each piece's signed
  distance (OpenVDB, exact at voxel centres, interpolated).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .. import config, vdb
from ..grid import Grid
from ..solid import winding_inside
from .meshes import TriMesh, counts


def part_problems(mesh: TriMesh, silicone: bool = False):
    """(MeshCounts, list of problems) of one part."""
    c = counts(mesh)
    bad = []
    if not c.closed:
        bad.append("not closed")
    if c.closed and not c.manifold:
        bad.append("not manifold")
    if c.closed and not c.oriented:
        bad.append("not oriented outward")
    if c.volume <= 0:
        bad.append("no positive volume")
    if c.bodies != 1:
        bad.append(f"{c.bodies} bodies")
    return c, bad


def voxelize(mesh: TriMesh, grid: Grid) -> np.ndarray:
    """Voxel centres inside a closed mesh (winding numbers, two of three axes)."""
    if len(mesh.faces) == 0:
        return np.zeros(grid.shape, dtype=bool)
    return winding_inside(mesh.vertices, mesh.faces, grid)


def check_grid(meshes, voxel: float) -> Grid:
    """A grid over the meshes' common bounding box, two voxels of margin."""
    lo = np.min([m.vertices.min(axis=0) for m in meshes if len(m.vertices)], axis=0) - 2 * voxel
    hi = np.max([m.vertices.max(axis=0) for m in meshes if len(m.vertices)], axis=0) + 2 * voxel
    shape = np.ceil((hi - lo) / voxel).astype(np.int64) + 1
    return Grid(float(voxel), tuple(float(x) for x in lo), tuple(int(x) for x in shape))


def enclosed(solid: np.ndarray) -> np.ndarray:
    """Voxels not in `solid` that the outside (the grid's border) cannot reach (6-connected)."""
    lab, n = ndimage.label(~solid)
    border = np.unique(np.concatenate([lab[[0, -1]].ravel(), lab[:, [0, -1]].ravel(), lab[:, :, [0, -1]].ravel()]))
    return (lab > 0) & ~np.isin(lab, border)


def container(walls, plugs, open_holes, piece: TriMesh, grid: Grid) -> dict:
    """Does walls + plugs enclose exactly `piece`; and does the cavity reach the outside once the
    holes in `open_holes` (meshes of the pour hole) are opened (removed from the plugs)?"""
    solid = np.zeros(grid.shape, dtype=bool)
    for m in walls:
        solid |= voxelize(m, grid)
    plugged = solid.copy()
    for m in plugs:
        plugged |= voxelize(m, grid)
    cav = enclosed(plugged)
    want = voxelize(piece, grid)
    sym = int((cav ^ want).sum())
    lab, ncav = ndimage.label(cav)
    opened = plugged.copy()
    for m in open_holes:
        opened &= ~voxelize(m, grid)
    still = enclosed(opened)
    reach = int((want & ~still).sum()) > 0.99 * int(want.sum()) if want.any() else False
    h3 = grid.voxel_size ** 3
    return {"cavity_cm3": round(cav.sum() * h3 / 1000, 3), "piece_cm3": round(want.sum() * h3 / 1000, 3),
            "mismatch_share": round(sym / max(int(want.sum()), 1), 4), "cavities": int(ncav),
            "open_through_pour_hole": bool(reach), "voxel_mm": grid.voxel_size}


def assembly(walls, plugs, object_mesh: TriMesh, grid: Grid) -> dict:
    """The final mold: the object's cavity is enclosed with the resin channels plugged, and
    reaches the outside with them open."""
    solid = np.zeros(grid.shape, dtype=bool)
    for m in walls:
        solid |= voxelize(m, grid)
    obj = voxelize(object_mesh, grid)
    obj = ndimage.binary_erosion(obj)  # its interior, clear of the walls' voxelisation
    plugged = solid.copy()
    for m in plugs:
        plugged |= voxelize(m, grid)
    cav_plugged = enclosed(plugged)
    cav_open = enclosed(solid)
    n_obj = max(int(obj.sum()), 1)
    h3 = grid.voxel_size ** 3
    return {"enclosed_when_plugged": bool((obj & cav_plugged).sum() >= 0.99 * n_obj),
            "open_through_pour_hole": bool((obj & cav_open).sum() <= 0.01 * n_obj),
            "cavity_cm3": round(cav_plugged.sum() * h3 / 1000, 3),
            "object_cm3": round(object_mesh.volume() / 1000, 3), "voxel_mm": grid.voxel_size}


def thickness(manifold, mesh: TriMesh, samples: int, seed: int = 0):
    """Local thickness at sample points of the surface: the distance along the inward normal to
    the opposite side. Returns (thickness (s,), points (s, 3)), mm."""
    a = mesh.face_areas()
    if len(a) == 0 or a.sum() <= 0:
        return np.zeros(0), np.zeros((0, 3))
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(a), size=min(samples, len(a)), replace=False, p=a / a.sum())
    pick.sort()
    n = mesh.face_normals()[pick]
    c = mesh.vertices[mesh.faces[pick]].mean(axis=1)
    span = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    out = np.full(len(pick), np.nan)
    for i, (p, d) in enumerate(zip(c, n)):
        o = p - 1e-4 * d
        hits = manifold.ray_cast(o.tolist(), (o - span * d).tolist())
        for hit in hits:  # distances are fractions of the segment
            if hit.distance * span > 1e-6:
                out[i] = hit.distance * span
                break
    ok = np.isfinite(out)
    return out[ok], c[ok]


def wall_report(th, pts, minimum: float) -> dict:
    if len(th) == 0:
        return {"thinnest_mm": None}
    i = int(np.argmin(th))
    return {"thinnest_mm": round(float(th[i]), 3), "thinnest_at": [round(float(x), 2) for x in pts[i]],
            "p1_mm": round(float(np.percentile(th, 1)), 3), "median_mm": round(float(np.median(th)), 3),
            "minimum_mm": minimum, "share_below_minimum": round(float(np.mean(th < minimum)), 4)}


def fidelity(object_mesh: TriMesh, pieces, grid: Grid, exclude, samples: int = 20000, seed: int = 0) -> dict:
    """Distance (mm) from samples of the input surface to the nearest piece surface.

    exclude : callable(points (s, 3)) -> bool (s,), the samples to leave out (slits, channels)."""
    a = object_mesh.face_areas()
    rng = np.random.default_rng(seed)
    f = rng.choice(len(a), size=samples, p=a / a.sum())
    r = rng.random((samples, 2))
    flip = r.sum(axis=1) > 1
    r[flip] = 1 - r[flip]
    t = object_mesh.vertices[object_mesh.faces[f]]
    pts = t[:, 0] + r[:, :1] * (t[:, 1] - t[:, 0]) + r[:, 1:] * (t[:, 2] - t[:, 0])
    keep = ~exclude(pts)
    pts = pts[keep]
    best = np.full(len(pts), np.inf)
    for m in pieces:
        sdf = vdb.mesh_to_level_set(m.vertices, m.faces, grid, 3.0)
        d = np.abs(ndimage.map_coordinates(sdf, grid.world_to_index(pts).T, order=1, mode="nearest"))
        best = np.minimum(best, d)
    band = 2.9 * grid.voxel_size
    far = best >= band
    return {"samples": int(len(pts)), "excluded": int((~keep).sum()),
            "mean_mm": round(float(np.mean(np.minimum(best, band))), 4),
            "p99_mm": round(float(np.percentile(np.minimum(best, band), 99)), 4),
            "max_mm": round(float(np.max(np.minimum(best, band))), 4),
            "beyond_band": int(far.sum()), "band_mm": round(band, 3)}
