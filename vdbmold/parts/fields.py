"""The fields the parts are cut from, on the fabrication grid.

The side field g (mm, negative on side 1, positive on side 2) says on which side of the parting
surface a point lies, everywhere: in the silicone, through the object and beyond the outer
boundary H, so that the two silicone pieces, the two shell halves and the metamolds are cut by
one description and fit each other by construction.

1. The side labels of the release stage are extended to every voxel by nearest label (through
   the object), and turned into a signed distance to the label interface: -(d - h/2) on side 1,
   +(d - h/2) on side 2, d the Euclidean distance to the nearest voxel of the other side
   (exact EDT, kernels.edt). Its zero crossing on every cut edge is the edge's midpoint.
2. Constrained smoothing: a Gaussian of one voxel, then every voxel keeps the sign of its label
   (values clamped to at least 2 % of a voxel on the right side). The surface becomes smooth
   but still passes between the same voxel centres, so marching cubes of a piece sees the voxel
   piece's own sign pattern: the release proof's topology.
3. Registration (the paper's Perlin noise): inside the silicone, away from the object and from
   H (faded to zero over `fade` mm, so the parting line and the seam stay put), the surface is
   displaced by amplitude x noise. Where the surface is steep with respect to the direction the
   pieces separate along, the amplitude is scaled down so that no face is tilted past
   perpendicular to it: the noise creates no undercut between the pieces. Every voxel keeps its
   side (the same clamp as step 2), so the surface moves only between the voxel centres it
   passes between - up to about a voxel - and the pieces keep their proven topology.
4. Beyond H (the shell halves), G(x) = g(pi_H(x)), pi_H the closest point of H: the split
   between the shell halves is the seam between the pieces' outer faces, extruded along H's
   normals out to the prism's wall.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from vdbmold import config
from vdbmold.grid import Grid
from vdbmold.kernels import edt
from vdbmold.kernels.ambiguity import ambiguity_marks, separate_field
from vdbmold.kernels.components import count_components
from vdbmold.kernels.cubical import cubical_counts, euler_excess
from vdbmold.kernels.meshing import complex_signs
from vdbmold.kernels.noise import _GRAD, displace, perlin, permutation
from vdbmold.kernels.resampling import blend_upsampled, doubled_field, resample_trilinear


def side_distance(side: np.ndarray, grid: Grid) -> np.ndarray:
    """The constrained-smooth signed distance to the side-label interface (steps 1-2).

    side : (nx, ny, nz) int, 1 or 2 in the silicone, 0 elsewhere. Returns float32 mm."""
    h = grid.voxel_size
    lab = side > 0
    if not lab.any():
        raise ValueError("no labelled voxel")
    _, near = edt.nearest(lab, distances=False)
    one = side.reshape(-1)[near].reshape(side.shape) == 1  # the labels extended by nearest label
    del near
    if one.all() or not one.any():  # one side only: every voxel far from an interface
        far = np.float32(h * sum(side.shape))
        f = np.full(side.shape, -far if one.all() else far, dtype=np.float32)
    else:
        f = edt.distance(one)
        f -= np.float32(0.5)
        f *= np.float32(-h)
        d2 = edt.distance(~one)
        d2 -= np.float32(0.5)
        d2 *= np.float32(h)
        np.copyto(f, d2, where=~one)
        del d2
    fs = ndimage.gaussian_filter(f, config.SIDE_FIELD_SMOOTHING, mode="nearest")
    del f
    eps = np.float32(config.SIDE_FIELD_SIGN_MARGIN * h)
    out = np.maximum(fs, eps)  # side 2 (in place: two grids alive, not four)
    np.minimum(fs, -eps, out=fs)
    np.copyto(out, fs, where=one)  # side 1
    return out


def gradient_at(field: np.ndarray, idx: np.ndarray, h: float) -> np.ndarray:
    """grad field at the voxels idx (n, 3), (n, 3) float64: central differences, one-sided at the
    grid's border (np.gradient's, at those voxels only)."""
    out = np.empty((len(idx), 3))
    for a in range(3):
        up, down = idx.copy(), idx.copy()
        up[:, a] = np.minimum(up[:, a] + 1, field.shape[a] - 1)
        down[:, a] = np.maximum(down[:, a] - 1, 0)
        out[:, a] = (field[tuple(up.T)].astype(np.float64) - field[tuple(down.T)]) / ((up[:, a] - down[:, a]) * h)
    return out


def _smoothstep(t):
    """3t^2 - 2t^3 of t clipped to [0, 1] (two temporaries of t's size, not four)."""
    t = np.clip(t, 0.0, 1.0)
    out = t * t
    t *= -2.0
    t += 3.0
    out *= t
    return out


def registration(
    g: np.ndarray,
    phi_m: np.ndarray,
    phi_h: np.ndarray,
    grid: Grid,
    separation: np.ndarray,
    amplitude: float,
    feature: float,
    seed: int,
) -> tuple[np.ndarray, dict]:
    """The side field with the registration noise added (step 3), and a report.

    The noise (feature size `feature`, at most `amplitude` mm) is added where the weight w (a
    smoothstep up from 2 voxels off the object and inside H's boundary, over max(feature / 2, 3
    voxels)) is positive; at each of those voxels its amplitude is cut so that the surface's tilt
    by the noise, atan(a * slope), stays within REGISTRATION_DRAFT_SAFETY of the draft margin
    along the separation (the normal's component along it: the piece must still come off), and
    every voxel keeps its sign: the surface moves between the voxel centres it already passed
    between (up to about a voxel), never across one, so the pieces keep the proven topology.
    One kernel over the zone (kernels/noise.displace; no per-voxel temporaries: the zone is most
    of the silicone, 13.5 M voxels on the knot at 0.5 mm).

    separation : (3,) the direction piece 2 leaves piece 1 along (d2 - d1, normalised)."""
    h = grid.voxel_size
    fade = max(feature / 2.0, 3.0 * h)
    start = 2.0 * h
    w = np.empty(g.shape, dtype=np.float32)
    for i in range(0, g.shape[0], 16):  # slab by slab: the weights' temporaries stay small
        wm = _smoothstep((phi_m[i : i + 16] - start) / fade)
        wm *= _smoothstep((-phi_h[i : i + 16] - start) / fade)
        w[i : i + 16] = wm
    del wm
    zone = np.flatnonzero(w > 0)
    out = g.copy()
    report = {"amplitude_mm": amplitude, "feature_mm": feature, "seed": int(seed), "fade_mm": round(fade, 3)}
    if len(zone) == 0 or amplitude <= 0:
        report["displaced_voxels"] = 0
        return out, report
    # slope of the noise per unit amplitude, measured on these points (central differences; on
    # every k-th of them beyond 200 000: a percentile needs no more)
    step = 0.25 * feature
    xs = grid.index_to_world(np.stack(np.unravel_index(zone[:: max(len(zone) // 200_000, 1)], g.shape), axis=1))
    grad = np.stack(
        [(perlin(xs + step * e, seed, feature) - perlin(xs - step * e, seed, feature)) / (2 * step) for e in np.eye(3)],
        axis=1,
    )
    slope = float(np.percentile(np.linalg.norm(grad, axis=1), 99.5)) if len(grad) else 0.0
    sep = np.asarray(separation, dtype=np.float64)
    sep = sep / np.linalg.norm(sep)
    eps = np.float32(config.SIDE_FIELD_SIGN_MARGIN * h)
    biggest, clamped, steep = displace(
        np.ascontiguousarray(g),
        w,
        zone,
        np.asarray(grid.origin, dtype=np.float64),
        float(h),
        permutation(seed),
        _GRAD,
        float(feature),
        sep,
        float(amplitude),
        float(config.REGISTRATION_DRAFT_SAFETY),
        max(slope, 1e-12),
        eps,
        out,
    )
    report.update(
        {
            "displaced_voxels": int(len(zone)),
            "max_displacement_mm": round(float(biggest), 3),
            "clamped_share": round(int(clamped) / len(zone), 4),
            "noise_slope_per_mm": round(slope, 4),
            "steep_share": round(int(steep) / len(zone), 4),
        }
    )
    return out, report


def extend_grid(grid: Grid, lo: np.ndarray, hi: np.ndarray, voxel_size: float | None = None) -> Grid:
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


def offset_in(small: Grid, big: Grid) -> tuple[int, int, int] | None:
    """Integer index of `small`'s voxel (0, 0, 0) in `big`, when they share a lattice; else None."""
    if abs(small.voxel_size - big.voxel_size) > 1e-12 * big.voxel_size:
        return None
    d = (np.asarray(small.origin) - np.asarray(big.origin)) / big.voxel_size
    k = np.rint(d)
    if np.any(np.abs(d - k) > 1e-6):
        return None
    return tuple(int(v) for v in k)


def resample(field: np.ndarray, src: Grid, dst: Grid, fill: float) -> np.ndarray:
    """`field` on `dst`: an exact copy when the grids share a lattice, `fill` outside `src`; else
    its trilinear interpolation, extended by its border values beyond `src`."""
    off = offset_in(src, dst)
    if off is not None:
        out = np.full(dst.shape, fill, dtype=np.float32)
        s_lo = [max(0, -o) for o in off]
        d_lo = [max(0, o) for o in off]
        n = [min(src.shape[a] - s_lo[a], dst.shape[a] - d_lo[a]) for a in range(3)]
        if min(n) > 0:
            out[d_lo[0] : d_lo[0] + n[0], d_lo[1] : d_lo[1] + n[1], d_lo[2] : d_lo[2] + n[2]] = field[
                s_lo[0] : s_lo[0] + n[0], s_lo[1] : s_lo[1] + n[1], s_lo[2] : s_lo[2] + n[2]
            ]
        return out

    # dst's voxel (i, j, k) in src's index space: start + (i, j, k) * step
    start = src.world_to_index(np.asarray(dst.origin, dtype=np.float64)[None])[0]
    return resample_trilinear(
        np.ascontiguousarray(field, dtype=np.float32),
        start.astype(np.float64),
        float(dst.voxel_size / src.voxel_size),
        np.asarray(dst.shape, dtype=np.int64),
    )


def split_field(g: np.ndarray, phi_h: np.ndarray, grid: Grid, fab: Grid, wall: float) -> np.ndarray:
    """G on the fabrication grid (step 4): g inside H and within SEAM_KEEP_VOXELS outside it;
    further out, g at the nearest voxel of H (for a convex H, the closest point), smoothed by
    SHELL_SPLIT_SMOOTHING voxels (blended in over the next SEAM_KEEP_VOXELS) so
    that the voxel steps of the seam do not become ridges of the extruded split, and by three
    times that from `wall` mm out (the flange), blended in between. The extension is computed
    on every SHELL_SPLIT_COARSENING-th voxel and interpolated: it is smooth there anyway."""

    G = resample(g, grid, fab, fill=0.0)
    inside = resample((phi_h < 0).astype(np.float32), grid, fab, fill=0.0) > 0.5
    if not inside.any() or inside.all():
        return G
    c = config.SHELL_SPLIT_COARSENING
    Gc = np.ascontiguousarray(G[::c, ::c, ::c])
    ic = inside[::c, ::c, ::c]
    dist, near = edt.nearest(ic)
    oc = ~ic
    Gc[oc] = Gc.reshape(-1)[near[oc]]
    del near
    sig = config.SHELL_SPLIT_SMOOTHING / c
    near = ndimage.gaussian_filter(Gc, sig, mode="nearest")
    far = ndimage.gaussian_filter(Gc, 3 * sig, mode="nearest")
    w = _smoothstep((dist * (c * fab.voxel_size) / max(wall, fab.voxel_size)).astype(np.float32))
    blend = np.ascontiguousarray((1 - w) * near + w * far, dtype=np.float32)
    # next to H keep g itself (the labels extended by nearest label): a cell that straddles dH
    # must see values that agree with the labels inside, or it grows slivers of a side there
    ph = resample(phi_h, grid, fab, fill=np.float32(1e6))
    keep = config.SEAM_KEEP_VOXELS * fab.voxel_size
    return blend_upsampled(G, blend, float(c), inside, ph, keep)


def ambiguous_corners(negative: np.ndarray) -> np.ndarray:
    """Voxels at the corners of the grid's ambiguous cells for a sign pattern (True: negative):
    faces whose diagonals have the same sign and differ from each other (checkerboards), and
    2x2x2 cells where exactly two opposite corners differ from the other six. There the surface
    of a field can join the diagonal voxels or not; everywhere else its topology is the voxels'.
    (kernels.ambiguity.ambiguity_marks: one pass, a byte per voxel.)"""

    return ambiguity_marks(np.ascontiguousarray(negative, dtype=bool))


def separate(F: np.ndarray, h: float, inplace: bool = False) -> tuple[np.ndarray, int]:
    """The field F (negative inside a region) with its region kept apart across every ambiguous
    face or cell: at their corners the region's own voxels get a small value and the others a
    large one, so that marching cubes joins the region's voxels only along grid edges (the
    6-connected voxel complex the release check proved a ball). Where the two sides' fields are
    both so separated, they leave a void between them rather than a handle in one of them.
    Returns (field (F itself with `inplace`), number of voxels changed)."""

    own = inplace and F.dtype == np.float32 and F.flags.c_contiguous
    out = F if own else np.array(F, dtype=np.float32, order="C")
    n = separate_field(out, np.float32(-config.SIDE_FIELD_SIGN_MARGIN * h), np.float32(config.AMBIGUITY_LARGE * h))
    if inplace and not own:
        F[...] = out
        out = F
    return out, int(n)


def doubled(F: np.ndarray) -> np.ndarray:
    """F on the lattice twice as fine (2n - 1 points per axis): the original values at the even
    points, their trilinear interpolation at the others (kernels.resampling.doubled_field: one
    pass, the output the only array it makes)."""

    return doubled_field(np.ascontiguousarray(F, dtype=np.float32))


def cut_membranes(D: np.ndarray, F: np.ndarray, membrane_edges: list, h: float, wall: float) -> int:
    """Realise membrane cuts in a piece's field on the doubled lattice (in place): every cell of
    the voxel complex that holds a cut edge - the edge, the four squares and the four cubes
    around it - gets a positive value, so that marching cubes makes a slit there: the piece
    keeps the complex's topology, cut for cut. The value sets the slit's width along the edge:
    `wall` where the lattice allows (up to about a voxel).

    membrane_edges : three (k_a, 3) int arrays, the voxel (lower end) of each cut edge per axis.
    Returns the number of doubled points set."""
    ratio = min(wall / max(h - wall, 1e-9), config.SLIT_RATIO_MAX)
    shape = np.asarray(D.shape)
    count = 0
    for a, ijk in enumerate(membrane_edges):
        if len(ijk) == 0:
            continue
        e = np.eye(3, dtype=np.int64)[a]
        u = F[tuple(ijk.T)]
        v = F[tuple((ijk + e).T)]
        value = (np.maximum(np.abs(u), np.abs(v)) * ratio + 0.01 * h).astype(np.float32)
        b, c = [x for x in range(3) if x != a]
        eb, ec = np.eye(3, dtype=np.int64)[b], np.eye(3, dtype=np.int64)[c]
        base = 2 * ijk + e
        offsets = (
            [np.zeros(3, np.int64)]
            + [s * eb for s in (1, -1)]
            + [s * ec for s in (1, -1)]
            + [sb * eb + sc * ec for sb in (1, -1) for sc in (1, -1)]
        )
        for off in offsets:
            q = base + off
            ok = np.all((q >= 0) & (q < shape), axis=1)
            np.maximum.at(D, tuple(q[ok].T), value[ok])
            count += int(ok.sum())
    return count


def enforce_complex(
    D: np.ndarray, F: np.ndarray, membrane_edges: list, h: float, reach: int = 2, places: np.ndarray | None = None
) -> int:
    """Near the membranes (within `reach` voxels of a cut edge), the doubled field's signs made
    those of the piece's voxel complex exactly (in place): a doubled point is inside when the cell
    it stands for - voxel, edge, square or cube - has all its voxels in the piece (F < 0) and no
    cut edge (the cut stars are set by cut_membranes, after this). There the parting surface
    passes through the cells' middles instead of where the smooth field puts it, and the two
    pieces leave a hair's breadth between them: the price of cutting exactly what the release
    check cut. Elsewhere the smooth field is left as it is, but at `places` (a voxel mask, from
    topology_places: where it changed the topology away from the membranes). Returns the points
    changed."""
    ends = [e for e in membrane_edges if len(e)]
    if not ends and places is None:
        return 0
    zone = np.zeros(F.shape, dtype=bool)
    for a, ijk in enumerate(membrane_edges):
        if len(ijk):
            zone[tuple(ijk.T)] = True
            zone[tuple((ijk + np.eye(3, dtype=np.int64)[a]).T)] = True
    if ends:
        # within `reach` voxels along every axis: `reach` dilations by the 3 x 3 x 3 cube, as one
        # separable maximum filter (a third of the time)
        zone = ndimage.maximum_filter(zone, size=2 * reach + 1, mode="constant", cval=False)
    if places is not None:
        zone |= places
    return int(complex_signs(D, np.ascontiguousarray(F < 0), zone, np.float32(config.SIDE_FIELD_SIGN_MARGIN * h)))


def topology_places(D: np.ndarray, F: np.ndarray, gap: int = 2, grow: int = 0) -> tuple[np.ndarray | None, int, int]:
    """The voxels where the doubled field's negative set D < 0 has another topology than the
    voxel complex of F < 0 (a handle the smooth field makes across a thin fin of the other side,
    say): the clusters (voxels within `gap` of each other) of kernels.cubical.euler_excess
    whose Euler characteristic differs from the complex's, each grown by 1 + `grow` voxels beyond
    `gap`. Returns (mask or None, the number of such places, their Euler characteristic in
    excess)."""

    ex = euler_excess(D, F < 0)
    nz = np.argwhere(ex)
    if len(nz) == 0:
        return None, 0, 0
    pad = 2 * gap + 2 + grow  # room for both dilations
    lo = np.maximum(nz.min(axis=0) - pad, 0)
    hi = np.minimum(nz.max(axis=0) + pad + 1, F.shape)
    box = tuple(slice(a, b) for a, b in zip(lo, hi))
    e = ex[box]
    del ex
    cube = np.ones((3, 3, 3), bool)
    lab, n = ndimage.label(ndimage.binary_dilation(e != 0, cube, iterations=gap))
    sums = ndimage.sum_labels(e, lab, index=np.arange(1, n + 1))
    bad = np.flatnonzero(sums != 0) + 1
    if len(bad) == 0:
        return None, 0, 0
    out = np.zeros(F.shape, dtype=bool)
    out[box] = ndimage.binary_dilation(np.isin(lab, bad) & (e != 0), cube, iterations=gap + 1 + grow)
    return out, int(len(bad)), int(sums[bad - 1].sum())


def complex_counts(inside: np.ndarray) -> tuple[int, int]:
    """(components, Euler characteristic) of a voxel set's cubical complex (voxels, the links
    between 6-neighbours, the squares of four and the cubes of eight), by counting
    (kernels.cubical.cubical_counts, and kernels.components.count_components from the runs: no label array)."""

    s = np.ascontiguousarray(inside, dtype=bool)
    V, E, F, C = cubical_counts(s)
    return int(count_components(s)), int(V - E + F - C)
