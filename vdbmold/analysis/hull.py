"""Stage 3: the outer boundary H = conv(M) + r, the silicone volume Omega, and the split of
dH into dH1 / dH2.

phi_H is the signed distance to the convex hull of M minus r (computed like phi_M, from the
hull's triangle mesh, so it is exact through the grid: rounded corners included). Omega is
{phi_H < 0, phi_M > 0}. The boundary voxels of Omega on the hull side (a 6-neighbour outside H)
stand for dH; each has the hull normal grad(phi_H) and the point on dH it projects to.

Splitting strategies (`--hull-split`), chosen through SPLITS:
- greedy: the paper. Seeds are the boundary voxels whose normals are best aligned with d1 and
  d2; the two regions grow competitively, each taking next the free neighbour best aligned
  with its own direction.
- region-grow: seeds are the boundary voxels that rays from the object's visible surface along
  d1 (d2) reach; the regions grow by distance on dH from those seeds.
- normal+distance: each boundary voxel scores a side by the alignment of its normal with the
  side's direction plus, weighted by how close dH is to the object there, whether the object
  point nearest to it can be pulled out along that direction; regions grow by that score.
Afterwards each side keeps only its largest connected region (islands join the other side).
The seam zone: boundary voxels closer than seam_zone x (hull bbox diagonal) to the other side
are not escape targets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, cKDTree

from vdbmold.analysis.solid import solidify, unit_gradient_at
from vdbmold.errors import InputError, StageError
from vdbmold.grid import Grid
from vdbmold.kernels import edt
from vdbmold.kernels.shortest_paths import grow_regions, node_components26


def convex_hull_mesh(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of the convex hull, outward-oriented."""
    hull = ConvexHull(np.asarray(vertices, dtype=np.float64))
    v = hull.points[hull.vertices]
    remap = np.full(len(hull.points), -1, dtype=np.int64)
    remap[hull.vertices] = np.arange(len(hull.vertices))
    f = remap[hull.simplices]
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centre = v.mean(axis=0)
    wrong = np.einsum("ij,ij->i", n, tri[:, 0] - centre) < 0
    f[wrong] = f[wrong][:, ::-1]
    return v, f


@dataclass
class Boundary:
    """The boundary voxels of Omega on dH."""

    ijk: np.ndarray  # (b, 3) int64
    normal: np.ndarray  # (b, 3) unit, outward hull normal
    point: np.ndarray  # (b, 3) mm, the point of dH the voxel projects to
    object_distance: np.ndarray  # (b,) phi_M at the voxel, mm


def hull_field(vertices: np.ndarray, grid: Grid, r: float) -> np.ndarray:
    """phi_H on the grid (mm, negative inside H)."""
    hv, hf = convex_hull_mesh(vertices)
    conv, _ = solidify(hv, hf, grid, clean=True)
    return (conv - np.float32(r)).astype(np.float32)


def silicone_domain(phi_m: np.ndarray, phi_h: np.ndarray, grid: Grid, r: float, min_voxels: int) -> np.ndarray:
    """Omega = {phi_H < 0, phi_M > 0} as a bool array; refuses a domain too small to design."""
    omega = (phi_h < 0) & (phi_m > 0)
    n = int(omega.sum())
    if n < min_voxels:
        raise StageError(
            f"the silicone volume has only {n} voxels at {grid.voxel_size:.3g} mm; use "
            f"--voxel-size {min(grid.voxel_size / 2, r / 4):.2g} or a larger --silicone-thickness"
        )
    return omega


def hull_boundary(omega: np.ndarray, phi_h: np.ndarray, phi_m: np.ndarray, grid: Grid) -> Boundary:
    outside = phi_h >= 0
    touch = np.zeros(omega.shape, dtype=bool)
    for a in range(3):
        for s in (1, -1):
            touch |= np.roll(outside, s, axis=a)
    b = omega & touch
    ijk = np.argwhere(b)
    h = grid.voxel_size
    g = unit_gradient_at(phi_h, ijk, h)
    x = grid.index_to_world(ijk)
    point = x - phi_h[tuple(ijk.T)][:, None] * g
    return Boundary(ijk=ijk, normal=g, point=point, object_distance=phi_m[tuple(ijk.T)].astype(np.float64))


def _boundary_graph(boundary: Boundary, shape):
    gid = np.full(shape, -1, dtype=np.int32)
    gid[tuple(boundary.ijk.T)] = np.arange(len(boundary.ijk), dtype=np.int32)
    return gid


def _seeds_best_aligned(boundary, dirs):
    seeds, sides = [], []
    for s, d in enumerate(dirs, start=1):
        order = np.argsort(-(boundary.normal @ d), kind="stable")
        pick = next(int(i) for i in order if int(i) not in seeds)
        seeds.append(pick)
        sides.append(s)
    return np.array(seeds, dtype=np.int64), np.array(sides, dtype=np.int8)


def split_greedy(boundary: Boundary, dirs: list, grid: Grid, context: dict) -> np.ndarray:
    score = np.stack([boundary.normal @ d for d in dirs], axis=1)
    seeds, sides = _seeds_best_aligned(boundary, dirs)
    return grow_regions(_boundary_graph(boundary, grid.shape), boundary.ijk, score, seeds, sides, 2, False)


def _ray_seeds(boundary: Boundary, dirs, context):
    """Boundary voxels hit by rays from visible object samples along each direction.

    H is convex, so a ray from inside leaves it exactly once: the exit is found by bisection
    on phi_H (trilinear) along the ray, then snapped to the nearest boundary voxel.
    """
    pts, nrm, _ = context["samples"]
    grid = context["grid"]
    phi_h = context["phi_h"]
    tree = cKDTree(boundary.point)
    seeds, sides = [], []
    reach = context["ray_length"]
    for s, (d, vis) in enumerate(zip(dirs, context["visible"]), start=1):
        p = pts[vis]
        if len(p) == 0:
            continue
        lo = np.zeros(len(p))
        hi = np.full(len(p), reach)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            q = grid.world_to_index(p + mid[:, None] * d)
            val = ndimage.map_coordinates(phi_h, q.T, order=1, mode="nearest")
            inside = val < 0
            lo = np.where(inside, mid, lo)
            hi = np.where(inside, hi, mid)
        dd, hit = tree.query(p + hi[:, None] * d, distance_upper_bound=2 * grid.voxel_size)
        hit = np.unique(hit[np.isfinite(dd)])
        seeds.append(hit)
        sides.append(np.full(len(hit), s, dtype=np.int8))
    seeds = np.concatenate(seeds) if seeds else np.zeros(0, np.int64)
    sides = np.concatenate(sides) if sides else np.zeros(0, np.int8)
    # a voxel claimed by both sides seeds neither
    both = np.intersect1d(seeds[sides == 1], seeds[sides == 2])
    keep = ~np.isin(seeds, both)
    return seeds[keep], sides[keep]


def split_region_grow(boundary: Boundary, dirs: list, grid: Grid, context: dict) -> np.ndarray:
    seeds, sides = _ray_seeds(boundary, dirs, context)
    if not (np.any(sides == 1) and np.any(sides == 2)):
        return split_greedy(boundary, dirs, grid, context)
    # growth by distance over dH from the seeds (a geodesic Voronoi split of the hull)
    score = np.zeros((len(boundary.ijk), 2))
    return grow_regions(_boundary_graph(boundary, grid.shape), boundary.ijk, score, seeds, sides, 2, True)


def split_normal_distance(boundary: Boundary, dirs: list, grid: Grid, context: dict) -> np.ndarray:
    pts, nrm, _ = context["samples"]
    tree = cKDTree(pts)
    # the object point nearest to each hull point, and whether it releases along d1 / d2
    x = grid.index_to_world(boundary.ijk)
    _, near = tree.query(x)
    vis = np.stack([v[near] for v in context["visible"]], axis=1).astype(np.float64)
    closeness = np.clip(1.0 - boundary.object_distance / context["R"], 0.0, 1.0)
    score = np.stack([boundary.normal @ d for d in dirs], axis=1) + closeness[:, None] * vis
    seeds, sides = _seeds_best_aligned(boundary, dirs)
    return grow_regions(_boundary_graph(boundary, grid.shape), boundary.ijk, score, seeds, sides, 2, False)


SPLITS = {
    "greedy": split_greedy,
    "region-grow": split_region_grow,
    "normal+distance": split_normal_distance,
}


def keep_largest_regions(side: np.ndarray, boundary: Boundary, shape: tuple) -> np.ndarray:
    """Each side keeps its largest 26-connected region; other islands go to the other side."""
    side = side.copy()
    gid = _boundary_graph(boundary, shape)
    ijk = np.ascontiguousarray(boundary.ijk, dtype=np.int64)
    for s in (1, 2):
        ids, n = node_components26(gid, ijk, side == s)
        if n > 1:
            sizes = np.bincount(ids)[1:]
            keep = np.argmax(sizes) + 1
            side[(side == s) & (ids != keep)] = 3 - s
    return side


def split_hull(boundary: Boundary, dirs: list, grid: Grid, strategy: str, context: dict) -> np.ndarray:
    """Side (1 or 2) of every boundary voxel, by the named strategy."""
    if strategy not in SPLITS:
        raise InputError(f"--hull-split must be one of {', '.join(SPLITS)}, got '{strategy}'")
    side = SPLITS[strategy](boundary, dirs, grid, context)
    if np.any(side == 0):  # not reached (a separate boundary piece): nearest labelled voxel
        lab = side > 0
        tree = cKDTree(boundary.ijk[lab])
        _, nn = tree.query(boundary.ijk[~lab])
        side[~lab] = side[lab][nn]
    side = keep_largest_regions(side, boundary, grid.shape)
    if not (np.any(side == 1) and np.any(side == 2)):
        raise StageError("the hull split gave one side only; try another --hull-split")
    return side


#: the seam distance's coarse cells (voxels a side): what lies surely beyond the bound is told
#: on them
SEAM_CELL = 4


def seam_distance(boundary: Boundary, side: np.ndarray, grid: Grid, upper: float = np.inf) -> np.ndarray:
    """Distance (mm) from each boundary voxel to the nearest voxel of the other side; inf where
    it is `upper` or more (a bounded search is much faster when only the seam zone matters).

    With a finite bound, the voxels surely farther than it from the other side are told first,
    on cells of SEAM_CELL^3 voxels (the exact distance transform of the cells that hold the
    other side, less what the cells' sizes can take off it), and given inf without a search:
    the search of such a voxel visits every leaf of the tree within the bound, none with a
    point in it (the knot at 0.5 mm: 75 k of them took 2.2 s, the 84 k within the bound 0.45 s)."""
    x = grid.index_to_world(boundary.ijk)
    out = np.full(len(x), np.inf)
    for s in (1, 2):
        mine = side == s
        ask = mine & ~_surely_beyond(boundary.ijk[~mine], boundary.ijk, grid.shape, upper / grid.voxel_size)
        tree = cKDTree(x[~mine])
        out[ask], _ = tree.query(x[ask], distance_upper_bound=upper, workers=-1)
    return out


def _surely_beyond(others, ijk, shape, bound):
    """Which voxels ijk lie more than `bound` voxels from every voxel of `others`, told on
    cells of c = SEAM_CELL voxels a side: a voxel centre lies within sqrt(3) (c - 1) / 2 voxels
    of its cell's centre, so two voxels of cells D cells apart are at least c D - sqrt(3) (c - 1)
    voxels apart; a voxel counts as beyond with one voxel more to spare."""
    if not np.isfinite(bound) or len(others) == 0:
        return np.zeros(len(ijk), dtype=bool)
    c = SEAM_CELL
    held = np.zeros(tuple(-(-n // c) for n in shape), dtype=bool)
    held[tuple((others // c).T)] = True
    cells = edt.distance(~held)[tuple((ijk // c).T)].astype(np.float64)
    return c * cells - np.sqrt(3.0) * (c - 1) > bound + 1.0


def offset_bias(object_distance: np.ndarray, R: float, eps: float) -> np.ndarray:
    """lambda_w: the weighted length of the straight climb from a hull point w (at distance d
    from M) to the offset dF at distance R, along the distance gradient:
    integral_d^R ds / (s^2 + eps) = (atan(R / sqrt(eps)) - atan(d / sqrt(eps))) / sqrt(eps).
    It is in the escape distance's own units, so it can start the path there."""
    se = np.sqrt(eps)
    d = np.clip(object_distance, 0.0, R)
    return (np.arctan(R / se) - np.arctan(d / se)) / se
