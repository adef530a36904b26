"""The checks of the parts as `vdbmold design` builds them (stage 9): those of checks.py, which
`vdbmold check` runs on a design folder's STL files too, and those that need what the build
knows besides the meshes:

- Each silicone piece as built, with its channels plugged: one body with Euler characteristic 2
  (the release proof on the mesh), and the acceptance of a piece on the exact path
  (piece_problems).
- The fill: the pieces, the object, the slits and the channels fill H (volume within
  FILL_TOLERANCE).
- Walls: the local thickness of each part from rays cast inward from its surface (a BVH of its
  triangles, kernels/rays.py), against the minimums in config.
- Fidelity of the cavity: the distance from the input surface to the pieces' inner faces
  (samples of the input's triangles, away from slits and channels), point to triangle.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from vdbmold import config
from vdbmold import params as params_mod
from vdbmold.analysis.cut_mesh import TAG_MEMBRANE
from vdbmold.geometry import closest_on_triangles
from vdbmold.grid import Grid
from vdbmold.kernels.rays import build_bvh, first_hits
from vdbmold.parts import checks
from vdbmold.parts.meshes import (
    MeshCounts,
    TriMesh,
    concat,
    counts,
    cropped_manifold,
    drop_small_bodies,
    slicer_mesh,
    union,
)
from vdbmold.parts.part import object_mesh
from vdbmold.state import Design

if TYPE_CHECKING:  # manifold3d is imported late (meshes._manifold3d): for the annotations only
    from manifold3d import Manifold


def piece_problems(
    base: Manifold, piece: Manifold, crumb: float, h: float
) -> tuple[list, TriMesh | None, MeshCounts | None]:
    """Why a piece is not acceptable: not one closed manifold body, or (channels plugged) not a
    ball. Returns (problems, the piece's mesh as a slicer reads it, the counts of its base for
    verify (plugged_counts); None for both when it is empty)."""
    out = []
    if base.is_empty() or piece.is_empty():
        return ["empty"], None, None
    base_mesh = slicer_mesh(base)
    bm = drop_small_bodies(base_mesh, crumb)[0]
    c = counts(bm, welded=True)
    if c.bodies != 1:
        out.append(f"{c.bodies} bodies")
    if c.euler != 2:
        out.append(f"Euler characteristic {c.euler} with the channels plugged, not 2")
    pm = slicer_mesh(piece.simplify(config.PART_TOLERANCE))
    fc, fp = checks.part_problems(drop_small_bodies(pm, crumb)[0])
    out += fp
    return out, pm, plugged_counts(base_mesh, h)


def plugged_counts(base_mesh: TriMesh, h: float) -> MeshCounts:
    """The counts of a piece with its channels plugged (its base, as a slicer reads it) for the
    release proof's check (verify): without the bodies below CRUMB_VOXELS analysis voxels."""
    return counts(drop_small_bodies(base_mesh, config.CRUMB_VOXELS * h**3)[0])


def verify(design: Design, parts: dict, report: dict) -> tuple[list, dict]:
    """Every check of the parts (checks.py, which `vdbmold check` runs too) and the measures
    reported with them: the release proof with the channels plugged, the fill of H, the walls'
    thickness and the cavity's fidelity. `parts` and `report` are build's.
    Returns (checks list, details dict)."""
    p = design.params
    h = design.grid.voxel_size
    I = report["_internal"]
    obj = object_mesh(design)
    bores_of = _bores(parts, I["plugged"])
    # the walls and the fidelity (rays and point-triangle distances) on a thread of their own
    # beside the voxel checks, which leave a core idle while they read and write whole grids
    with ThreadPoolExecutor(1) as pool:
        later = pool.submit(
            _measures,
            parts,
            obj,
            [parts[f"silicone_{k}"].mesh for k in (1, 2)],
            design.grid,
            _exclusion(report, p["membrane_wall"], h),
            p["min_silicone"],
            params_mod.min_wall(p),
        )
        chk, det = checks.fabrication_checks(
            {n: pt.mesh for n, pt in parts.items()},
            report["channels"],
            obj,
            checks.check_voxel(h, p["pour_diameter"]),
            {n: pt.path for n, pt in parts.items()},
            bores_of,
            p["bed"],
            {n: pt.plan for n, pt in parts.items() if pt.plan is not None},
        )
        det["walls"], det["fidelity"] = later.result()
    chk += _plugged_checks(I["plugged"], det)
    chk.append(_fill_check(design, parts, I, det))
    det["fidelity"]["paths"] = sorted({parts[f"silicone_{k}"].path for k in (1, 2)})
    return chk, det


def _bores(parts: dict, plugged: dict) -> dict:
    """The channel bores through each piece as built: each channel through a piece (a straight
    bore) takes 2 from its Euler characteristic with the channels plugged."""
    return {
        f"silicone_{k}": max((plugged[k].euler - counts(parts[f"silicone_{k}"].mesh).euler) // 2, 0) for k in (1, 2)
    }


def _plugged_checks(plugged: dict, det: dict) -> list:
    """The release proof on the pieces as built: with the channels plugged, one body of Euler
    characteristic 2 each."""
    out = []
    for k in (1, 2):
        c = plugged[k]
        det.setdefault(f"silicone_{k}", {})["euler_channels_plugged"] = c.euler
        out.append(
            {
                "name": f"silicone_{k} with its channels plugged is one body with Euler characteristic 2",
                "ok": c.bodies == 1 and c.euler == 2,
                "detail": f"{c.bodies} body(ies), Euler characteristic {c.euler}",
            }
        )
    return out


def _fill_check(design: Design, parts: dict, I: dict, det: dict) -> dict:
    """The pieces, the object, the slits and the channels fill H (exact volumes; on the voxel
    path the object is phi_M's zero level)."""
    H = I["H"]
    vH = H.volume()
    s = parts["silicone_1"].manifold.volume() + parts["silicone_2"].manifold.volume()
    M = I["M"] if I["M"] is not None else cropped_manifold(design.object_sdf, design.grid, "mc")  # voxel path
    rest = (H ^ union([M, I["resin_cut"]])).volume()
    gap = vH - s - rest  # the slits, and any gap between the pieces
    det["fill"] = {
        "hull_cm3": round(vH / 1000, 3),
        "silicone_cm3": round(s / 1000, 3),
        "object_channels_cm3": round(rest / 1000, 3),
        "slits_and_gaps_cm3": round(gap / 1000, 3),
        "unfilled_share": round(gap / vH, 5),
    }
    return {
        "name": "the silicone pieces, the object, the channels and the slits fill H",
        "ok": abs(gap) <= config.FILL_TOLERANCE * vH,
        "detail": f"the slits and any gaps are {gap / vH:+.3%} of H's {vH / 1000:.1f} cm^3",
    }


def _measures(parts, obj, pieces, grid, exclude, min_silicone, min_wall):
    """(walls, fidelity) of verify: each part's thickness (not the pins') against its minimum
    (`min_silicone` for the silicone pieces, `min_wall` for the printed parts) and the distance
    from the input surface to the pieces."""
    walls = {}
    for name, pt in parts.items():
        if name.startswith("pin_"):
            continue
        th, pts = thickness(pt.mesh, config.THICKNESS_SAMPLES)
        minimum = min_silicone if pt.material == "silicone" else min_wall
        walls[name] = wall_report(th, pts, minimum)
    return walls, fidelity(obj, pieces, grid, exclude, config.FIDELITY_SAMPLES)


def _exclusion(report, wall, h):
    """A function telling which points lie near a slit or a channel (left out of the fidelity)."""
    I = report["_internal"]
    c = I["cut_mesh"]
    mem = c.vertices[np.unique(c.faces[c.tags == TAG_MEMBRANE])] if len(c.faces) else np.zeros((0, 3))
    tree = cKDTree(mem) if len(mem) else None
    chans = [(c.start, c.direction, c.diameter / 2) for c in I["resin"]]

    def exclude(x):
        out = np.zeros(len(x), dtype=bool)
        if tree is not None:
            d, _ = tree.query(x, distance_upper_bound=wall + 2 * h)
            out |= np.isfinite(d)
        for a, u, r in chans:
            v = x - a
            t = v @ u
            perp = np.linalg.norm(v - t[:, None] * u, axis=1)
            out |= (perp < r + 2 * h) & (t > -r - 2 * h)
        return out

    return exclude


def thickness(mesh: TriMesh, samples: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Local thickness at `samples` points of the surface, uniform over its area: the distance
    along the inward normal to the opposite side (segments cast into a BVH of the mesh,
    kernels/rays.py), at most WALL_PROBE.
    Returns (thickness (s,), points (s, 3)), mm."""
    a = mesh.face_areas()
    if len(a) == 0 or a.sum() <= 0:
        return np.zeros(0), np.zeros((0, 3))
    rng = np.random.default_rng(seed)
    # uniform over the area (faces drawn with replacement, a random point of each): drawn without
    # replacement, a share of the faces near theirs favours small faces over large ones (the
    # fine triangles of a piece's slits and lips over its smooth outside)
    pick = np.sort(rng.choice(len(a), size=samples, p=a / a.sum()))
    n = mesh.face_normals()[pick]
    r = rng.random((samples, 2))
    flip = r.sum(axis=1) > 1
    r[flip] = 1 - r[flip]
    t = mesh.vertices[mesh.faces[pick]]
    c = t[:, 0] + r[:, :1] * (t[:, 1] - t[:, 0]) + r[:, 1:] * (t[:, 2] - t[:, 0])
    span = config.WALL_PROBE  # walls thicker than this are thick enough, and long rays are slow
    tri = np.ascontiguousarray(mesh.vertices[mesh.faces], dtype=np.float64)
    t = first_hits(
        tri, *build_bvh(tri), np.ascontiguousarray(c - 1e-4 * n), np.ascontiguousarray(-span * n), 1e-6 / span
    )
    return np.where(np.isfinite(t), t * span, span), c


def wall_report(th: np.ndarray, pts: np.ndarray, minimum: float) -> dict:
    if len(th) == 0:
        return {"thinnest_mm": None}
    i = int(np.argmin(th))
    return {
        "thinnest_mm": round(float(th[i]), 3),
        "thinnest_at": [round(float(x), 2) for x in pts[i]],
        "p1_mm": round(float(np.percentile(th, 1)), 3),
        "median_mm": round(float(np.median(th)), 3),
        "minimum_mm": minimum,
        "share_below_minimum": round(float(np.mean(th < minimum)), 5),
        "samples": int(len(th)),
    }


def closest_distance(points: np.ndarray, mesh: TriMesh, cap: float = np.inf) -> np.ndarray:
    """Distance (mm) from each point to a triangle mesh, exact. Every point of a triangle lies
    within its cover (at most 2 s) of one of its samples (s: the median longest edge; a triangle
    no longer than s is sampled at its centroid, a longer one on a lattice of steps below s along
    its two edges at the vertex facing its longest edge). With d_up the distance to the triangle
    of a point's nearest sample (at least the true distance), the nearest triangle has a sample
    within d_up + its cover: the exact point-triangle distance to every such triangle, the least.
    (An exact object's mesh mixes triangles 10 mm long with the voxel surfaces' half-millimetre
    ones: nearest centroids alone miss the long ones.) Distances of `cap` or more come out as
    some value of at least `cap` (a cheaper search)."""
    p = np.asarray(points, dtype=np.float64)
    t = mesh.vertices[mesh.faces]
    if len(p) == 0:
        return np.zeros(0)
    if len(t) == 0:
        return np.full(len(p), np.inf)
    lengths = np.linalg.norm(t[:, [2, 0, 1]] - t[:, [1, 2, 0]], axis=2)  # edge facing vertex 0, 1, 2
    edge = lengths.max(axis=1)
    s = max(float(np.median(edge)), 1e-9)
    small = edge <= s
    samples, owner = [t[small].mean(axis=1)], [np.flatnonzero(small)]
    big = np.flatnonzero(~small)
    a_i = lengths[big].argmax(axis=1)  # the vertex facing the longest edge
    a = t[big, a_i]
    u = t[big, (a_i + 1) % 3] - a
    v = t[big, (a_i + 2) % 3] - a
    steps = np.unique(np.ceil(1.25 ** np.arange(64)).astype(np.int64))  # few lattices, each for many triangles
    mu = steps[np.searchsorted(steps, np.linalg.norm(u, axis=1) / s)]
    mv = steps[np.searchsorted(steps, np.linalg.norm(v, axis=1) / s)]
    for m1, m2 in set(zip(mu.tolist(), mv.tolist())):
        sel = np.flatnonzero((mu == m1) & (mv == m2))
        i, j = np.meshgrid(np.arange(m1 + 1), np.arange(m2 + 1), indexing="ij")
        keep = i * m2 + j * m1 <= m1 * m2
        bu, bv = i[keep] / m1, j[keep] / m2
        x = a[sel, None] + bu[None, :, None] * u[sel, None] + bv[None, :, None] * v[sel, None]
        samples.append(x.reshape(-1, 3))
        owner.append(np.repeat(big[sel], len(bu)))
    samples, owner = np.concatenate(samples), np.concatenate(owner)
    cover = edge.copy()  # every point of a triangle lies this near one of its samples
    cover[big] = 2 * np.maximum(np.linalg.norm(u, axis=1) / mu, np.linalg.norm(v, axis=1) / mv)
    tree = cKDTree(samples)
    nt = len(t)

    def settle(pi, ti):  # the exact distance for each distinct (point, triangle) pair
        key = np.unique(pi.astype(np.int64) * nt + ti)
        for lo in range(0, len(key), 1 << 20):
            kk = key[lo : lo + (1 << 20)]
            pp, tri = kk // nt, t[kk % nt]
            d = np.linalg.norm(p[pp] - closest_on_triangles(p[pp], tri[:, 0], tri[:, 1], tri[:, 2]), axis=1)
            np.minimum.at(best, pp, d)

    # d_up: the distance to the nearest sample's triangle, at least the true one
    _, i0 = tree.query(p, k=1, workers=-1)
    tri = t[owner[i0]]
    best = np.linalg.norm(p - closest_on_triangles(p, tri[:, 0], tri[:, 1], tri[:, 2]), axis=1)
    todo, reach = np.arange(len(p)), np.minimum(best, cap) + 2 * s
    for k in (32, 256, None):  # the k nearest samples, until they hold every one in reach
        if k is None or k >= len(samples):  # the few left: every sample in the ball
            hits = tree.query_ball_point(p[todo], reach, workers=-1)
            settle(
                np.repeat(todo, [len(x) for x in hits]),
                owner[np.concatenate([np.asarray(x, dtype=np.int64) for x in hits])],
            )
            break
        dk, ik = tree.query(p[todo], k=k, workers=-1)
        # a triangle can be nearest only if one of its samples is within d_up + its cover
        near = dk <= (reach - 2 * s)[:, None] + cover[owner[ik]]
        settle(np.broadcast_to(todo[:, None], near.shape)[near], owner[ik[near]])
        more = dk[:, -1] <= reach
        if not more.any():
            break
        todo, reach = todo[more], reach[more]
    return best


def fidelity(
    object_mesh: TriMesh,
    pieces: list[TriMesh],
    grid: Grid,
    exclude: Callable[[np.ndarray], np.ndarray],
    samples: int = 20000,
    seed: int = 0,
) -> dict:
    """Distance (mm) from samples of the input surface to the nearest piece surface (exact
    point-to-triangle distances, closest_distance), capped at three voxels (`beyond_band` counts
    the samples farther: where no piece is).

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
    band = 2.9 * grid.voxel_size
    best = closest_distance(pts, concat([m for m in pieces if len(m.faces)]), cap=band)
    far = best >= band
    return {
        "samples": int(len(pts)),
        "excluded": int((~keep).sum()),
        "mean_mm": round(float(np.mean(np.minimum(best, band))), 4),
        "p99_mm": round(float(np.percentile(np.minimum(best, band), 99)), 4),
        "max_mm": round(float(np.max(np.minimum(best, band))), 4),
        "beyond_band": int(far.sum()),
        "band_mm": round(band, 3),
    }
