"""Stage 10: pouring directions by persistent homology, and where the vents go.

Pour a liquid into a cavity held with direction g up: air is trapped wherever the height
<p, g> on the cavity's boundary has a local maximum that is not the pour point. On a surface
mesh, the 0-dimensional persistence of the superlevel sets of the height (GUDHI's lower-star
persistence of -height) pairs every maximum with the saddle where its pocket merges into a
higher one; the pocket is the part of the surface above that saddle around the maximum. A
pocket counts when it is at least MIN_POCKET_AREA and tilting the mold by alpha cannot drain it
(its depth exceeds its max-to-saddle horizontal distance x tan alpha). The score of g is the
area of the pockets that count; the global maximum is the pour hole; every counted maximum
gets a vent. The reported pockets and vents come from GUDHI; the search over hundreds of
directions uses an equivalent union-find sweep (kernels/persistence.py, tested pair for pair
against GUDHI, and it also yields each pocket's area) on a decimated copy of the surface.

Resin fills the object's shape (its cavity boundary is the object's surface). Silicone fills
each piece's shape (the boundary of the piece). The two silicone directions are searched as a
pair within SILICONE_ALIGN_DEG of each other; the resin direction in a 10 degree cone around
their bisector (the paper), and without constraint for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import gudhi
import numpy as np
from scipy import ndimage, sparse
from skimage import measure

from vdbmold.errors import InputError
from vdbmold.geometry import candidate_directions, cluster_vertices
from vdbmold.grid import Grid
from vdbmold.io.mesh_topology import components
from vdbmold.kernels.persistence import sweep_pairs, trapped_areas

MIN_POCKET_AREA = 0.5  # mm^2, the paper's relevance threshold
RESIN_CONE_DEG = 10.0
SILICONE_ALIGN_DEG = 30.0
SCORING_VERTICES = 25000  # surfaces are decimated to about this many vertices for the search
BODY_SHARE = 0.002  # a part of the resin surface this share of its area at least is a body (a pour hole each)


@dataclass
class Surface:
    """A surface ready for height persistence: points, per-vertex area, CSR adjacency."""

    points: np.ndarray
    faces: np.ndarray
    area: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray


def surface(vertices: np.ndarray, faces: np.ndarray) -> Surface:
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise InputError("pouring needs a triangle mesh: (n, 3) vertices and (m, 3) faces")
    tri = v[f]
    fa = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) / 2
    area = np.bincount(f.ravel(), weights=np.repeat(fa / 3, 3), minlength=len(v))
    e = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    adj = sparse.coo_matrix(
        (np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(len(v), len(v))
    ).tocsr()
    adj.sum_duplicates()
    return Surface(v, f, area, adj.indptr.astype(np.int64), adj.indices.astype(np.int64))


def decimate(
    vertices: np.ndarray, faces: np.ndarray, target_vertices: int = SCORING_VERTICES
) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering (`cluster_vertices`) on a grid sized for about `target_vertices`
    vertices. Meshes already small enough are kept."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(v) <= target_vertices:
        return v, f
    tri = v[f]
    total = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum() / 2
    return cluster_vertices(v, f, np.sqrt(total / target_vertices))


def pockets(surf: Surface, g: np.ndarray, tilt_deg: float) -> tuple[list, list]:
    """The pockets that trap air with direction g up: list of dicts (max vertex, saddle vertex,
    position of the maximum, area, depth), and the pour point (the global maximum)."""
    g = np.asarray(g, dtype=np.float64)
    g = g / np.linalg.norm(g)
    h = surf.points @ g
    pairs, parea, top = sweep_pairs(h, surf.area, surf.indptr, surf.indices)
    t = np.tan(np.radians(tilt_deg))
    out = []
    for (a, b), ar in zip(pairs, parea):
        if ar < MIN_POCKET_AREA:
            continue
        dx = surf.points[a] - surf.points[b]
        depth = h[a] - h[b]
        horiz = np.sqrt(max(dx @ dx - (dx @ g) ** 2, 0.0))
        if depth > horiz * t:
            out.append(
                {
                    "max_vertex": int(a),
                    "saddle_vertex": int(b),
                    "position": surf.points[a].tolist(),
                    "area": float(ar),
                    "depth": float(depth),
                }
            )
    return out, surf.points[top].tolist()


def scores(surf: Surface, directions: np.ndarray, tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Trapped area (mm^2) and pocket count for each direction (k, 3)."""
    d = np.ascontiguousarray(directions, dtype=np.float64)
    return trapped_areas(
        surf.points, surf.area, surf.indptr, surf.indices, d, float(np.tan(np.radians(tilt_deg))), MIN_POCKET_AREA
    )


def cone(axis: np.ndarray, half_angle_deg: float, n: int = 64) -> np.ndarray:
    """Directions within half_angle_deg of axis: the axis and rings around it."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    out = [axis]
    rings = 4
    per = max(4, (n - 1) // rings)
    for r in range(1, rings + 1):
        th = np.radians(half_angle_deg) * r / rings
        for k in range(per):
            ph = 2 * np.pi * k / per
            out.append(np.cos(th) * axis + np.sin(th) * (np.cos(ph) * u + np.sin(ph) * w))
    return np.array(out)


def gudhi_pairs(surf: Surface, g: np.ndarray) -> np.ndarray:
    """(max vertex, saddle vertex) pairs of GUDHI's lower-star persistence of -<p, g> in
    dimension 0, for checking the sweep and for the final report."""
    f = -(surf.points @ np.asarray(g, dtype=np.float64))
    st = gudhi.SimplexTree()
    st.insert_batch(np.arange(len(f))[None, :], f)
    e = np.unique(np.sort(surf.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    st.insert_batch(e.T, np.maximum(f[e[:, 0]], f[e[:, 1]]))
    st.insert_batch(surf.faces.T, f[surf.faces].max(axis=1))
    st.compute_persistence(persistence_dim_max=False)
    regular, _ = st.lower_star_persistence_generators()
    return np.asarray(regular[0], dtype=np.int64).reshape(-1, 2) if regular else np.zeros((0, 2), np.int64)


def _pick(score, dirs):
    """The lowest score; among equal ones (often several are 0) the most nearly +z (the
    model's own up), then the first."""
    return int(np.lexsort((np.arange(len(score)), -dirs[:, 2], score))[0])


def best_directions(resin_surf: Surface, piece_surfs: list, tilt_deg: float, k: int) -> dict:
    """The silicone pair, the constrained and the unconstrained resin directions, with scores."""
    dirs = candidate_directions(k)
    resin_scores, _ = scores(resin_surf, dirs, tilt_deg)
    best_resin = _pick(resin_scores, dirs)
    result = {
        "resin_unconstrained": {"up": dirs[best_resin].tolist(), "score": float(resin_scores[best_resin])},
        "score_map": {"directions": dirs.tolist(), "resin": resin_scores.tolist()},
    }
    if piece_surfs:
        ps = [scores(s, dirs, tilt_deg)[0] for s in piece_surfs]
        cosmax = np.cos(np.radians(SILICONE_ALIGN_DEG))
        total = ps[0][:, None] + ps[1][None, :]
        total[dirs @ dirs.T < cosmax] = np.inf
        # ties: the pair whose directions are highest (+z) together
        zsum = dirs[:, 2][:, None] + dirs[:, 2][None, :]
        flat = np.lexsort((-zsum.ravel(), total.ravel()))[0]
        i, j = np.unravel_index(int(flat), total.shape)
        result["silicone"] = [
            {"up": dirs[i].tolist(), "score": float(ps[0][i])},
            {"up": dirs[j].tolist(), "score": float(ps[1][j])},
        ]
        result["score_map"]["silicone"] = [p.tolist() for p in ps]
        bis = dirs[i] + dirs[j]
        axis = bis / np.linalg.norm(bis)
    else:
        axis = dirs[best_resin]
    c = cone(axis, RESIN_CONE_DEG)
    cs, _ = scores(resin_surf, c, tilt_deg)
    b = _pick(cs, c)
    result["resin"] = {"up": c[b].tolist(), "score": float(cs[b])}
    return result


def piece_surface(side: np.ndarray, s: int, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """A closed surface of silicone piece `s` (marching cubes of its slightly smoothed mask)."""
    # over the piece's box, four voxels wider (the filter's reach, 4 sigma, is 3): the same
    # surface as over the whole grid, whose border the filter reflects at as the box's does
    own = side == s
    if not own.any():
        raise ValueError(f"silicone piece {s} has no voxel")
    idx = [np.flatnonzero(own.any(axis=tuple(b for b in range(3) if b != a))) for a in range(3)]
    lo = np.array([max(int(i[0]) - 4, 0) for i in idx])
    hi = np.array([min(int(i[-1]) + 5, n) for i, n in zip(idx, side.shape)])
    box = own[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    del own
    mask = ndimage.gaussian_filter(box.astype(np.float32), 0.7)
    v, f, _, _ = measure.marching_cubes(mask, 0.5, spacing=(grid.voxel_size,) * 3)
    return v + lo * grid.voxel_size + np.asarray(grid.origin), f.astype(np.int64)


def gudhi_pockets(surf: Surface, g: np.ndarray, tilt_deg: float) -> tuple[list, list]:
    """`pockets` with the pairs from GUDHI (lower-star persistence of -height) and each pocket's
    area from the vertices above its saddle; used for the reported vents."""
    g = np.asarray(g, dtype=np.float64)
    g = g / np.linalg.norm(g)
    h = surf.points @ g
    t = np.tan(np.radians(tilt_deg))
    out = []
    for a, b in gudhi_pairs(surf, g):
        dx = surf.points[a] - surf.points[b]
        depth = h[a] - h[b]
        horiz = np.sqrt(max(dx @ dx - (dx @ g) ** 2, 0.0))
        if depth <= horiz * t:
            continue
        pk = {"max_vertex": int(a), "saddle_vertex": int(b), "position": surf.points[a].tolist(), "depth": float(depth)}
        pk["area"] = float(surf.area[pocket_vertices(surf, g, pk)].sum())
        if pk["area"] >= MIN_POCKET_AREA:
            out.append(pk)
    return out, surf.points[int(np.argmax(h))].tolist()


def pocket_vertices(surf: Surface, g: np.ndarray, pocket: dict) -> np.ndarray:
    """Vertices of one pocket: connected to its maximum through vertices above its saddle."""
    h = surf.points @ np.asarray(g, dtype=np.float64)
    level = h[pocket["saddle_vertex"]]
    seen = np.zeros(len(h), dtype=bool)
    stack = [pocket["max_vertex"]]
    seen[stack[0]] = True
    while stack:
        v = stack.pop()
        for w in surf.indices[surf.indptr[v] : surf.indptr[v + 1]]:
            if not seen[w] and h[w] > level:
                seen[w] = True
                stack.append(w)
    return seen


def body_tops(surf: Surface, g: np.ndarray) -> list[list[float]]:
    """The highest point (along g) of each connected part of a surface with BODY_SHARE of its area
    at least (crumbs of the decimation are not bodies), the highest first."""
    h = surf.points @ np.asarray(g, dtype=np.float64)
    _, _, label = components(len(surf.points), surf.faces)
    total = surf.area.sum()
    tops = []
    for c in np.unique(label):
        idx = np.unique(surf.faces[label == c])
        if surf.area[idx].sum() >= BODY_SHARE * total:
            tops.append(int(idx[np.argmax(h[idx])]))
    tops.sort(key=lambda i: -h[i])
    return [surf.points[i].tolist() for i in tops]


def pouring_plan(
    object_vertices: np.ndarray, object_faces: np.ndarray, side: np.ndarray | None, grid: Grid, tilt_deg: float, k: int
) -> dict:
    """Directions, scores, vents and the pockets of the chosen resin direction."""
    resin = surface(*decimate(object_vertices, object_faces))
    pieces = [surface(*decimate(*piece_surface(side, s, grid))) for s in (1, 2)] if side is not None else []
    res = best_directions(resin, pieces, tilt_deg, k)
    vents = []
    up = res["resin"]["up"]
    pk, top = gudhi_pockets(resin, up, tilt_deg)
    vents.append({"position": top, "part": "resin", "kind": "pour hole"})
    # every other body of the object (a part of its surface: the solid's surface never overlaps
    # itself) has its top unpaired by the persistence, and needs a pour hole of its own
    vents += [{"position": p, "part": "resin", "kind": "pour hole"} for p in body_tops(resin, up)[1:]]
    vents += [{"position": p["position"], "part": "resin", "kind": "vent", "area": p["area"]} for p in pk]
    for i, surf in enumerate(pieces):
        g = res["silicone"][i]["up"]
        ppk, ptop = gudhi_pockets(surf, g, tilt_deg)
        vents.append({"position": ptop, "part": f"silicone_{i + 1}", "kind": "pour hole"})
        vents += [
            {"position": p["position"], "part": f"silicone_{i + 1}", "kind": "vent", "area": p["area"]} for p in ppk
        ]
    res["vents"] = vents
    res["resin_pockets"] = pk
    res["resin_surface"] = resin
    return res
