"""The fields the parts are cut from, on the fabrication grid.

The side field g (mm, negative on side 1, positive on side 2) says on which side of the parting
surface a point lies, everywhere: in the silicone, through the object and beyond the outer
boundary H, so that the two silicone pieces, the two shell halves and the metamolds are cut by
one description and fit each other by construction.

1. The side labels of the release stage are extended to every voxel by nearest label (through
   the object), and turned into a signed distance to the label interface: -(d - h/2) on side 1,
   +(d - h/2) on side 2, d the Euclidean distance to the nearest voxel of the other side
   (exact EDT). Its zero crossing on every cut edge is the edge's midpoint.
2. Constrained smoothing: a Gaussian of one voxel, then every voxel keeps the sign of its label
   (values clamped to at least 2 % of a voxel on the right side). The surface becomes smooth
   but still passes between the same voxel centres, so marching cubes of a piece sees the voxel
   piece's own sign pattern: the release proof's topology.
3. Registration (the paper's Perlin noise): inside the silicone, away from the object and from
   H (faded to zero over `fade` mm, so the parting line and the seam stay put), the surface is
   displaced by amplitude x noise. Where the surface is steep with respect to the direction the
   pieces separate along, the amplitude is scaled down so that no face is tilted past
   perpendicular to it: the noise creates no undercut between the pieces.
4. Beyond H (the shell halves), G(x) = g(pi_H(x)), pi_H the closest point of H: the split
   between the shell halves is the seam between the pieces' outer faces, extruded along H's
   normals out to the prism's wall.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .. import config
from ..grid import Grid
from ..kernels.noise import perlin
from ..membranes import trilinear


def side_distance(side: np.ndarray, grid: Grid) -> np.ndarray:
    """The constrained-smooth signed distance to the side-label interface (steps 1-2).

    side : (nx, ny, nz) int, 1 or 2 in the silicone, 0 elsewhere. Returns float32 mm."""
    h = grid.voxel_size
    lab = side > 0
    if not lab.any():
        raise ValueError("no labelled voxel")
    idx = ndimage.distance_transform_edt(~lab, return_distances=False, return_indices=True)
    full = side[tuple(idx)]
    del idx
    one = full == 1
    d1 = ndimage.distance_transform_edt(one).astype(np.float32)
    d2 = ndimage.distance_transform_edt(~one).astype(np.float32)
    f = np.where(one, -(d1 - 0.5) * h, (d2 - 0.5) * h).astype(np.float32)
    del d1, d2
    fs = ndimage.gaussian_filter(f, config.SIDE_FIELD_SMOOTHING, mode="nearest")
    eps = np.float32(config.SIDE_FIELD_SIGN_MARGIN * h)
    return np.where(one, np.minimum(fs, -eps), np.maximum(fs, eps)).astype(np.float32)


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def registration(g: np.ndarray, phi_m: np.ndarray, phi_h: np.ndarray, grid: Grid, separation,
                 amplitude: float, feature: float, seed: int):
    """The side field with the registration noise added (step 3), and a report.

    separation : (3,) the direction piece 2 leaves piece 1 along (d2 - d1, normalised)."""
    h = grid.voxel_size
    fade = max(feature / 2.0, 3.0 * h)
    start = 2.0 * h
    wm = _smoothstep((phi_m - start) / fade)
    wh = _smoothstep((-phi_h - start) / fade)
    w = (wm * wh).astype(np.float32)
    zone = np.nonzero(w > 0)
    out = g.copy()
    report = {"amplitude_mm": amplitude, "feature_mm": feature, "seed": int(seed), "fade_mm": round(fade, 3)}
    if len(zone[0]) == 0 or amplitude <= 0:
        report["displaced_voxels"] = 0
        return out, report
    ijk = np.stack(zone, axis=1)
    x = grid.index_to_world(ijk)
    n = perlin(x, seed, feature)
    # slope of the noise per unit amplitude, measured on these points (central differences)
    step = 0.25 * feature
    grad = np.stack([(perlin(x + step * e, seed, feature) - perlin(x - step * e, seed, feature)) / (2 * step)
                     for e in np.eye(3)], axis=1)
    slope = float(np.percentile(np.linalg.norm(grad, axis=1), 99.5)) if len(grad) else 0.0
    # the surface normal before the noise (from side 1 to side 2) and its draft margin
    _, ng = trilinear(g, grid, x)
    ng /= np.maximum(np.linalg.norm(ng, axis=1, keepdims=True), 1e-12)
    sep = np.asarray(separation, dtype=np.float64)
    sep = sep / np.linalg.norm(sep)
    margin = np.clip(ng @ sep, 0.0, 1.0)
    # a tilt of atan(a * slope) stays within the margin when a * slope <= tan(asin(margin))
    allowed = np.where(margin < 1.0, margin / np.sqrt(np.maximum(1.0 - margin ** 2, 1e-12)), np.inf)
    a = np.minimum(amplitude, config.REGISTRATION_DRAFT_SAFETY * allowed / max(slope, 1e-12))
    a *= w[zone]
    out[zone] = (g[zone] + a * n).astype(np.float32)
    report.update({"displaced_voxels": int(len(ijk)), "max_displacement_mm": round(float(np.abs(a * n).max()), 3),
                   "noise_slope_per_mm": round(slope, 4),
                   "steep_share": round(float(np.mean(a < 0.5 * amplitude * w[zone])), 4)})
    return out, report


def extend_grid(grid: Grid, lo, hi, voxel_size: float | None = None) -> Grid:
    """A grid covering the box [lo, hi] (mm) plus two voxels; on the same lattice as `grid`
    (shared voxel centres) when the voxel size is the same."""
    h = grid.voxel_size if voxel_size is None else float(voxel_size)
    lo = np.asarray(lo, dtype=np.float64) - 2 * h
    hi = np.asarray(hi, dtype=np.float64) + 2 * h
    if abs(h - grid.voxel_size) < 1e-12 * grid.voxel_size:
        o = np.asarray(grid.origin)
        i0 = np.floor((lo - o) / h).astype(np.int64)
        i1 = np.ceil((hi - o) / h).astype(np.int64)
        origin = o + i0 * h
        shape = i1 - i0 + 1
    else:
        origin = lo
        shape = np.ceil((hi - lo) / h).astype(np.int64) + 1
    return Grid(h, tuple(float(v) for v in origin), tuple(int(v) for v in shape))


def offset_in(small: Grid, big: Grid):
    """Integer index of `small`'s voxel (0, 0, 0) in `big`, when they share a lattice; else None."""
    if abs(small.voxel_size - big.voxel_size) > 1e-12 * big.voxel_size:
        return None
    d = (np.asarray(small.origin) - np.asarray(big.origin)) / big.voxel_size
    k = np.rint(d)
    if np.any(np.abs(d - k) > 1e-6):
        return None
    return tuple(int(v) for v in k)


def resample(field: np.ndarray, src: Grid, dst: Grid, fill: float) -> np.ndarray:
    """`field` on `dst` by trilinear interpolation; `fill` outside `src`. An exact copy when the
    grids share a lattice."""
    off = offset_in(src, dst)
    if off is not None:
        out = np.full(dst.shape, fill, dtype=np.float32)
        s_lo = [max(0, -o) for o in off]
        d_lo = [max(0, o) for o in off]
        n = [min(src.shape[a] - s_lo[a], dst.shape[a] - d_lo[a]) for a in range(3)]
        if min(n) > 0:
            out[d_lo[0]:d_lo[0] + n[0], d_lo[1]:d_lo[1] + n[1], d_lo[2]:d_lo[2] + n[2]] = \
                field[s_lo[0]:s_lo[0] + n[0], s_lo[1]:s_lo[1] + n[1], s_lo[2]:s_lo[2] + n[2]]
        return out
    out = np.empty(dst.shape, dtype=np.float32)
    ax = [dst.axis(a) for a in range(3)]
    for i in range(dst.shape[0]):
        q = np.stack(np.meshgrid([ax[0][i]], ax[1], ax[2], indexing="ij"), axis=-1).reshape(-1, 3)
        out[i] = ndimage.map_coordinates(field, src.world_to_index(q).T, order=1, mode="nearest",
                                         cval=fill).reshape(dst.shape[1], dst.shape[2])
    return out


def split_field(g: np.ndarray, phi_h: np.ndarray, grid: Grid, fab: Grid, wall: float) -> np.ndarray:
    """G on the fabrication grid (step 4): g inside H; outside H, g at the nearest voxel of H
    (for a convex H, the closest point), smoothed by SHELL_SPLIT_SMOOTHING voxels next to H so
    that the voxel steps of the seam do not become ridges of the extruded split, and by three
    times that from `wall` mm out (the flange), blended in between. The extension is computed
    on every SHELL_SPLIT_COARSENING-th voxel and interpolated: it is smooth there anyway."""
    from ..kernels.fabrication import upsample_where

    G = resample(g, grid, fab, fill=0.0)
    inside = resample((phi_h < 0).astype(np.float32), grid, fab, fill=0.0) > 0.5
    if not inside.any() or inside.all():
        return G
    c = config.SHELL_SPLIT_COARSENING
    Gc = np.ascontiguousarray(G[::c, ::c, ::c])
    ic = inside[::c, ::c, ::c]
    dist, idx = ndimage.distance_transform_edt(~ic, return_distances=True, return_indices=True)
    oc = ~ic
    Gc[oc] = Gc[tuple(i[oc] for i in idx)]
    del idx
    sig = config.SHELL_SPLIT_SMOOTHING / c
    near = ndimage.gaussian_filter(Gc, sig, mode="nearest")
    far = ndimage.gaussian_filter(Gc, 3 * sig, mode="nearest")
    w = _smoothstep((dist * (c * fab.voxel_size) / max(wall, fab.voxel_size)).astype(np.float32))
    blend = np.ascontiguousarray((1 - w) * near + w * far, dtype=np.float32)
    return upsample_where(blend, float(c), ~inside, G)
