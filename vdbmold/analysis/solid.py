"""Stage 1b: the object as a signed distance field phi_M on the grid (mm, negative inside), and
its surface (the zero level), which the later stages analyse instead of the input's triangles.

A closed input (every edge shared; overlapping closed shells and non-manifold edges allowed)
takes the exact path below. An open one (holes, several overlapping scans, a base never seen)
takes `solidify_open`: the sign from the generalized winding number of all its parts together
(analysis/winding.py), its surface from that field, phi_M from that surface. Either way `make_solid`
measures what was invented: the share of the solid's surface that no input triangle lies near.

Closed input
------------
1. Distances near the surface: OpenVDB's mesh-to-level-set gives the exact distance to the
   closest triangle in a narrow band (VDB_HALF_WIDTH voxels).
2. Inside or outside: ray-stab winding numbers along x, y and z with a majority vote
   (kernels/ray_winding.py). They are exact at voxel centres for a closed mesh, and survive the
   cracks, overlapping shells and non-manifold pieces of a repaired scan. OpenVDB's own sign
   is not used: on closed meshes it is wrong in walls thinner than its band (measured: 30-310
   voxels on fertility, armadillo and the goblet at 128 voxels across, every one confirmed
   wrong by exact generalized winding numbers); its error count is reported for clean meshes.
3. Through the whole grid: the closest point on the surface of every seed voxel (|phi| below
   EXTENSION_SEED_BAND voxels, within two voxels of a sign change) is p = x - phi * grad(phi);
   every voxel then takes the closest point of its nearest seed (Euclidean feature transform,
   scipy), and EXTENSION_PASSES passes over the 6 face neighbours let it take a neighbour's
   closest point when that one is nearer (kernels/ray_winding.py, `refine_nearest`). This is the
   closest-point extension of a level set: exact next to the surface, within a third of a voxel
   far from it (tests/test_solid.py measures it against analytic distances on a sphere, a
   torus and a box).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from vdbmold import config
from vdbmold.analysis import winding
from vdbmold.errors import StageError
from vdbmold.grid import Grid
from vdbmold.io import vdb
from vdbmold.io.mesh_topology import boundary_loops, edge_table, loop_shape
from vdbmold.kernels import edt
from vdbmold.kernels.components import count_components
from vdbmold.kernels.fast_winding import WindingTree, mark_near
from vdbmold.kernels.ray_winding import RAY_JITTER, refine_nearest, seeds_near_sign_change, winding_along_axis
from vdbmold.params import defaults

#: the default share below which a solid part is debris (the parameter `debris`)
DEBRIS = defaults()["debris"]


def winding_inside(vertices: np.ndarray, faces: np.ndarray, grid: Grid, votes_needed: int = 2) -> np.ndarray:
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
        votes += w != 0
        del w
    return votes >= votes_needed


def unit_gradient_at(field: np.ndarray, idx: np.ndarray, h: float) -> np.ndarray:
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
    # (a 5^3 window holding both signs: within two voxels of a sign change)
    seeds = seeds_near_sign_change(
        np.ascontiguousarray(inside, dtype=bool), mag, np.float32(config.EXTENSION_SEED_BAND * h), 2
    )
    if not seeds.any():
        raise StageError(
            "the surface passes between no two voxel centres at this voxel size; use a smaller --voxel-size"
        )
    signed = np.where(inside, -mag, mag)
    si = np.nonzero(seeds)
    idx = np.stack(si, axis=1)
    grad = unit_gradient_at(signed, idx, h)
    x = grid.index_to_world(idx)
    cp = x - signed[si][:, None].astype(np.float64) * grad
    # Every voxel: the nearest seed (feature transform), then the distance to its closest point.
    seed_id = np.full(grid.shape, -1, dtype=np.int32)
    seed_id[si] = np.arange(len(idx), dtype=np.int32)
    _, nearest = edt.nearest(seeds, distances=False)
    nid = seed_id.reshape(-1)[nearest].reshape(grid.shape)
    del nearest, seed_id
    origin = np.asarray(grid.origin, dtype=np.float64)
    for _ in range(config.EXTENSION_PASSES):
        nid, out = refine_nearest(nid, cp, origin, h)
    del nid
    out[si] = mag[si]
    np.negative(out, out=out, where=inside)
    return out


def _no_solid(grid):
    return StageError(
        f"no voxel centre lies inside the object at {grid.voxel_size:.3g} mm voxels: it is "
        f"thinner than a voxel, or its surface is open; use a smaller --voxel-size "
        f"(e.g. {grid.voxel_size / 4:.2g}) or close the surface"
    )


def _drop_crumbs(inside, debris, report):
    """Solid parts smaller than `debris` of the largest one (crumbs of a repaired scan) dropped.
    The parts are counted from their runs first (one part, the common case, needs no labels; a
    part is never below `debris`, less than 1, of itself)."""
    n = int(count_components(np.ascontiguousarray(inside, dtype=bool)))
    if n == 0:
        return None
    if n == 1:
        report["solid_parts"] = 1
        return inside
    labels, n = ndimage.label(inside)
    sizes = np.bincount(labels.ravel())[1:]
    crumbs = sizes < debris * sizes.max()
    report["solid_parts"] = int(n - crumbs.sum())
    if crumbs.any():
        inside = inside & ~np.isin(labels, np.nonzero(crumbs)[0] + 1)
        report["dropped_crumbs"] = int(crumbs.sum())
    return inside


def solidify(
    vertices: np.ndarray, faces: np.ndarray, grid: Grid, clean: bool, debris: float = DEBRIS
) -> tuple[np.ndarray, dict]:
    """phi_M on `grid` for a closed mesh, and a report of how its sign was found.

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
    inside = _drop_crumbs(inside, debris, report)
    if inside is None:
        raise _no_solid(grid)
    sdf = extend_distance(band, inside, grid)
    report["volume_mm3"] = float(inside.sum() * grid.voxel_size**3)
    return sdf, report


def solidify_open(
    vertices: np.ndarray,
    faces: np.ndarray,
    grid: Grid,
    debris: float = DEBRIS,
    near_input: Proximity | None = None,
) -> tuple[np.ndarray, tuple, dict]:
    """phi_M of an open soup of triangles, its surface, and a report.

    1. Weights: 1 / the number of layers where each triangle lies (winding.layer_counts), so
       overlapping scans count once.
    2. The sign: w > 1/2, w the weighted generalized winding number on the voxel centres
       (winding.poisson_winding, smoothed across the surface by about a voxel; exact on thin
       walls, winding.winding_field). No triangle of the input is joined to another: a hole that
       no patch covers is closed where w passes 1/2 (on the plane of a flat rim).
    3. Caps: the zero level of 1/2 - w is meshed; its faces farther than `tolerance` from every
       input triangle are the caps that close the holes. They are added to the soup and w is
       solved again (the field is linear in its sources: only the caps' part is solved). Without
       this step the missing parts' own field, smooth where the scan is complete, offsets w
       there by a few hundredths, which the smoothing turns into a shift of the surface: 0.1
       voxel inward on a vessel missing its base, -8 % of the volume of a 4 mm wall at 1 mm.
    4. Pockets of outside enclosed by the solid (between stacked layers, behind stray inner
       triangles) are filled: a mold only meets the outside. Crumbs are dropped.
    5. The surface: the zero level of 1/2 - w, forced to the sign of step 4 where the exact
       values, the filling or the crumbs changed it. phi_M: the exact distance to it near it
       (OpenVDB), extended through the grid with that sign (`extend_distance`).

    Returns (sdf (nx, ny, nz) float32 mm, (surface vertices (n, 3), faces (m, 3)), report dict).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    tol = config.CAP_TOLERANCE_VOXELS * grid.voxel_size
    if near_input is None:
        near_input = Proximity(v, f, tol / 2)
    counts = winding.layer_counts(v, f)
    tree = WindingTree(v, f, 1.0 / counts)
    shape = np.asarray(grid.shape, dtype=np.int64)
    near = mark_near(tree.tri, np.asarray(grid.origin, dtype=np.float64), float(grid.voxel_size), shape)
    w = winding.poisson_winding(tree, grid)
    hist = np.bincount(counts)
    report = {
        "sign": "generalized winding numbers of all parts together, each triangle weighted by "
        "1 / the layers where it lies",
        "layers": {str(k): int(c) for k, c in enumerate(hist) if k and c},
    }
    trees = [tree]
    fv, ff = _add_flat_caps(w, trees, v, f, grid, report)
    _add_caps(w, trees, v, f, (fv, ff), grid, tol, near_input, report)
    inside, wrep = winding.winding_field(w, lambda p: sum(t(p) for t in trees), grid, near)
    del near
    report["winding"] = dict(wrep, method="Poisson solve of the splatted area vectors (winding.poisson_winding)")
    _fill_pockets(inside, report)
    inside = _drop_crumbs(inside, debris, report)
    if inside is None:
        raise _no_solid(grid)
    # the level whose zero is the surface: 1/2 - w, with the sign of `inside`
    level = np.float32(0.5) - w
    del w
    sv, sf = _zero_level_with_sign(level, inside, grid)
    del level
    band = vdb.mesh_to_level_set(sv, sf, grid, config.VDB_HALF_WIDTH)
    sdf = extend_distance(band, inside, grid)
    report["volume_mm3"] = float(inside.sum() * grid.voxel_size**3)
    return sdf, (sv, sf), report


def _add_flat_caps(w: np.ndarray, trees: list, v: np.ndarray, f: np.ndarray, grid: Grid, report: dict) -> tuple:
    """Step 3's flat caps (`flat_caps`): their field added to w and their tree to `trees`, in
    place. Returns the caps (vertices, faces), none when no opening qualifies."""
    fv, ff = flat_caps(v, f, trees[0], grid)
    if len(ff):
        flat_tree = WindingTree(fv, ff)
        w += winding.poisson_winding(flat_tree, grid)
        trees.append(flat_tree)
        t = fv[ff]  # (a ragged rim's fan folds over itself: its net area is the cap's)
        report["flat_caps"] = {
            "triangles": int(len(ff)),
            "area_mm2": float(np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]).sum(axis=0)) / 2),
        }
    return fv, ff


def _add_caps(
    w: np.ndarray,
    trees: list,
    v: np.ndarray,
    f: np.ndarray,
    flat: tuple,
    grid: Grid,
    tol: float,
    near_input: Proximity,
    report: dict,
) -> None:
    """Step 3's caps: the faces of the zero level of 1/2 - w farther than `tol` from every input
    triangle (and from the flat caps), their field added to w and their tree to `trees`, in place."""
    fv, ff = flat
    cv, cf = vdb.level_set_to_mesh(np.float32(0.5) - w, grid)
    if not len(cf):
        return
    caps = invented_faces(cv, cf, v, f, tol, near_input)
    if len(ff):
        caps &= invented_faces(cv, cf, fv, ff, tol)
    if caps.any():
        used = np.unique(cf[caps])
        remap = np.full(len(cv), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        cap_tree = WindingTree(cv[used], remap[cf[caps]])
        w += winding.poisson_winding(cap_tree, grid)
        trees.append(cap_tree)
        report["caps"] = {"triangles": int(caps.sum()), "area_mm2": _area(cv, cf[caps])}


def _fill_pockets(inside: np.ndarray, report: dict) -> None:
    """Step 4: pockets of outside that do not reach the grid's border made inside, in place."""
    labels, n = ndimage.label(~inside)
    if n > 1:
        border = np.unique(
            np.concatenate([labels[[0, -1]].ravel(), labels[:, [0, -1]].ravel(), labels[:, :, [0, -1]].ravel()])
        )
        pocket = np.ones(n + 1, dtype=bool)
        pocket[border] = False
        pocket[0] = False
        if pocket.any():
            report["filled_pockets"] = int(pocket.sum())
            inside |= pocket[labels]


def _zero_level_with_sign(level: np.ndarray, inside: np.ndarray, grid: Grid) -> tuple:
    """Step 5's surface: the zero level of `level` (1/2 - w) forced, in place, to the sign of
    `inside` where they disagree. Returns (vertices (n, 3), faces (m, 3))."""
    flip = (level < 0) != inside
    level[flip] = np.where(inside[flip], np.float32(-0.05), np.float32(0.05))
    del flip
    sv, sf = vdb.level_set_to_mesh(level, grid)
    if len(sf) == 0:
        raise _no_solid(grid)
    return sv, sf


def _area(v, f):
    tri = np.asarray(v)[np.asarray(f)]
    return float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum() / 2)


def flat_caps(vertices: np.ndarray, faces: np.ndarray, tree: WindingTree, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """Flat caps across the nearly planar openings that the winding number would close there too
    (the base of an object scanned standing on a table): (vertices (n, 3), faces (m, 3)).

    An opening qualifies when its rim is at least config.FLAT_CAP_MIN_VOXELS voxels across and
    its points lie within config.FLAT_CAP_FLATNESS of its width of their best plane. The cap is a
    fan from the rim's centroid moved out along the plane's normal to the rim's outermost points
    (a ragged rim's notches go up from the table; config.FLAT_CAP_PERCENTILE of the rim lies
    inside the cap's plane), oriented like the surface around it.
    It is kept only where the winding number on it is near 1/2 (config.FLAT_CAP_AGREEMENT): a fan
    across the rim of one of several overlapping scans would cut through the solid (w near 1 on
    it) and is never made.
    """
    loops = [lp for lp in boundary_loops(faces, edge_table(faces)) if len(np.unique(lp)) >= 3]
    out_v, out_f = [], []
    n = 0
    for lp in loops:
        width, flatness = loop_shape(vertices, lp)
        if width < config.FLAT_CAP_MIN_VOXELS * grid.voxel_size or flatness > config.FLAT_CAP_FLATNESS:
            continue
        p = vertices[lp[:, 0]]  # the rim in order: edge i is (p[i], p[i + 1])
        c = p.mean(axis=0)
        normal = np.linalg.svd(p - c)[2][-1]
        # the fan walks the rim edges (a, b) as (b, a), following the orientation of the surface
        # around it; its area vector says which way the plane's normal points out
        nxt = np.roll(np.arange(len(lp)), -1)
        area_vector = np.cross(p - p[nxt], c - p[nxt]).sum(axis=0)
        if area_vector @ normal < 0:
            normal = -normal
        apex = c + normal * float(np.percentile((p - c) @ normal, config.FLAT_CAP_PERCENTILE))
        cap_v = np.concatenate([apex[None], p])
        tri_f = np.column_stack([nxt + 1, np.arange(len(lp)) + 1, np.zeros(len(lp), np.int64)])
        cen = cap_v[tri_f].mean(axis=1)
        if np.median(np.abs(tree(cen) - 0.5)) > config.FLAT_CAP_AGREEMENT:
            continue
        out_v.append(cap_v)
        out_f.append(tri_f + n)
        n += len(cap_v)
    if not out_f:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(out_v), np.concatenate(out_f)


def invented_tolerance(grid: Grid) -> float:
    """mm: a point of the solid's surface farther than this from every input triangle was invented."""
    return max(config.INVENTED_TOLERANCE_VOXELS * grid.voxel_size, config.INVENTED_TOLERANCE_MM)


def _surface_samples(vertices, faces, spacing):
    """Points on a triangle soup no farther than about `spacing` from any of its points: the
    vertices and the centroids (enough for a triangle whose longest edge L is at most twice
    `spacing`), and on longer ones a barycentric lattice of n steps, n = L / (2 spacing) rounded
    up (deterministic, no gaps)."""
    tri = vertices[faces]
    longest = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    steps = np.ceil(longest / (2 * spacing)).astype(np.int64)
    pts = [vertices, tri.mean(axis=1)]
    for n in np.unique(steps[steps > 1]):
        a, b = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = a + b <= n
        u = np.stack([a[keep], b[keep]], axis=1) / n  # (k, 2) barycentric lattice
        t = tri[steps == n]
        e1 = t[:, 1] - t[:, 0]
        e2 = t[:, 2] - t[:, 0]
        pts.append((t[:, None, 0] + u[None, :, :1] * e1[:, None] + u[None, :, 1:] * e2[:, None]).reshape(-1, 3))
    return np.concatenate(pts)


class Proximity:
    """Which points lie near a triangle soup: a KD-tree of points on the soup no farther than
    about `spacing` mm from any of its points (`_surface_samples`)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, spacing: float) -> None:
        pts = _surface_samples(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64), spacing)
        self.tree = cKDTree(pts)

    def far(self, points: np.ndarray, tolerance: float) -> np.ndarray:
        """(k,) bool: True where a point is farther than `tolerance` mm from every sample."""
        d, _ = self.tree.query(np.asarray(points), distance_upper_bound=tolerance, workers=-1)
        return ~np.isfinite(d)


def invented_faces(
    surface_vertices: np.ndarray,
    surface_faces: np.ndarray,
    vertices: np.ndarray,
    faces: np.ndarray,
    tolerance: float,
    near: Proximity | None = None,
) -> np.ndarray:
    """Faces of the solid's surface that no input triangle lies near: (m,) bool, True where the
    face's centroid is farther than `tolerance` mm from every sample of the input triangles
    (`near`: a Proximity of the input, built here when not given)."""
    if near is None:
        near = Proximity(vertices, faces, tolerance / 2)
    cen = np.asarray(surface_vertices)[np.asarray(surface_faces)].mean(axis=1)
    return near.far(cen, tolerance)


@dataclass
class Solid:
    """phi_M, its zero level (the repaired surface), and which of its faces were invented."""

    sdf: np.ndarray  # (nx, ny, nz) float32, mm, negative inside
    surface: tuple  # (vertices (n, 3) float64 mm, faces (m, 3) int64)
    invented: np.ndarray  # (m,) bool per face of `surface`
    report: dict


def make_solid(
    vertices: np.ndarray,
    faces: np.ndarray,
    grid: Grid,
    clean: bool,
    closed: bool,
    debris: float = DEBRIS,
) -> Solid:
    """The solid of a repaired input mesh: `solidify` when it is closed, `solidify_open` when not,
    and its surface: the zero level of phi_M (OpenVDB, adaptivity config.SURFACE_ADAPTIVITY).

    The report gains `invented_share`: the share of the solid's surface area farther than
    `invented_tolerance_mm` (config.INVENTED_TOLERANCE_VOXELS voxels, at least
    config.INVENTED_TOLERANCE_MM) from every input triangle.
    """
    tol = invented_tolerance(grid)
    near = Proximity(vertices, faces, min(tol, config.CAP_TOLERANCE_VOXELS * grid.voxel_size) / 2)
    if closed:
        sdf, report = solidify(vertices, faces, grid, clean, debris)
    else:
        sdf, _, report = solidify_open(vertices, faces, grid, debris, near)
    surface = vdb.level_set_to_mesh(sdf, grid, adaptivity=config.SURFACE_ADAPTIVITY)
    sv, sf = surface
    invented = invented_faces(sv, sf, vertices, faces, tol, near)
    tri = sv[sf]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) / 2
    total = float(area.sum())
    report.update(
        surface_triangles=int(len(sf)),
        surface_area_mm2=total,
        invented_area_mm2=float(area[invented].sum()),
        invented_share=float(area[invented].sum() / total) if total > 0 else 0.0,
        invented_tolerance_mm=tol,
    )
    return Solid(sdf, surface, invented, report)
