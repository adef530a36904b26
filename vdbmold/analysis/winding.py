"""Generalized winding numbers of open, overlapping triangle soups, on points and on the grid.

What it solves: which voxel centres are inside an object given as a soup of open patches (raw
range scans aligned but not merged, a photogrammetry mesh missing its base): those where the
generalized winding number w of all the patches together (Jacobson, Kavan and Sorkine-Hornung,
SIGGRAPH 2013) exceeds 1/2. w is 1 inside and 0 outside a closed surface; across a hole that no
patch covers it passes 1/2 on a smooth surface spanning the hole's rim (on the plane of a flat
rim), so the field itself closes the hole. Three parts:

* `layer_counts`: patches lying on top of each other (overlapping scans) would count several
  times and push w towards 2, 3, ... . Each triangle gets the weight 1 / (layers where it lies);
  the layer count is the blurred area-vector (flux) density of the whole soup at the triangle, in
  units of one layer, rounded. Rounding makes the weights a partition of unity: 1 where one layer
  lies, 1/2 where two do, and where one scan ends on top of another the count switches at the rim
  itself (the blurred count crosses 1.5 there). The two sides of a thin wall face each other;
  their flux cancels and their count stays 1.
* `WindingTree` (kernels/fast_winding.py): w at any points by Barnes-Hut (after Barill et al.,
  "Fast winding numbers for soups and clouds", SIGGRAPH 2018): exact near, a second-order
  expansion of far clusters. Some 10-60 us per point next to a 700 k-triangle soup of ten layers (every point
  there sees hundreds of tiny triangles), well under 1 us far from it.
* `poisson_winding`: w on every voxel centre. w is harmonic off the surface, and its Laplacian is
  the divergence of the surface's oriented area (Delta w = -div(n dA)): the same equation that
  Poisson surface reconstruction solves (Kazhdan et al. 2006). The weighted area vectors are
  splatted on the voxels, the 7-point Poisson problem is solved exactly by discrete sine
  transforms, with w on the grid's outer faces from the tree as Dirichlet values (an open
  surface's w does not vanish there). The result is w smoothed across the surface by about a
  voxel and exact to discretisation away from it (measured: median 0.005 from the tree's values
  two or more voxels off the surface). `winding_field` evaluates the voxels of walls thinner than
  the smoothing with the tree. At 1 mm on a 150 mm model
  this costs ~1 s for the solve, where evaluating every voxel near the surface with the tree
  took 10-30 s (`inside_on_grid`, the exact lattice version, kept as the reference in the tests
  and tools/bench_scans.py).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import fft, ndimage

from vdbmold import config
from vdbmold.errors import InputError
from vdbmold.grid import Grid
from vdbmold.kernels.fast_winding import WindingTree, splat_area_vectors


def layer_counts(
    vertices: np.ndarray,
    faces: np.ndarray,
    sigma: float = config.LAYER_SIGMA_MM,
    max_cells: int = config.LAYER_GRID_CELLS,
) -> np.ndarray:
    """How many layers of the soup lie where each triangle lies: (m,) int64, >= 1.

    The area vectors are splatted on a grid of spacing sigma / 1.5 (coarser if the model needs
    more than `max_cells` cells), blurred by a Gaussian of width sigma and read back at each
    centroid. One flat layer reads 1 / (sqrt(2 pi) s) there, s the total width of the blur (the
    Gaussian and the two trilinear steps); the count is the reading over that, rounded. The flux
    |D| is used, not its projection on the triangle's normal: range noise tilts a scan's normals
    by 10-20 degrees, which would read 4.5 layers as 4. A triangle facing against the flux around
    it (the far side of a thin wall) counts 1.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]
    unit = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    unit /= np.maximum(np.linalg.norm(unit, axis=1), 1e-300)[:, None]
    lo = v.min(axis=0) - 4 * sigma
    hi = v.max(axis=0) + 4 * sigma
    step = max(sigma / 1.5, float(np.prod(hi - lo) / max_cells) ** (1 / 3))
    sig = max(sigma, 1.5 * step)
    shape = np.ceil((hi - lo) / step).astype(np.int64) + 2
    dens = splat_area_vectors(np.ascontiguousarray(tri), np.ones(len(f)), lo, step, shape)
    x = ((tri.mean(axis=1) - lo) / step).T
    read = np.empty((len(f), 3))
    for c in range(3):
        g = ndimage.gaussian_filter(dens[c], sig / step, mode="constant", truncate=3.0)
        read[:, c] = ndimage.map_coordinates(g, x, order=1, mode="nearest")
    del dens, g
    read /= step  # splatted values are mm^2 / step^2; the density is per mm^3
    s_total = np.sqrt(sig**2 + step**2 / 3.0)  # + two trilinear tents of variance step^2 / 6
    along = np.einsum("ij,ij->i", read, unit) > 0
    count = np.where(along, np.linalg.norm(read, axis=1), 0.0) * np.sqrt(2 * np.pi) * s_total
    return np.clip(np.rint(count), 1, config.LAYER_MAX).astype(np.int64)


def _grid_faces(shape):
    """Indices (k, 3) of the voxels on the six outer faces of a grid."""
    mask = np.zeros(shape, dtype=bool)
    mask[[0, -1]] = True
    mask[:, [0, -1]] = True
    mask[:, :, [0, -1]] = True
    return np.argwhere(mask)


def poisson_winding(tree: WindingTree, grid: Grid) -> np.ndarray:
    """w on every voxel centre, smoothed across the surface by about a voxel: the solution of the
    7-point Poisson problem L w = -div S (S the weighted area vectors splatted on the voxels,
    central differences), with w on the grid's faces from the tree. (nx, ny, nz) float32."""
    shape = tuple(grid.shape)
    if min(shape) < 3:
        raise InputError(f"the grid needs at least 3 voxels along each axis, got {shape}")
    S = splat_area_vectors(
        tree.tri,
        tree.weight,
        np.asarray(grid.origin, dtype=np.float64),
        float(grid.voxel_size),
        np.asarray(shape, dtype=np.int64),
    )
    b = np.zeros(tuple(n - 2 for n in shape), dtype=np.float32)
    inner = (slice(1, -1),) * 3
    for a in range(3):
        up = list(inner)
        dn = list(inner)
        up[a] = slice(2, None)
        dn[a] = slice(0, -2)
        b -= 0.5 * (S[a][tuple(up)] - S[a][tuple(dn)])
    del S
    w = np.zeros(shape, dtype=np.float32)
    face = _grid_faces(shape)
    w[tuple(face.T)] = tree(grid.index_to_world(face))
    # Dirichlet values move to the right-hand side of the interior nodes next to them
    b[0] -= w[0, 1:-1, 1:-1]
    b[-1] -= w[-1, 1:-1, 1:-1]
    b[:, 0] -= w[1:-1, 0, 1:-1]
    b[:, -1] -= w[1:-1, -1, 1:-1]
    b[:, :, 0] -= w[1:-1, 1:-1, 0]
    b[:, :, -1] -= w[1:-1, 1:-1, -1]
    lam = [(-4.0 * np.sin(np.pi * np.arange(1, m + 1) / (2.0 * (m + 1))) ** 2).astype(np.float32) for m in b.shape]
    B = fft.dstn(b, type=1, workers=config.FFT_WORKERS, overwrite_x=True)
    B /= lam[0][:, None, None] + lam[1][None, :, None] + lam[2][None, None, :]
    w[inner] = fft.idstn(B, type=1, workers=config.FFT_WORKERS, overwrite_x=True)
    return w


def winding_field(
    w: np.ndarray,
    exact: Callable[[np.ndarray], np.ndarray],
    grid: Grid,
    near: np.ndarray,
    ambiguity: float = config.NEAR_AMBIGUITY,
) -> tuple[np.ndarray, dict]:
    """The sign of w - 1/2 on every voxel centre, from w smoothed (`poisson_winding`, summed
    over the soups that make the surface) and `exact(points) -> (k,) w` (their trees).

    The smoothing loses walls (and gaps) thinner than about two voxels: there the smoothed w
    has a ridge that stops short of 1/2 (a trough that stays above it). Such voxels (next to an
    input triangle, `near` (nx, ny, nz) bool; within `ambiguity` of 1/2; a local maximum below
    1/2 or a local minimum above it along some axis) get the exact value, which decides.
    Returns (inside (nx, ny, nz) bool, report dict).
    """
    inside = w > 0.5
    cand = near & (np.abs(w - 0.5) < ambiguity)
    cand[[0, -1]] = False
    cand[:, [0, -1]] = False
    cand[:, :, [0, -1]] = False
    idx = np.argwhere(cand)
    wc = w[tuple(idx.T)]
    ridge = np.zeros(len(idx), dtype=bool)
    for a in range(3):
        lo = idx.copy()
        hi = idx.copy()
        lo[:, a] -= 1
        hi[:, a] += 1
        wl = w[tuple(lo.T)]
        wh = w[tuple(hi.T)]
        ridge |= np.where(wc < 0.5, (wc >= wl) & (wc >= wh), (wc <= wl) & (wc <= wh))
    idx = idx[ridge]
    if len(idx):
        inside[tuple(idx.T)] = exact(grid.index_to_world(idx)) > 0.5
    return inside, {"exact_voxels": int(len(idx))}


def _pad_shape(shape, step):
    """Shape of the node lattice (spacing `step` voxels) that covers `shape` voxels."""
    return tuple(int(-(-n // step)) + 1 for n in shape)


def inside_on_grid(
    tree: WindingTree, grid: Grid, near: np.ndarray, coarse_step: int = 8, ambiguity: float = 0.1
) -> tuple[np.ndarray, np.ndarray, dict]:
    """The reference: w > 1/2 on every voxel centre with the tree alone, as few evaluated as the
    harmonic argument allows. w is exact on a lattice every `coarse_step` voxels; a cell whose
    corners lie clearly on one side (|w - 1/2| > ambiguity) and that holds no `near` voxel (so no
    triangle) takes that side; the others are halved and tested again, down to single voxels.
    Returns (inside bool, w float32 (NaN where not evaluated), report)."""
    if coarse_step < 1 or coarse_step & (coarse_step - 1):
        raise InputError(f"the coarse step must be a power of two, got {coarse_step}")
    shape = grid.shape
    h = grid.voxel_size
    origin = np.asarray(grid.origin)
    full = tuple(coarse_step * (n - 1) + 1 for n in _pad_shape(shape, coarse_step))
    w = np.full(full, np.nan, dtype=np.float32)
    near_full = np.zeros(full, dtype=bool)
    near_full[: shape[0], : shape[1], : shape[2]] = near
    evaluated = 0

    def evaluate(flat):
        nonlocal evaluated
        flat = np.unique(flat)
        todo = flat[np.isnan(w.ravel()[flat])]
        if len(todo):
            w.ravel()[todo] = tree(origin + h * np.stack(np.unravel_index(todo, full), axis=1))
            evaluated += len(todo)

    s = coarse_step
    inside = np.zeros(full, dtype=bool)
    corners = np.array([(a, b, c) for a in (0, 1) for b in (0, 1) for c in (0, 1)], dtype=np.int64)
    cells = np.argwhere(np.ones(tuple((n - 1) // s for n in full), dtype=bool))
    while len(cells):
        ncell = tuple((n - 1) // s for n in full)
        cflat = np.ravel_multi_index(((cells[:, None, :] + corners[None]) * s).reshape(-1, 3).T, full)
        evaluate(cflat)
        if s == 1:
            break
        cw = w.ravel()[cflat].reshape(-1, 8)
        holds_near = _block_any(near_full, s)[tuple(cells.T)]
        clear_in = np.all(cw > 0.5 + ambiguity, axis=1)
        resolved = ~holds_near & (clear_in | np.all(cw < 0.5 - ambiguity, axis=1))
        # the voxels [i s, (i + 1) s) of cells resolved inside (an upper face belongs to the next
        # block, resolved inside too or refined; inside and outside cells never touch)
        cell_in = np.zeros(ncell, dtype=bool)
        cell_in[tuple(cells[resolved & clear_in].T)] = True
        up = cell_in.repeat(s, 0).repeat(s, 1).repeat(s, 2)
        inside[: up.shape[0], : up.shape[1], : up.shape[2]] |= up
        s //= 2
        cells = (cells[~resolved][:, None, :] * 2 + corners[None]).reshape(-1, 3)
    exact = ~np.isnan(w)
    inside[exact] = w[exact] > 0.5
    sl = tuple(slice(0, n) for n in shape)
    return inside[sl].copy(), w[sl].copy(), {"evaluated_voxels": int(evaluated)}


def _block_any(mask, s):
    """Per cell of s voxels (closed: corners at i s and (i + 1) s), whether any voxel is set."""
    m = mask.copy()
    for a in range(3):
        dst = [slice(None)] * 3
        src = [slice(None)] * 3
        dst[a] = slice(0, -1)
        src[a] = slice(1, None)
        m[tuple(dst)] |= m[tuple(src)]
    n = [(x - 1) // s for x in mask.shape]
    m = m[: n[0] * s, : n[1] * s, : n[2] * s]
    return m.reshape(n[0], s, n[1], s, n[2], s).any(axis=(1, 3, 5))
