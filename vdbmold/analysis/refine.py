"""Multiresolution (`--refine N`): the topology decided on a grid N times coarser, the parting
surface refined on the design's own grid in a band round it.

The paper names this its open problem. The topological decisions (which side each region
escapes to, where the membranes go) are cheap and stable on grids of 1.5-2 mm, while the costly
stages (escape distances on every voxel, the loop test) grow faster than the grid; docs/refine.md
has the times and how far the refined parting surface lies from a uniform run's. So:

1. *Coarse grid.* Coarse voxel c covers the fine voxels [N c, N c + N) along each axis, so a
   coarse face is exactly a plane of N x N fine faces and a coarse label an N^3 block of fine
   ones. A coarse voxel is silicone where any of its fine voxels is, so that every fine voxel of
   Omega has a coarse label and the coarse pieces, upsampled and cut back to the fine Omega, have
   the coarse pieces' shape; the object the coarse grid sees is phi_M's block maximum (the fine
   object eroded to the blocks), the hull phi_H's block minimum. Each coarse hull-boundary voxel
   takes the side of the nearest fine one (the fine split, so both grids share one seam); the seam
   zone and the bias are recomputed on the coarse boundary by the same rules.
2. *Coarse analysis.* Escape distances, the loop test and the release check with its repairs
   run on the coarse grid, exactly as a uniform run at N h would.
3. *Refinement of the labels.* The fine voxels within REFINE_BAND coarse voxels of the coarse
   parting surface form the band. Escape distances are solved again on the fine grid in the band
   alone, starting from its rim: each fine voxel just outside the band is a source whose starting
   distance is the coarse escape distance interpolated there and whose side is its coarse side
   (the boundary values from the coarse solution), together with the fine escape targets inside
   the band. Each band voxel then moves to the side of the front that reached it first, but only
   where the move keeps both pieces' topology (a simple voxel, kernels/simple_points.py), in passes until
   nothing moves: the fine pieces keep the coarse pieces' Betti numbers, so the balls stay balls
   and no tunnel needs cutting on the fine grid.
4. *Membranes.* The coarse membranes (loop test plus the coarse repairs) become their fine faces,
   kept between two fine voxels of one side; the moves of step 3 treat them as cuts.

The fine release stage still checks the fine pieces (and repairs what it finds: where cutting
the coarse blocks back to the fine Omega changed a piece, on a grid too coarse for the object).
Outside the band the fine escape distance is the coarse one (constant over each block): it only
feeds escape.vdb. Everything after the release stage runs on the fine grid as usual.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from vdbmold import config
from vdbmold.analysis import escape, hull, loop_test, release
from vdbmold.errors import InputError, StageError
from vdbmold.grid import Grid
from vdbmold.kernels.simple_points import fins, flip_simple
from vdbmold.state import Design


def coarse_grid(grid: Grid, n: int) -> Grid:
    """The grid `n` times coarser whose voxel c covers the fine voxels [n c, n c + n) per axis."""
    if int(n) != n or n < 2:
        raise InputError(f"refine must be a whole number >= 2, got {n}")
    n = int(n)
    shape = tuple(-(-int(s) // n) for s in grid.shape)
    origin = tuple(float(o) + grid.voxel_size * (n - 1) / 2 for o in grid.origin)
    return Grid(grid.voxel_size * n, origin, shape)


def pool(field: np.ndarray, n: int, how: str) -> np.ndarray:
    """`field` (fine) over the coarse voxels of coarse_grid(., n): the largest ("max") or smallest
    ("min") fine value in each n^3 block, or whether any is true ("any", bool fields). The fine
    grid is extended by its edge values where the last coarse block sticks out."""
    f = np.asarray(field)
    cs = [-(-s // n) for s in f.shape]
    if how not in ("any", "max", "min"):
        raise ValueError(f"pool: how must be any, max or min, got {how!r}")
    fp = np.pad(f, [(0, n * c - s) for c, s in zip(cs, f.shape)], mode="edge")
    op = {"any": np.logical_or, "max": np.maximum, "min": np.minimum}[how]
    out = None
    for dx in range(n):  # n^3 strided views of the blocks' corners: one pass over the grid
        for dy in range(n):
            for dz in range(n):
                v = fp[dx::n, dy::n, dz::n]
                out = v.copy() if out is None else op(out, v, out=out)
    if how == "any":
        return out.astype(bool)
    return np.ascontiguousarray(out, dtype=np.float32)


def upsample(coarse: np.ndarray, n: int, shape: tuple) -> np.ndarray:
    """Each coarse voxel's value over its n^3 fine voxels, cropped to the fine `shape`."""
    a = np.asarray(coarse)
    for ax in range(3):
        a = np.repeat(a, n, axis=ax)
    return np.ascontiguousarray(a[: shape[0], : shape[1], : shape[2]])


def upsample_edges(coarse: np.ndarray, a: int, n: int, shape: tuple) -> np.ndarray:
    """Coarse flags on the edges along axis `a` on the fine grid: the coarse face between coarse
    voxels c and c + e_a is the plane of n x n fine faces between n c + n - 1 and n c + n."""
    fshape = list(shape)
    fshape[a] -= 1
    fine = np.zeros(fshape, dtype=bool)
    up = np.asarray(coarse, dtype=bool)
    for ax in range(3):
        if ax != a:
            up = np.repeat(up, n, axis=ax)
    pos = n * np.arange(up.shape[a]) + n - 1
    keep = pos < fshape[a]
    src = [slice(0, fshape[0]), slice(0, fshape[1]), slice(0, fshape[2])]
    src[a] = np.flatnonzero(keep)
    dst = [slice(None)] * 3
    dst[a] = pos[keep]
    fine[tuple(dst)] = up[tuple(src)]
    return fine


def _pair(arr, a):
    lo = [slice(None)] * 3
    hi = [slice(None)] * 3
    lo[a] = slice(0, -1)
    hi[a] = slice(1, None)
    return arr[tuple(lo)], arr[tuple(hi)]


@dataclass
class Coarse:
    """The coarse grid's analysis (steps 1-2 of the module's docstring)."""

    grid: Grid
    n: int
    object_sdf: np.ndarray
    hull_sdf: np.ndarray
    omega: np.ndarray
    exit_points: np.ndarray
    escape: escape.Escape
    report: dict
    side: np.ndarray = None  # the coarse sides after the release repairs
    membrane: tuple = None  # the coarse membrane cut flags after the release repairs
    cuts_report: dict = None
    fine_membrane: tuple = None  # the membranes carried to the fine grid (refine_escape)


def coarse_escape(design: Design, n: int) -> Coarse:
    """Steps 1-2 up to the escape distances: the coarse fields, Omega, hull boundary and its split
    (from the fine split), the coarse escape distances."""
    p = design.params
    g = design.grid
    gc = coarse_grid(g, n)
    t0 = time.perf_counter()
    # a coarse voxel is silicone where any of its fine voxels is (so every fine voxel of Omega
    # has a coarse label and a coarse membrane face covers every fine face it should); the object
    # it sees is the fine one eroded to the blocks (phi_M's block maximum), the hull the fine one
    # grown to the blocks (phi_H's block minimum)
    omega = pool(design.omega, n, "any")
    phi_m = pool(design.object_sdf, n, "max")
    phi_h = pool(design.hull_sdf, n, "min")
    if int(omega.sum()) < config.MIN_SILICONE_VOXELS:
        raise StageError(
            f"--refine {n}: the coarse grid ({gc.voxel_size:.3g} mm) holds only {int(omega.sum())} "
            f"silicone voxels; use a smaller --refine or a smaller --voxel-size"
        )
    cb = hull.hull_boundary(omega, phi_h, phi_m, gc)
    fb = design.hull_boundary
    _, nearest = cKDTree(fb.point).query(cb.point, workers=-1)
    side_b = np.asarray(design.hull_side)[nearest]
    zone = design.hull_report["seam_zone_mm"]
    target = hull.seam_distance(cb, side_b, gc, upper=zone) >= zone
    for s in (1, 2):
        if not np.any(target & (side_b == s)):
            raise StageError(
                f"--refine {n}: on the coarse grid ({gc.voxel_size:.3g} mm) side {s} of the hull has "
                f"no escape target outside the seam zone; use a smaller --refine or --seam-zone"
            )
    if p["escape_bias"] == "offset":
        bias = hull.offset_bias(cb.object_distance, design.hull_report["offset_radius_R"], p["epsilon"])
    else:
        bias = np.zeros(len(cb.ijk))
    t1 = time.perf_counter()
    esc = escape.escape_distances(
        omega, phi_m, cb.ijk[target], side_b[target], bias[target], gc, p["epsilon"], p["escape_solver"]
    )
    t2 = time.perf_counter()
    report = {
        "factor": n,
        "coarse_voxel_size": gc.voxel_size,
        "coarse_shape": list(gc.shape),
        "coarse_omega_voxels": int(omega.sum()),
        "coarse_escape_targets": int(target.sum()),
        "timings": {"coarse_fields": round(t1 - t0, 3), "coarse_escape": round(t2 - t1, 3)},
    }
    return Coarse(
        grid=gc,
        n=n,
        object_sdf=phi_m,
        hull_sdf=phi_h,
        omega=omega,
        exit_points=cb.point[target],
        escape=esc,
        report=report,
    )


def band(side_c: np.ndarray, n: int, omega: np.ndarray, width: int) -> np.ndarray:
    """The fine voxels of Omega within `width` coarse voxels of the coarse parting surface."""
    near = np.zeros(side_c.shape, dtype=bool)
    for a in range(3):
        s0, s1 = _pair(side_c, a)
        diff = (s0 > 0) & (s1 > 0) & (s0 != s1)
        lo, hi = _pair(near, a)
        lo |= diff
        hi |= diff
    if width > 0 and near.any():
        near = ndimage.binary_dilation(near, ndimage.generate_binary_structure(3, 1), iterations=width)
    return upsample(near, n, omega.shape) & omega


def _interp_masked(values, mask, ijk_c) -> np.ndarray:
    """Trilinear interpolation of `values` at fractional indices `ijk_c` (m, 3), over the voxels
    of `mask` only (weights renormalised; the nearest masked voxel's value where none is near)."""
    v = np.where(mask, values, 0).astype(np.float64)
    w = mask.astype(np.float64)
    coords = np.asarray(ijk_c, dtype=np.float64).T
    num = ndimage.map_coordinates(v, coords, order=1, mode="nearest")
    den = ndimage.map_coordinates(w, coords, order=1, mode="nearest")
    out = np.empty(len(num))
    ok = den > 1e-6
    out[ok] = num[ok] / den[ok]
    if not ok.all():
        pts = np.argwhere(mask)
        _, j = cKDTree(pts).query(coords.T[~ok])
        out[~ok] = v[tuple(pts[j].T)]
    return out


def refine_escape(design: Design, coarse: Coarse) -> tuple[escape.Escape, tuple, dict]:
    """Steps 3-4: the fine sides (and escape distances) from the coarse solution, solved again in
    the band, and the coarse membranes on the fine grid. A band voxel moves to the side the fine
    distances give it only where that keeps both pieces' topology (kernels/simple_points.py): the
    coarse pieces, membranes included, are balls, and so stay the fine ones. Returns (Escape on
    the fine grid, fine membrane cut flags, report). Escape.exit and .parent are None: the loop
    test ran on the coarse grid."""
    g = design.grid
    n = coarse.n
    t0 = time.perf_counter()
    omega = design.omega
    ce = coarse.escape
    side_c = coarse.side if coarse.side is not None else ce.side
    # every fine voxel of Omega lies in a coarse voxel of Omega (pool "any"), so each has a side
    side = upsample(side_c, n, g.shape)
    side[~omega] = 0
    membrane = transfer_membranes(_coarse_membranes(coarse, side_c), n, side)
    b = band(side_c, n, omega, config.REFINE_BAND)
    rim, sources = _band_sources(design, coarse, b, side)
    src_ijk = sources[0]
    t1 = time.perf_counter()
    band_voxels = int(b.sum())
    distance = upsample(ce.distance, n, g.shape).astype(np.float32)
    if band_voxels and len(src_ijk):
        want, moved, fin_moves, t2 = _move_band_voxels(design, b | rim, b, sources, side, membrane, distance)
    else:
        want = moved = fin_moves = 0
        t2 = time.perf_counter()
    t3 = time.perf_counter()
    distance[~omega] = 0
    membrane = tuple(m & (f0 == f1) for m, (f0, f1) in zip(membrane, (_pair(side, a) for a in range(3))))
    esc = escape.Escape(
        distance=distance,
        exit=None,
        side=side,
        parent=None,
        sources=int(ce.sources),
        unreached=int((omega & (side == 0)).sum()),
    )
    report = {
        "band_voxels": band_voxels,
        "band_share_of_omega": round(band_voxels / max(1, int(omega.sum())), 4),
        "band_sources": int(len(src_ijk)),
        "band_voxels_to_move": int(want),
        "band_voxels_moved": moved,
        "band_voxels_kept_for_topology": int(want - moved),
        "fin_voxels_moved": int(fin_moves),
        "timings": {
            "band": round(t1 - t0, 3),
            "band_escape": round(t2 - t1, 3),
            "topology_preserving_moves": round(t3 - t2, 3),
        },
    }
    return esc, membrane, report


def _coarse_membranes(coarse: Coarse, side_c: np.ndarray) -> tuple:
    """The coarse membrane cut flags after the release repairs, none where they did not run."""
    if coarse.membrane is not None:
        return coarse.membrane
    return tuple(np.zeros(tuple(s - (a == ax) for ax, s in enumerate(side_c.shape)), bool) for a in range(3))


def _band_sources(design: Design, coarse: Coarse, b: np.ndarray, side: np.ndarray) -> tuple:
    """Step 3's sources: each fine voxel of Omega just outside the band `b`, starting at the
    coarse escape distance interpolated there with its coarse side, and the fine escape targets
    inside the band. Returns (the voxels just outside the band, (ijk (s, 3), side (s,) int8,
    starting distance (s,)))."""
    n = coarse.n
    ce = coarse.escape
    rim = ndimage.binary_dilation(b, ndimage.generate_binary_structure(3, 1)) & design.omega & ~b
    rim_ijk = np.argwhere(rim)
    # fine centre i lies at coarse fractional index (i - (n - 1) / 2) / n
    rim_t = _interp_masked(ce.distance, coarse.omega & (ce.side > 0), (rim_ijk - (n - 1) / 2) / n)
    bd = design.hull_boundary
    t = design.escape_targets
    tij = bd.ijk[t]
    in_band = b[tuple(tij.T)]
    src_ijk = np.concatenate([rim_ijk, tij[in_band]])
    src_side = np.concatenate([side[rim], np.asarray(design.hull_side)[t][in_band]]).astype(np.int8)
    src_bias = np.concatenate([rim_t, np.asarray(design.escape_bias)[t][in_band]])
    return rim, (src_ijk, src_side, src_bias)


def _move_band_voxels(
    design: Design,
    domain: np.ndarray,
    b: np.ndarray,
    sources: tuple,
    side: np.ndarray,
    membrane: tuple,
    distance: np.ndarray,
) -> tuple:
    """Step 3's moves: the fine escape distances over `domain` (the band and its rim) from the
    `sources`, written into `distance` in the band `b`; then each band voxel moved to the side of
    the front that reached it first where that keeps both pieces' topology, and the fins cleared
    (`side` in place). Returns (voxels that would move, voxels moved, fin voxels moved, the time
    the fine escape distances were done)."""
    p = design.params
    src_ijk, src_side, src_bias = sources
    fe = escape.escape_distances(
        domain, design.object_sdf, src_ijk, src_side, src_bias, design.grid, p["epsilon"], p["escape_solver"]
    )
    got = b & (fe.side > 0)
    distance[got] = fe.distance[got]
    cand = np.argwhere(got & (fe.side != side))
    t2 = time.perf_counter()
    moved = int(
        flip_simple(
            side,
            *[np.ascontiguousarray(m) for m in membrane],
            cand.astype(np.int64),
            fe.side[tuple(cand.T)].astype(np.int8),
            config.REFINE_FLIP_PASSES,
        )
    )
    del fe
    fin_moves = clear_fins(side, membrane, b, config.REFINE_FIN_ROUNDS)
    return len(cand), moved, fin_moves, t2


def clear_fins(side: np.ndarray, membrane: tuple, within: np.ndarray, rounds: int) -> int:
    """Fins of one piece into the other (kernels/simple_points.fins) within `within` moved to the other
    piece where that keeps both pieces' topology (kernels/simple_points.flip_simple), in rounds (a move
    can leave a new fin behind; two fins can trade places for ever: `rounds` caps it). In place;
    returns the moves."""
    total = 0
    mem = [np.ascontiguousarray(m) for m in membrane]
    within = np.ascontiguousarray(within)
    for _ in range(rounds):
        cand, to = fins(side, within)
        if len(cand) == 0:
            break
        moved = int(flip_simple(side, *mem, cand, to, config.REFINE_FLIP_PASSES))
        total += moved
        if moved == 0:
            break
    return total


def coarse_release(design: Design, coarse: Coarse) -> None:
    """Step 2's loop test and release repairs on the coarse grid: fills coarse.side, .membrane and
    .cuts_report."""
    p = design.params
    gc = coarse.grid
    ce = coarse.escape
    t0 = time.perf_counter()
    pcuts = escape.parting_cut(ce.side)
    if p["membranes"]:
        extra, loop_report = loop_test.additional_membranes(
            ce.side, ce.exit, ce.parent, coarse.exit_points, coarse.object_sdf, coarse.hull_sdf, pcuts, gc
        )
    else:
        extra = tuple(np.zeros_like(c) for c in pcuts)
        loop_report = {"candidates": 0, "membrane_edges": 0, "skipped": "--no-membranes"}
    t1 = time.perf_counter()
    near = coarse.object_sdf < 1.5 * gc.voxel_size
    side_c, _, membrane_c, pieces_c, rel = release.make_release(
        ce.side, extra, near, cut_tunnels=p["membranes"], voxel_size=gc.voxel_size, origin=gc.origin
    )
    t2 = time.perf_counter()
    report = dict(loop_report)
    report["coarse"] = {
        "grid": gc.to_dict(),
        "membrane_edges": int(sum(m.sum() for m in membrane_c)),
        "pieces_betti": [pc["betti"] for pc in pieces_c],
        "balls": rel["balls"],
        "release_steps": [s["step"] for s in rel["steps"]],
    }
    coarse.side = side_c
    coarse.membrane = membrane_c
    coarse.cuts_report = report
    coarse.report["timings"].update(coarse_loop_test=round(t1 - t0, 3), coarse_release=round(t2 - t1, 3))
    coarse.escape = dataclasses.replace(ce, exit=None, parent=None)  # the paths are done with


def coarse_cuts(design: Design, coarse: Coarse) -> tuple[tuple, dict]:
    """The cuts stage's share: the coarse loop test's and release's report, with the fine membrane
    edge count (the membranes were carried to the fine grid with the sides, refine_escape)."""
    report = dict(coarse.cuts_report)
    report["membrane_edges"] = int(sum(f.sum() for f in coarse.fine_membrane))
    report["timings"] = {k: coarse.report["timings"][k] for k in ("coarse_loop_test", "coarse_release")}
    return coarse.fine_membrane, report


def transfer_membranes(membrane_c: tuple, n: int, side: np.ndarray) -> tuple:
    """The coarse membrane faces on the fine grid (step 4): each becomes its n x n fine faces
    (upsample_edges), kept between two fine voxels of one side."""
    out = []
    for a, m in enumerate(membrane_c):
        f0, f1 = _pair(side, a)
        out.append(upsample_edges(m, a, n, side.shape) & (f0 > 0) & (f0 == f1))
    return tuple(out)


def agreement(side_uniform: np.ndarray, side_refined: np.ndarray, voxel_size: float) -> dict:
    """How a refined run's sides agree with a uniform run's on the same (fine) grid: the share of
    Omega (voxels either run labels) with the same side, and the distances (in fine voxels) from
    each run's parting faces to the other's nearest: median, 95th percentile, largest, and the
    share within one voxel, both ways."""
    a = np.asarray(side_uniform)
    b = np.asarray(side_refined)
    if a.shape != b.shape:
        raise InputError(f"agreement: the two side grids differ in shape ({a.shape} and {b.shape})")
    omega = (a > 0) | (b > 0)
    out = {
        "omega_voxels": int(omega.sum()),
        "same_side_share": float(((a == b) & omega).sum() / max(1, int(omega.sum()))),
    }
    faces = [_parting_face_centres(s) for s in (a, b)]
    for name, (p, q) in (("refined_to_uniform", (faces[1], faces[0])), ("uniform_to_refined", (faces[0], faces[1]))):
        if not len(p) or not len(q):
            out[name] = None
            continue
        d, _ = cKDTree(q).query(p)
        out[name] = {
            "median": float(np.median(d)),
            "p95": float(np.percentile(d, 95)),
            "max": float(d.max()),
            "within_one_voxel": float((d <= 1.0 + 1e-9).mean()),
        }
    out["voxel_size"] = float(voxel_size)
    return out


def _parting_face_centres(side) -> np.ndarray:
    """Centres (in voxel units) of the faces between voxels of sides 1 and 2."""
    pts = []
    for a, c in enumerate(escape.parting_cut(side)):
        ijk = np.argwhere(c).astype(np.float64)
        ijk[:, a] += 0.5
        pts.append(ijk)
    return np.concatenate(pts) if pts else np.zeros((0, 3))
