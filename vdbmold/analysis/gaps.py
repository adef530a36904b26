"""Stage 1b: the gaps between the input's bodies, and the narrow slots inside one, measured on its
triangles before any grid.

A body is a connected part of the closed input, or several that overlap or touch (their solid is
one: the solid stage unites them). Parts inside another's material (the inner wall of a hollow
object) are parts of it, not bodies apart (a part runs inside another where its samples lie
behind the other's faces). A distance measured through material is a wall's thickness, not a
gap, so only gaps through empty space count: the two faces in front of each other. The surfaces
are sampled (about `SAMPLES` points, and every vertex of a small mesh); each sample's distance to
the other bodies is the exact distance to the triangles of its nearest samples there (scipy's
cKDTree), so a gap between two flat faces comes out exact, one between curved ones within a small
fraction of the sampling step.

Silicone must fill every gap between two bodies for their cast copies to come apart: a gap
thinner than --min-silicone cannot be cast or demolded (refused, or bridged with --gaps fuse:
`fuse`), and one the voxels cannot resolve (narrower than three voxels) would be closed by the
grid (the pipeline chooses a finer voxel, or refuses the user's own). A slot inside one body is
reported, never refused: the grid closes it, and the cast copy has it filled.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from vdbmold import memory
from vdbmold.errors import EnvironmentProblem, InputError
from vdbmold.geometry import closest_on_triangles
from vdbmold.grid import grid_shape
from vdbmold.io.load import LoadedMesh
from vdbmold.io.mesh_topology import components

#: About this many surface samples (the sampling step follows from the surface's area).
SAMPLES = 200_000

#: The sampling step is this many times finer than the widest gap looked for, at most.
STEPS_IN_REACH = 8

#: Vertices taken as samples as well when the mesh has no more than this many (corners of CAD
#: meshes; a scan's vertices are dense enough that its samples cover them).
VERTEX_SAMPLES = 200_000

#: Nearest samples of another body whose triangles are measured exactly from each sample.
NEIGHBOURS = 8

#: The narrowest places listed (per kind).
LISTED = 10


def _samples(v: np.ndarray, f: np.ndarray, reach: float, seed: int = 0) -> tuple:
    """(points (n, 3), owning triangle (n,), area each stands for (n,), step mm): random points
    on every triangle, as many as its area over the step squared (one at least), and the vertices
    of a small mesh. The step gives about SAMPLES points, and is STEPS_IN_REACH times finer than
    `reach` at most (finer ones would only slow the search: the distances are exact to triangles)."""
    t = v[f]
    cross = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    area = np.linalg.norm(cross, axis=1) / 2
    step = max(float(np.sqrt(area.sum() / SAMPLES)), reach / STEPS_IN_REACH, 1e-6)
    count = np.maximum(1, np.ceil(area / step**2).astype(np.int64))
    owner = np.repeat(np.arange(len(f)), count)
    rng = np.random.default_rng(seed)
    r1, r2 = rng.random(len(owner)), rng.random(len(owner))
    flip = r1 + r2 > 1
    r1, r2 = np.where(flip, 1 - r1, r1), np.where(flip, 1 - r2, r2)
    to = t[owner]
    pts = to[:, 0] + r1[:, None] * (to[:, 1] - to[:, 0]) + r2[:, None] * (to[:, 2] - to[:, 0])
    weight = (area / count)[owner]
    if len(v) <= VERTEX_SAMPLES:
        first = np.full(len(v), -1, dtype=np.int64)
        first[f[::-1].ravel()] = np.repeat(np.arange(len(f))[::-1], 3)
        used = np.flatnonzero(first >= 0)
        pts = np.concatenate([pts, v[used]])
        owner = np.concatenate([owner, first[used]])
        weight = np.concatenate([weight, np.zeros(len(used))])
    return pts, owner, weight, step


def _normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    t = v[f]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def _nearest_other(pts, label, owner, v, f, reach) -> tuple:
    """For each sample, its distance (inf beyond `reach`), closest point and the triangle it lies on
    (-1 beyond `reach`) on a part other than its own (`label`: the part of each sample)."""
    dist = np.full(len(pts), np.inf)
    closest = np.zeros_like(pts)
    tri_of = np.full(len(pts), -1, dtype=np.int64)
    t = v[f]
    nt = len(f)
    for b in np.unique(label):
        mine = label == b
        lo, hi = pts[mine].min(axis=0) - reach, pts[mine].max(axis=0) + reach
        q = np.flatnonzero(~mine & np.all((pts >= lo) & (pts <= hi), axis=1))
        if len(q) == 0:
            continue
        idx = np.flatnonzero(mine)
        tree = cKDTree(pts[idx])
        d1, _ = tree.query(pts[q], k=1, distance_upper_bound=reach + 1e-9, workers=-1)  # a quick first pass
        q = q[np.isfinite(d1)]
        if len(q) == 0:
            continue
        k = min(NEIGHBOURS, len(idx))
        dk, ik = tree.query(pts[q], k=k, distance_upper_bound=reach + 1e-9, workers=-1)
        dk, ik = dk.reshape(len(q), k), ik.reshape(len(q), k)
        hit = np.isfinite(dk)
        if not hit.any():
            continue
        rows = np.broadcast_to(q[:, None], hit.shape)[hit]
        key = np.unique(rows * nt + owner[idx[ik[hit]]])  # each (sample, triangle) once
        rows, tris = key // nt, key % nt
        tri = t[tris]
        c = closest_on_triangles(pts[rows], tri[:, 0], tri[:, 1], tri[:, 2])
        d = np.linalg.norm(pts[rows] - c, axis=1)
        order = np.lexsort((d, rows))
        first = order[np.r_[True, rows[order][1:] != rows[order][:-1]]]
        sel = rows[first]
        better = (d[first] < dist[sel]) & (d[first] <= reach)
        sel, first = sel[better], first[better]
        dist[sel], closest[sel], tri_of[sel] = d[first], c[first], tris[first]
    return dist, closest, tri_of


def _facing(pts, closest, dist, tri_of, own_normal, normals) -> tuple:
    """(inside, across) for samples with a nearest point on another part: `inside` where the sample
    lies inside that part (behind its face there, judged where the nearest point is inside the
    face, not on an edge); `across` where the two face each other across empty space."""
    d = closest - pts
    n_other = normals[np.maximum(tri_of, 0)]
    behind = np.einsum("ij,ij->i", d, n_other)  # > 0: the sample is behind the other's face
    flat = np.abs(behind) > 0.99 * dist
    inside = flat & (behind > 0)
    ahead = np.einsum("ij,ij->i", d, own_normal)  # > 0: the other lies in front of the sample
    across = (ahead >= -0.1 * dist) & (behind <= 0.1 * dist)
    return inside, across


def _bodies(v, f, pts, owner, normals, part, reach) -> tuple:
    """(body of each part, number of bodies, the nearest other part of each sample): parts whose
    surfaces run inside another part (they overlap, or one lines the other's hollow) or touch it
    are one body."""
    n_parts = int(part.max()) + 1
    lab = part[owner]
    if n_parts == 1:
        return np.zeros(1, dtype=np.int64), 1, None
    near = _nearest_other(pts, lab, owner, v, f, reach)
    dist, closest, tri_of = near
    hit = np.flatnonzero(tri_of >= 0)
    inside, _ = _facing(pts[hit], closest[hit], dist[hit], tri_of[hit], normals[owner[hit]], normals)
    eps = 1e-6 * float(np.linalg.norm(np.ptp(v, axis=0)))
    joined = hit[inside | (dist[hit] <= eps)]
    pairs = np.stack([lab[joined], part[f[tri_of[joined], 0]]], axis=1)
    # a part runs inside another where a few of its samples do (not one stray sample on an edge)
    pairs, count = np.unique(pairs, axis=0, return_counts=True) if len(pairs) else (np.zeros((0, 2), int), [])
    pairs = pairs[np.asarray(count) >= 3]
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n_parts, n_parts))
    n, body = connected_components(g, directed=False)
    return body, int(n), (near if n == n_parts else None)


def measure(vertices: np.ndarray, faces: np.ndarray, closed: bool, reach: float, min_silicone: float) -> tuple:
    """(report, close): the gaps between the bodies of a mesh (mm, in its frame) narrower than
    `reach` mm, and the slots inside one body as narrow (the report: design.json's input.gaps);
    `close` the samples nearer another body than `reach`, for `fuse`. `closed`: the repaired mesh
    bounds its solid (an open scan's patches are not bodies: nothing is measured)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    out = {"reach_mm": reach, "min_silicone_mm": min_silicone}
    if not closed:
        return dict(out, measured=False, why="the surface is open: its parts are not separate bodies"), None
    _, _, part_face = components(len(v), f)
    part = np.unique(part_face, return_inverse=True)[1].reshape(-1)  # parts that have faces, 0..
    pts, owner, weight, step = _samples(v, f, reach)
    normals = _normals(v, f)
    body_of_part, n_bodies, near = _bodies(v, f, pts, owner, normals, part, reach)
    # bodies numbered by size (1 the largest)
    area = np.bincount(body_of_part[part], weights=np.bincount(owner, weights=weight, minlength=len(f)))
    rank = np.empty(n_bodies, dtype=np.int64)
    rank[np.argsort(-area, kind="stable")] = np.arange(1, n_bodies + 1)
    body_of_face = rank[body_of_part[part]]
    body = body_of_face[owner]
    out.update(measured=True, parts=int(part.max()) + 1, bodies=n_bodies, sampling_step_mm=step)
    out["between_bodies"], close = [], None
    if n_bodies > 1:
        dist, closest, tri_of = near if near is not None else _nearest_other(pts, body, owner, v, f, reach)
        hit = np.flatnonzero(tri_of >= 0)
        _, across = _facing(pts[hit], closest[hit], dist[hit], tri_of[hit], normals[owner[hit]], normals)
        hit = hit[across & (dist[hit] > 0)]  # through empty space, not through material
        other = body_of_face[tri_of]
        out["between_bodies"] = _places(pts, closest, dist, body, other, hit, weight, min_silicone)
        close = {
            "samples": pts[hit],
            "closest": closest[hit],
            "distance": dist[hit],
            "body": body[hit],
            "other": other[hit],
            "normal": normals[owner[hit]],
            "weight": weight[hit],
        }
    out["narrowest_mm"] = min((g["gap_mm"] for g in out["between_bodies"]), default=None)
    out["slots"] = _slots(pts, owner, body, normals, v, f, reach, step)
    return out, close


def _places(pts, closest, dist, body, other, near, weight, min_silicone) -> list[dict]:
    """The narrowest gap of each pair of bodies, narrowest first: where (mm, the middle of the gap),
    how wide, and the area of the two surfaces closer than --min-silicone to each other."""
    out = []
    a, b = np.minimum(body[near], other[near]), np.maximum(body[near], other[near])
    for pa, pb in sorted(set(zip(a.tolist(), b.tolist()))):
        sel = near[(a == pa) & (b == pb)]
        i = sel[np.argmin(dist[sel])]
        thin = sel[dist[sel] < min_silicone]
        out.append(
            {
                "bodies": [pa, pb],
                "gap_mm": round(float(dist[i]), 4),
                "at_mm": [round(float(x), 2) for x in (pts[i] + closest[i]) / 2],
                "thinner_than_min_silicone_mm2": round(float(weight[thin].sum()) / 2, 1),
            }
        )
    return sorted(out, key=lambda g: g["gap_mm"])


def _slots(pts, owner, body, normals, v, f, reach, step) -> list[dict]:
    """Slots inside one body narrower than `reach`: two faces of the body facing each other across
    empty space. From each sample a probe half `reach` out along its normal: where a sample of the
    same body that faces the other way is nearer the probe than the sample is, the slot's width is
    the sample's exact distance to that one's triangle. The narrowest places, LISTED at most, one
    within 5 mm."""
    if 0.5 * reach <= 2 * step:  # the samples too sparse to tell a slot this narrow
        return []
    n = normals[owner]
    probe = pts + 0.5 * reach * n
    tree = cKDTree(pts)
    dk, ik = tree.query(probe, k=1, distance_upper_bound=0.5 * reach - step, workers=-1)
    ik = np.minimum(ik, len(pts) - 1)  # no sample that near: ik is len(pts), dk inf
    facing = (np.einsum("ij,ij->i", n, n[ik]) < -0.7) & (body[ik] == body) & (dk < 0.5 * reach - step)
    idx = np.flatnonzero(facing)
    if len(idx) == 0:
        return []
    tri = v[f[owner[ik[idx]]]]
    c = closest_on_triangles(pts[idx], tri[:, 0], tri[:, 1], tri[:, 2])
    w = np.linalg.norm(pts[idx] - c, axis=1)
    keep = (w < reach) & (np.einsum("ij,ij->i", c - pts[idx], n[idx]) > 0)
    idx, c, w = idx[keep], c[keep], w[keep]
    out, taken = [], []
    for j in np.argsort(w, kind="stable"):
        at = (pts[idx[j]] + c[j]) / 2
        if any(np.linalg.norm(at - t) < 5.0 for t in taken):
            continue
        taken.append(at)
        out.append(
            {"body": int(body[idx[j]]), "width_mm": round(float(w[j]), 3), "at_mm": [round(float(x), 2) for x in at]}
        )
        if len(out) >= LISTED:
            break
    return out


def where(g: dict) -> str:
    """A gap's place in words: 'bodies 2 and 5 come 0.30 mm apart at (12.1, -3.0, 8.5) mm'."""
    x = g["at_mm"]
    at = ", ".join(f"{c:.1f}" for c in x)
    return f"bodies {g['bodies'][0]} and {g['bodies'][1]} come {g['gap_mm']:.2f} mm apart at ({at}) mm"


def check_thin(gaps: dict, mode: str) -> list[dict]:
    """The gaps between bodies thinner than --min-silicone; with --gaps refuse (`mode`), refused
    (InputError): silicone that thin can neither be cast nor demolded."""
    thin = [g for g in gaps.get("between_bodies", []) if g["gap_mm"] < gaps["min_silicone_mm"]]
    if thin and mode == "refuse":
        pairs = f"{len(thin)} pairs of the {gaps['bodies']} bodies are" if len(thin) > 1 else "one pair is"
        raise InputError(
            f"{where(thin[0])}, less than the {gaps['min_silicone_mm']:g} mm of silicone that can be cast and "
            f"demolded (--min-silicone; {pairs} that close): move the bodies at least "
            f"{gaps['min_silicone_mm']:g} mm apart, or give --gaps fuse to bridge them so that they cast as one piece"
        )
    return thin


def _manifold3d():
    """manifold3d, for --gaps fuse alone (the library's unions of the bodies and their bridges),
    imported late on purpose: a design that bridges nothing runs without it."""
    try:
        import manifold3d  # loaded late on purpose (the docstring)
    except ImportError as exc:
        raise EnvironmentProblem(f"manifold3d is not importable ({exc}); run: pip install manifold3d") from None
    return manifold3d


def fuse(vertices: np.ndarray, faces: np.ndarray, close: dict, min_silicone: float) -> tuple:
    """(vertices, faces, bridged, filled): the bodies united with bridges across every gap thinner than
    `min_silicone` (`close`: measure's), so that they cast as one piece. A bridge is the convex hull
    of the two sides' samples closer than that, in cells `BRIDGE_CELL` x min_silicone wide (a
    quarter cell's overlap between neighbours), reaching a quarter of min_silicone into both
    bodies. `bridged` lists per pair of bodies the narrowest gap, where, the area bridged (the
    mean of the two sides' areas closer than min_silicone) and the bridges' count; `filled` the
    pockets the bridges closed off, filled (their count and volume, mm^3)."""
    mf = _manifold3d()
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    whole = mf.Manifold(mf.Mesh64(v, np.ascontiguousarray(faces).astype(np.uint64)))
    if whole.status() != mf.Error.NoError:
        raise InputError(
            "--gaps fuse needs bodies that are closed oriented manifolds (manifold3d refuses this mesh: "
            f"{str(whole.status()).split('.')[-1]}); move the bodies apart in the program that made them"
        )
    thin = close["distance"] < min_silicone
    p, c, d = close["samples"][thin], close["closest"][thin], close["distance"][thin]
    a = np.minimum(close["body"][thin], close["other"][thin])
    b = np.maximum(close["body"][thin], close["other"][thin])
    u = (c - p) / d[:, None]
    reach_in = 0.25 * min_silicone
    ends = np.stack([p - reach_in * u, c + reach_in * u], axis=1)  # (n, 2, 3): into both bodies
    mid = (p + c) / 2
    cell = BRIDGE_CELL * min_silicone
    hulls, bridged = [], []
    for pa, pb in sorted(set(zip(a.tolist(), b.tolist()))):
        sel = np.flatnonzero((a == pa) & (b == pb))
        tree = cKDTree(mid[sel])
        count = 0
        for key in np.unique(np.floor(mid[sel] / cell).astype(np.int64), axis=0):
            centre = (key + 0.5) * cell
            inside = tree.query_ball_point(centre, 0.75 * cell, p=np.inf)
            if len(inside) < 2:
                continue
            h = mf.Manifold.hull_points(ends[sel[inside]].reshape(-1, 3))
            if not h.is_empty():
                hulls.append(h)
                count += 1
        i = sel[np.argmin(d[sel])]
        bridged.append(
            {
                "bodies": [pa, pb],
                "gap_mm": round(float(d[i]), 4),
                "at_mm": [round(float(x), 2) for x in mid[i]],
                "area_mm2": round(float(close["weight"][thin][sel].sum()) / 2, 1),
                "bridges": count,
            }
        )
    out = mf.Manifold.batch_boolean([whole, *hulls], mf.OpType.Add)
    # the bridges close off pockets no silicone can reach (the space between gears whose faces are
    # bridged to the plates above and below them): the cast fills them, so the object does
    shells = out.decompose()
    pockets = [q for q in shells if q.volume() < 0]
    if pockets:
        out = mf.Manifold.batch_boolean([q for q in shells if q.volume() > 0], mf.OpType.Add)
    filled = {"pockets": len(pockets), "volume_mm3": round(-sum(q.volume() for q in pockets), 1)}
    mesh = out.to_mesh64()
    fv = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3].copy()
    ff = np.asarray(mesh.tri_verts, dtype=np.int64).reshape(-1, 3).copy()
    return fv, ff, bridged, filled


#: Gaps and slots are looked for up to this many times the widest that matters (--min-silicone, or
#: three voxels), so that the report shows the narrowest that pass too.
REACH_MARGIN = 1.5

#: A bridge of --gaps fuse spans a cell this many times --min-silicone wide.
BRIDGE_CELL = 8.0


def examine(mesh: LoadedMesh, params: dict, voxel_size: float) -> tuple[LoadedMesh, dict]:
    """(mesh, record): the gaps of a loaded mesh measured (design.json's input.gaps); with --gaps
    refuse those thinner than --min-silicone are refused (InputError), with --gaps fuse bridged
    (`fuse`; the mesh returned is the bridged one, its repairs say so, and the record lists the
    bridges and the bodies measured again). `voxel_size`: the voxel the grid would take, which sets
    how wide a gap is looked for (three voxels, --min-silicone at least, times REACH_MARGIN)."""
    ms = params["min_silicone"]
    reach = REACH_MARGIN * max(ms, RESOLVED_VOXELS * voxel_size)
    record, close = measure(mesh.vertices, mesh.faces, mesh.closed, reach, ms)
    thin = check_thin(record, params["gaps"])
    if not thin or params["gaps"] != "fuse":
        return mesh, record
    v, f, bridged, filled = fuse(mesh.vertices, mesh.faces, close, ms)
    after, _ = measure(v, f, True, reach, ms)
    area = sum(b["area_mm2"] for b in bridged)
    after.update(
        bridged=bridged,
        bridged_area_mm2=round(area, 1),
        pockets_filled=filled,
        before={k: record[k] for k in ("parts", "bodies", "narrowest_mm", "between_bodies")},
    )
    joined = sorted({x for b in bridged for x in b["bodies"]})
    repair = {
        "what": "bridged gaps",
        "count": sum(b["bridges"] for b in bridged),
        "detail": f"--gaps fuse: the gaps thinner than {ms:g} mm between bodies {', '.join(map(str, joined))} "
        f"filled ({area / 100:.2f} cm^2)"
        + (
            f", and {filled['pockets']} pocket(s) they closed off ({filled['volume_mm3'] / 1000:.1f} cm^3)"
            if filled["pockets"]
            else ""
        )
        + "; those bodies cast as one piece and will not move",
    }
    return dataclasses.replace(mesh, vertices=v, faces=f, repairs=[*mesh.repairs, repair]), after


#: Voxels across the narrowest gap between bodies that the grid must resolve ("about": a gap
#: RESOLVED_SLACK narrower passes, as a 3 mm gap of a mesh's polygonal arcs at 1 mm voxels).
RESOLVED_VOXELS = 3
RESOLVED_SLACK = 0.01


def resolving_voxel(record: dict, params: dict, voxel_size: float, fits: Callable[[float], bool]) -> float | None:
    """The voxel size (mm) that resolves the narrowest castable gap between bodies (three voxels
    across) where `voxel_size` (what the grid would take) does not; None where it does. With the
    user's own --voxel-size, or when the finer grid would not fit the memory limit (`fits(voxel)`),
    refused (InputError) with the voxel size that would do."""
    castable = [g for g in record.get("between_bodies", []) if g["gap_mm"] >= record["min_silicone_mm"]]
    if not castable or castable[0]["gap_mm"] >= (1 - RESOLVED_SLACK) * RESOLVED_VOXELS * voxel_size:
        return None
    g = castable[0]
    need = _round_down(g["gap_mm"] / RESOLVED_VOXELS)
    if params.get("voxel_size") is not None:
        raise InputError(
            f"{where(g)}, less than three {voxel_size:.3g} mm voxels (--voxel-size): the grid would close the gap "
            f"and the bodies cast as one; use --voxel-size {need:g} or smaller (or leave it out: vdbmold then "
            "chooses it)"
        )
    if not fits(need):
        raise InputError(
            f"{where(g)}: resolving it takes {need:g} mm voxels (three across), whose grid needs more memory than "
            "--max-memory allows; raise --max-memory, or move the bodies further apart"
        )
    return need


def _round_down(v: float) -> float:
    """v rounded down to two significant digits."""
    e = math.floor(math.log10(v)) - 1
    return float(f"{math.floor(v / 10**e + 1e-9) * 10**e:.{max(0, -e)}f}")


def grid_voxel(
    record: dict, params: dict, planned: float, extent: np.ndarray, triangles: int, stages: Sequence[str]
) -> dict | None:
    """design.json's input.gaps.voxel where the narrowest castable gap needs a finer voxel than the
    `planned` one (`resolving_voxel`, the memory estimate of the design's `stages` on a box of
    `extent` mm checked against --max-memory): {voxel_size_mm, instead_of_mm, gap, note}; None
    where the planned voxel resolves every gap."""
    limit = memory.limit_mb(params["max_memory"])[0]

    def fits(h: float) -> bool:
        return memory.estimate(grid_shape(extent, h), h, triangles, params, stages)["peak_mb"] <= limit

    finer = resolving_voxel(record, params, planned, fits)
    if finer is None:
        return None
    g = next(x for x in record["between_bodies"] if x["gap_mm"] >= record["min_silicone_mm"])
    note = (
        f"{where(g)}: a {planned:.3g} mm voxel (--resolution {params['resolution']}) cannot resolve it, so the grid "
        f"takes {finer:g} mm voxels, three across the gap"
    )
    return {"voxel_size_mm": finer, "instead_of_mm": planned, "gap": g, "note": note}


def notes(record: dict) -> list[str]:
    """The design's notes on the gaps: what --gaps fuse bridged, and the narrowest slot inside a body."""
    out = []
    bridged = record.get("bridged", [])
    if bridged:
        narrowest = min(bridged, key=lambda b: b["gap_mm"])
        out.append(
            f"--gaps fuse bridged {len(bridged)} gap(s) thinner than {record['min_silicone_mm']:g} mm "
            f"({record['bridged_area_mm2'] / 100:.2f} cm^2 filled; the narrowest: {where(narrowest)}): "
            f"{record['before']['bodies']} bodies cast as {record['bodies']}, and the cast parts will not move"
        )
    for s in record.get("slots", [])[:1]:
        x = s["at_mm"]
        out.append(
            f"a slot inside body {s['body']} is {s['width_mm']:.2f} mm wide at ({x[0]:.1f}, {x[1]:.1f}, {x[2]:.1f}) mm "
            f"(narrower than {record['reach_mm'] / REACH_MARGIN:.2g} mm); the cast copy will have it filled where the grid "
            "closes it"
        )
    return out


def info_lines(g: dict) -> list[str]:
    """`vdbmold info`'s lines on the gaps between the bodies and the slots inside one (`examine`'s record `g`)."""
    out = []
    if not g["measured"]:
        return [f"  gaps             not measured: {g['why']}"]
    out.append(f"  bodies           {g['bodies']} (of {g['parts']} connected parts)")
    ms = g["min_silicone_mm"]
    bridged = g.get("bridged", [])
    for b in bridged[:5]:
        out.append(f"  bridged          {where(b)}: {b['area_mm2'] / 100:.2f} cm^2 filled (--gaps fuse)")
    if len(bridged) > 5:
        out.append(
            f"                   and {len(bridged) - 5} more gap(s) bridged, {g['bridged_area_mm2'] / 100:.2f} cm^2 in all"
        )
    between = g["between_bodies"]
    if g["bodies"] > 1 and not between:
        out.append(f"  gaps             none narrower than {g['reach_mm']:.3g} mm between the bodies")
    for b in between[:5]:
        out.append(
            f"  gap              {where(b)}" + (f" (thinner than --min-silicone {ms:g} mm)" if b["gap_mm"] < ms else "")
        )
    if len(between) > 5:
        out.append(
            f"                   and {len(between) - 5} more pair(s) of bodies closer than {g['reach_mm']:.3g} mm"
        )
    for s in g["slots"][:3]:
        x = s["at_mm"]
        out.append(
            f"  slot             {s['width_mm']:.2f} mm wide inside body {s['body']} at ({x[0]:.1f}, {x[1]:.1f}, {x[2]:.1f}) mm"
        )
    return out
