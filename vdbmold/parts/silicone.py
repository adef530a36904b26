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
  grad phi_H. A free rim (the membrane ends inside the silicone) stays as it is.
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
            v = np.concatenate([v, v[ev] + L * dirn[ev]])
            a2, b2 = new_id[a], new_id[b]
            # the strip continues the patch's orientation: edge a -> b in the face, b -> a here
            f = np.concatenate([f, np.stack([b, a, a2], axis=1), np.stack([b, a2, b2], axis=1)])
        out.append((v, f))
    return out


def slit_manifold(patches, wall: float):
    """The union of per-triangle prisms (+-wall/2 along vertex normals) of the patches."""
    mf = _manifold3d()
    parts = []
    for v, f in patches:
        vn, _ = _vertex_normals(v, f)
        top = v[f] + 0.5 * wall * vn[f]
        bot = v[f] - 0.5 * wall * vn[f]
        for pts in np.concatenate([top, bot], axis=1):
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
