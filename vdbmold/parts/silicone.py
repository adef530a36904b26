"""The silicone pieces: the silicone volume on each side of the parting surface, with every
membrane of the piece as a slit as thick as the metamold wall that forms it.

piece_k = H  n  {G_k < 0, phi_M > -delta}  -  M  -  slits_k  -  channels

- H is exact (prism.hull_manifold). {G_k < 0, phi_M > -delta} is the marching-cubes surface of
  max(phi_H - 2h, -phi_M - delta, G_k) (G_1 = G, G_2 = -G, fields.py): its sign at every voxel
  centre is the release stage's piece (plus a thin layer inside the object), so the piece has
  the voxel piece's topology; the layer (delta = a quarter voxel) keeps out of the object the
  crevices narrower than the grid, which the analysis did not see.
- M is the input's own mesh on the exact path, so the cavity keeps every detail of the input;
  on the voxel path the object enters as phi_M in the same max (its zero level on the grid).
- slits_k: the membrane faces of C that lie between two voxels of piece k, each thickened by
  +-wall/2 along its vertex normals (one convex prism per triangle, their union exact). A slit
  must cross its piece completely, or the bridge it leaves is a handle (DESIGN.md, "Silicone
  pieces as meshes"). So the membrane's rim is carried over the surfaces it ends on: where it
  meets the parting surface its rim vertices are moved onto {G_k = 0} and a strip is added
  beyond it along grad G_k (into the other piece, which the slit does not touch); where it
  meets the object, a strip into the object along -grad phi_M; where it meets H, out along
  grad phi_H - each strip as far as it keeps leaving the piece (at most SLIT_EXTENSION_VOXELS),
  so that it never comes out through a thin object or layer into the same piece again. A free
  rim (the membrane ends inside the silicone) stays as it is.
- channels: the resin pour hole and vents, as the pins form them.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from .. import config
from ..membranes import CLASS_HULL, CLASS_OBJECT, TAG_MEMBRANE, TAG_PARTING, project, trilinear
from .meshes import TriMesh, _manifold3d, field_manifold, to_manifold


def membrane_faces_of(cut_mesh, cuts, side, k):
    """Boolean mask of C's faces that are membranes of piece k (their cut edge joins two voxels
    of side k)."""
    ijk = np.concatenate([np.argwhere(c) for c in cuts])
    s = side[tuple(ijk[cut_mesh.face_edge].T)]
    return (cut_mesh.tags == TAG_MEMBRANE) & (s == k)


def _orient_patches(faces):
    """Faces re-wound so that each patch (faces joined through edges that have exactly two
    faces) is consistently oriented, and the patch label of each face."""
    f = faces.copy()
    m = len(f)
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    face = np.tile(np.arange(m), 3)
    und = np.sort(directed, axis=1)
    n = int(f.max()) + 1
    _, inv, cnt = np.unique(und[:, 0] * n + und[:, 1], return_inverse=True, return_counts=True)
    inv = inv.ravel()
    two = np.nonzero(cnt[inv] == 2)[0]
    two = two[np.argsort(inv[two], kind="stable")]
    ha, hb = two[0::2], two[1::2]
    fa, fb = face[ha], face[hb]
    # the shared edge written the same way in both faces: one of them must be flipped
    same = np.all(directed[ha] == directed[hb], axis=1).astype(np.int8) + 1  # 1 opposite, 2 same
    g = coo_matrix((same, (fa, fb)), shape=(m, m)).tocsr()
    g = (g + g.T).tocsr()
    ncomp, lab = connected_components(g, directed=False)
    flip = np.zeros(m, dtype=bool)
    for c in range(ncomp):
        root = int(np.argmax(lab == c))
        nodes, pred = breadth_first_order(g, root, directed=False, return_predecessors=True)
        for node in nodes[1:]:
            p = pred[node]
            flip[node] = flip[p] ^ (g[p, node] == 2)
    f[flip] = f[flip][:, ::-1]
    return f, lab


def _vertex_normals(v, f):
    t = v[f]
    fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    vn = np.zeros_like(v)
    for c in range(3):
        np.add.at(vn, f[:, c], fn)
    ln = np.linalg.norm(vn, axis=1, keepdims=True)
    return vn / np.maximum(ln, 1e-12), ln.ravel() > 1e-12


def slit_sheet(cut_mesh, mem_mask, g_k, phi_m, phi_h, grid):
    """The membranes of one piece with their rims carried over the surfaces they end on, as
    separate consistently oriented patches: list of (vertices, faces)."""
    f_all = cut_mesh.faces
    sub = f_all[mem_mask]
    if len(sub) == 0:
        return []
    v0 = np.asarray(cut_mesh.vertices, dtype=np.float64)
    on_parting = np.zeros(len(v0), dtype=bool)
    on_parting[f_all[cut_mesh.tags == TAG_PARTING].ravel()] = True
    cls = cut_mesh.vertex_class
    sub, patch = _orient_patches(sub)
    L = config.SLIT_EXTENSION_VOXELS * grid.voxel_size
    out = []
    for p in np.unique(patch):
        pf = sub[patch == p]
        used = np.unique(pf)
        remap = np.full(len(v0), -1, np.int64)
        remap[used] = np.arange(len(used))
        v = v0[used].copy()
        f = remap[pf]
        J = on_parting[used]
        onM = (cls[used] == CLASS_OBJECT) & ~J
        onH = (cls[used] == CLASS_HULL) & ~J
        # rim edges, as written in their face (a -> b)
        directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        und = np.sort(directed, axis=1)
        _, inv, cnt = np.unique(und[:, 0] * len(v) + und[:, 1], return_inverse=True, return_counts=True)
        rim = directed[cnt[inv.ravel()] == 1]
        rv = np.unique(rim)
        if np.any(J[rv]):
            jj = rv[J[rv]]
            v[jj] = project(v[jj], g_k, grid)
        dirn = np.zeros((len(v), 3))
        for mask, fld, sgn in ((J, g_k, 1.0), (onM | (J & (cls[used] == CLASS_OBJECT)), phi_m, -1.0),
                               (onH, phi_h, 1.0)):
            sel = rv[mask[rv]]
            if len(sel):
                _, gr = trilinear(fld, grid, v[sel])
                gr /= np.maximum(np.linalg.norm(gr, axis=1, keepdims=True), 1e-12)
                dirn[sel] += sgn * gr
        ln = np.linalg.norm(dirn, axis=1)
        ok = ln > 1e-9
        dirn[ok] /= ln[ok, None]
        ext_edges = rim[ok[rim[:, 0]] & ok[rim[:, 1]]]
        if len(ext_edges):
            a, b = ext_edges[:, 0], ext_edges[:, 1]
            # new vertices: one per extended rim vertex
            ev = np.unique(ext_edges)
            new_id = np.full(len(v), -1, np.int64)
            new_id[ev] = len(v) + np.arange(len(ev))
            reach = _reach(v[ev], dirn[ev], L, g_k, phi_m, phi_h, grid)
            v = np.concatenate([v, v[ev] + reach[:, None] * dirn[ev]])
            a2, b2 = new_id[a], new_id[b]
            # the strip continues the patch's orientation: edge a -> b in the face, b -> a here
            f = np.concatenate([f, np.stack([b, a, a2], axis=1), np.stack([b, a2, b2], axis=1)])
        out.append((v, f, _to_boundary(v, g_k, phi_m, phi_h, grid)))
    return out


def _to_boundary(points, g_k, phi_m, phi_h, grid):
    """For points within a voxel of the piece's boundary (the object, the parting surface or H),
    the point on that boundary straight across (along the gradient of the piece's field
    max(g_k, -phi_M, phi_H)) and a little beyond; NaN for the others. A membrane that runs along
    the object or the parting surface at less than a voxel leaves a thin sheet of the piece
    between its slit and that surface - which the voxels never had, and which a slit of its own
    thickness would turn into a bridge, a handle: the slit takes that sheet with it."""
    from scipy import ndimage

    q = grid.world_to_index(points).T
    vals = np.stack([ndimage.map_coordinates(f, q, order=1, mode="nearest") * s
                     for f, s in ((g_k, 1.0), (phi_m, -1.0), (phi_h, 1.0))], axis=1)
    which = np.argmax(vals, axis=1)
    F = vals[np.arange(len(points)), which]
    out = np.full((len(points), 3), np.nan)
    near = (F > -config.SLIT_BOUNDARY_REACH * grid.voxel_size) & (F < 0)
    for j, (fld, sgn) in enumerate(((g_k, 1.0), (phi_m, -1.0), (phi_h, 1.0))):
        sel = near & (which == j)
        if sel.any():
            _, gr = trilinear(fld, grid, points[sel])
            gr = sgn * gr
            ln = np.linalg.norm(gr, axis=1, keepdims=True)
            ok = ln[:, 0] > 1e-9
            step = (-F[sel][:, None] + 0.5 * grid.voxel_size) * gr / np.maximum(ln, 1e-12)
            out[np.nonzero(sel)[0][ok]] = points[sel][ok] + step[ok]
    return out


def _reach(points, dirs, length, g_k, phi_m, phi_h, grid, steps: int = 8):
    """How far each rim strip goes: along its direction while it keeps leaving the piece (the
    piece's field max(g_k, -phi_M, phi_H) rises), at most `length`: past a thin object or a thin
    layer of the other piece it would come out into the same piece again and pierce it."""
    from scipy import ndimage

    t = np.linspace(0.0, length, steps + 1)
    vals = []
    for ti in t:
        q = grid.world_to_index(points + ti * dirs).T
        f = np.maximum(np.maximum(ndimage.map_coordinates(g_k, q, order=1, mode="nearest"),
                                  -ndimage.map_coordinates(phi_m, q, order=1, mode="nearest")),
                       ndimage.map_coordinates(phi_h, q, order=1, mode="nearest"))
        vals.append(f)
    vals = np.stack(vals, axis=1)  # (n, steps + 1)
    falling = np.diff(vals, axis=1) < 0
    first = np.where(falling.any(axis=1), np.argmax(falling, axis=1), steps)
    return t[first]


def slit_manifold(patches, wall: float):
    """The union of per-triangle prisms (+-wall/2 along vertex normals) of the patches, each
    grown over to the boundary points of its vertices that have one (_to_boundary)."""
    mf = _manifold3d()
    parts = []
    for v, f, across in patches:
        vn, _ = _vertex_normals(v, f)
        top = v[f] + 0.5 * wall * vn[f]
        bot = v[f] - 0.5 * wall * vn[f]
        far = across[f]  # (m, 3, 3), NaN where a vertex has no boundary near
        for pts, extra in zip(np.concatenate([top, bot], axis=1), far):
            extra = extra[np.isfinite(extra[:, 0])]
            if len(extra):
                pts = np.concatenate([pts, extra])
            hull = mf.Manifold.hull_points(pts)
            if not hull.is_empty():
                parts.append(hull)
    if not parts:
        return mf.Manifold()
    return mf.Manifold.batch_boolean(parts, mf.OpType.Add)


def region_field(G_k, phi_m, clip, h, exact: bool):
    """The field whose negative part is side k's region Z_k: {G_k < 0} within the clip box, out
    of the object. Exact path: the object as a quarter-voxel layer (its own mesh is subtracted
    next, and it keeps out the crevices narrower than the grid, which the analysis did not see);
    voxel path: phi_M itself."""
    layer = np.float32(config.REGION_OBJECT_LAYER * h) if exact else np.float32(0.0)
    return np.maximum(np.maximum(G_k, clip), -phi_m - layer)


def patch_manifolds(patches, wall: float):
    """One slit manifold per membrane patch."""
    return [slit_manifold([pt], wall) for pt in patches]


def choose_slits(region, slits, h: float):
    """The slits that do their job on the real geometry: each patch's effect on the region's
    Euler characteristic, measured in a box around it (chi is additive, so the box sees the whole
    change): a slit that opens a tunnel raises it by 2, one that cuts nothing leaves it, and one
    that runs along the object or the parting surface closer than the voxels resolve pierces a
    thin sheet and makes a bridge, a handle (chi - 2): that one is left out, with its wall in the
    metamold. Returns (union of the kept slits, report)."""
    from .meshes import counts, from_manifold

    mf = _manifold3d()
    kept, dropped = [], []
    for i, s in enumerate(slits):
        if s.is_empty():
            continue
        lo, hi = np.asarray(s.bounding_box()[:3]), np.asarray(s.bounding_box()[3:])
        box = mf.Manifold.cube((hi - lo + 4 * h).tolist()).translate((lo - 2 * h).tolist())
        before = region ^ box
        after = before - s
        d = counts(from_manifold(after)).euler - counts(from_manifold(before)).euler if not before.is_empty() else 0
        (dropped if d < 0 else kept).append((i, d))
    report = {"patches": len(slits), "kept": len(kept), "opens_tunnels": sum(1 for _, d in kept if d > 0),
              "left_out": [i for i, _ in dropped]}
    use = [slits[i] for i, _ in kept]
    return (mf.Manifold.batch_boolean(use, mf.OpType.Add) if use else mf.Manifold()), report
