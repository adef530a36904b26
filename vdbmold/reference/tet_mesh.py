"""The tetrahedral mesh of Omega (`TetMesh`) and what the reference reads off it once every
node has a side and some edges are cut: the parting surface by marching tetrahedra, the surface
of a set of cut edges (the membranes), their area and patch count, and the Betti numbers of a
piece of the tet complex with its cuts as gaps (reference/tet.py runs the method itself).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

# the six edges and four faces of a tetrahedron (local vertex numbers)
TET_EDGES = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)], dtype=np.int64)
TET_FACES = np.array([(1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2)], dtype=np.int64)


@dataclass
class TetMesh:
    nodes: np.ndarray  # (n, 3) mm
    tets: np.ndarray  # (t, 4)
    edges: np.ndarray  # (e, 2) sorted node pairs
    tet_edges: np.ndarray  # (t, 6) edge index of each tet edge (TET_EDGES order)
    faces: np.ndarray  # (f, 3) sorted node triples
    tet_faces: np.ndarray  # (t, 4) face index of each tet face (TET_FACES order)
    mesher_peak_mb: float = float("nan")  # peak memory of the TetGen process

    @property
    def edge_length(self) -> float:
        d = self.nodes[self.edges[:, 0]] - self.nodes[self.edges[:, 1]]
        return float(np.median(np.linalg.norm(d, axis=1)))


def topology(nodes: np.ndarray, tets: np.ndarray) -> TetMesh:
    """The edges and faces of a tetrahedral mesh, each once, and each tet's own."""
    e = np.sort(tets[:, TET_EDGES].reshape(-1, 2), axis=1)
    edges, inv = np.unique(e, axis=0, return_inverse=True)
    f = np.sort(tets[:, TET_FACES].reshape(-1, 3), axis=1)
    faces, finv = np.unique(f, axis=0, return_inverse=True)
    return TetMesh(nodes, tets, edges, inv.reshape(-1, 6), faces, finv.reshape(-1, 4))


def parting_surface(mesh: TetMesh, side: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Marching tetrahedra on the side labels: a triangle (1-3 split) or a quad (2-2 split)
    through the midpoints of every tet's edges whose ends lie on different sides (tets with a
    node outside Omega's labels left out). Returns (vertices, faces)."""
    a, b = mesh.edges[:, 0], mesh.edges[:, 1]
    return cut_surface(mesh, (side[a] != side[b]) & (side[a] > 0) & (side[b] > 0))


def _partition_table():
    """For each of the 64 patterns of cut tet edges (bit k: TET_EDGES[k] cut): the number of
    groups the uncut edges join the four vertices into, and, for two groups, the marching-tet
    face through the midpoints of the cut edges (edge numbers; a quad as four, a triangle with
    -1 last), ordered round the face."""
    groups = np.zeros(64, np.int64)
    face = np.full((64, 4), -1, np.int64)
    for pat in range(64):
        par = list(range(4))

        def find(x, par=par):
            while par[x] != x:
                x = par[x]
            return x

        for k, (i, j) in enumerate(TET_EDGES):
            if not (pat >> k) & 1:
                par[find(i)] = find(j)
        roots = sorted({find(x) for x in range(4)})
        groups[pat] = len(roots)
        if len(roots) == 2:
            g0 = [x for x in range(4) if find(x) == roots[0]]
            g1 = [x for x in range(4) if find(x) == roots[1]]
            if len(g0) > len(g1):
                g0, g1 = g1, g0
            eid = {tuple(e): k for k, e in enumerate(TET_EDGES.tolist())}

            def edge(x, y, eid=eid):
                return eid[(min(x, y), max(x, y))]

            if len(g0) == 1:
                face[pat, :3] = [edge(g0[0], y) for y in g1]
            else:
                (a, b), (c, d) = g0, g1
                face[pat] = [edge(a, c), edge(a, d), edge(b, d), edge(b, c)]
    return groups, face


_GROUPS, _FACE = _partition_table()


def cut_surface(mesh: TetMesh, cut: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A surface of a set of cut edges: in every tet whose uncut edges join its vertices into
    two groups, the marching-tet face through the midpoints of its cut edges (flat where the
    cut is flat, like the parting surface); in tets where three or more groups meet (junctions),
    the barycentric dual faces of their cut edges. Tets whose cut edges do not separate them
    (a membrane's rim) add nothing. Returns (vertices, faces)."""
    pat = (cut[mesh.tet_edges].astype(np.int64) << np.arange(6)).sum(axis=1)
    two = np.nonzero((pat > 0) & (_GROUPS[pat] == 2))[0]
    fe = _FACE[pat[two]]  # local edge numbers
    ge = np.where(fe >= 0, mesh.tet_edges[two[:, None], np.maximum(fe, 0)], -1)
    used = np.unique(ge[ge >= 0])
    remap = np.full(len(mesh.edges), -1, np.int64)
    remap[used] = np.arange(len(used))
    V = 0.5 * (mesh.nodes[mesh.edges[used, 0]] + mesh.nodes[mesh.edges[used, 1]])
    q = np.where(ge >= 0, remap[np.maximum(ge, 0)], -1)
    tri = q[q[:, 3] < 0, :3]
    quad = q[q[:, 3] >= 0]
    F = np.concatenate([tri, quad[:, [0, 1, 2]], quad[:, [0, 2, 3]]])
    many = _GROUPS[pat] >= 3
    if many.any():
        junction = np.zeros(len(mesh.edges), bool)
        junction[np.unique(mesh.tet_edges[many][cut[mesh.tet_edges[many]]])] = True
        dv, df, _ = dual_faces(mesh, junction, tets=np.nonzero(many)[0])
        F = np.concatenate([F, df + len(V)])
        V = np.concatenate([V, dv])
    return V, F.astype(np.int64)


def dual_faces(
    mesh: TetMesh, cut: np.ndarray, tets: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The barycentric dual faces of the cut edges: per cut edge and tet, the quad through the
    edge midpoint, the centroids of the two tet faces on the edge and the tet centroid (two
    triangles), over all tets or the given ones. Returns (vertices, faces, the edge of each
    triangle)."""
    sel = np.arange(len(mesh.tets)) if tets is None else np.asarray(tets, np.int64)
    t_loc, k = np.nonzero(cut[mesh.tet_edges[sel]])
    t_idx = sel[t_loc]
    if len(t_idx) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    T = mesh.tets[t_idx]
    P = mesh.nodes[T]  # (m, 4, 3)
    i, j = TET_EDGES[k, 0], TET_EDGES[k, 1]
    others = np.array([[x for x in range(4) if x not in e] for e in TET_EDGES])[k]
    pi = P[np.arange(len(k)), i]
    pj = P[np.arange(len(k)), j]
    pk = P[np.arange(len(k)), others[:, 0]]
    pl = P[np.arange(len(k)), others[:, 1]]
    m = 0.5 * (pi + pj)
    f1 = (pi + pj + pk) / 3
    f2 = (pi + pj + pl) / 3
    c = P.mean(axis=1)
    V = np.stack([m, f1, c, f2], axis=1).reshape(-1, 3)
    base = 4 * np.arange(len(k))
    F = np.concatenate([np.stack([base, base + 1, base + 2], 1), np.stack([base, base + 2, base + 3], 1)])
    edge = np.concatenate([mesh.tet_edges[t_idx, k]] * 2)
    return V, F, edge


def area(vertices: np.ndarray, faces: np.ndarray) -> float:
    if len(faces) == 0:
        return 0.0
    tri = vertices[faces]
    return float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum() / 2)


def patches(mesh: TetMesh, cut: np.ndarray) -> int:
    """Connected groups of cut edges, two edges joined when they share a tetrahedron."""
    ce = np.nonzero(cut)[0]
    if len(ce) == 0:
        return 0
    t_idx, k = np.nonzero(cut[mesh.tet_edges])
    e = mesh.tet_edges[t_idx, k]
    n_e = len(mesh.edges)
    n_t = len(mesh.tets)
    g = coo_matrix((np.ones(len(e)), (e, n_e + t_idx)), shape=(n_e + n_t, n_e + n_t))
    _, lab = connected_components(g, directed=False)
    return int(len(np.unique(lab[ce])))


def betti_numbers(mesh: TetMesh, side: np.ndarray, cut: np.ndarray, s: int) -> tuple[int, int, int]:
    """(b0, b1, b2) of piece s: the nodes of side s, the edges between them not cut, and the
    triangles and tets all of whose edges are there. b0 by graph labelling, chi by counting,
    b2 by labelling the complement (tets not in the piece, and beyond each boundary component
    of the mesh the region it bounds: outside dH, inside each part of M) through the triangles
    not in the piece: every component but one is a cavity; b1 = b0 + b2 - chi."""
    node_in = side == s
    a, b = mesh.edges[:, 0], mesh.edges[:, 1]
    edge_in = node_in[a] & node_in[b] & ~cut
    V = int(node_in.sum())
    if V == 0:
        return (0, 0, 0)
    # face edges: the three edges of each face, from any tet that has it
    face_edges = np.empty((len(mesh.faces), 3), np.int64)
    fe_local = np.array([[3, 4, 5], [1, 2, 5], [0, 2, 4], [0, 1, 3]])  # TET_FACES' edges in TET_EDGES order
    for q in range(4):
        face_edges[mesh.tet_faces[:, q]] = mesh.tet_edges[:, fe_local[q]]
    face_in = edge_in[face_edges].all(axis=1)
    tet_in = edge_in[mesh.tet_edges].all(axis=1)
    E, F, T = int(edge_in.sum()), int(face_in.sum()), int(tet_in.sum())
    chi = V - E + F - T
    n = len(mesh.nodes)
    g = coo_matrix((np.ones(E), (a[edge_in], b[edge_in])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    b0 = int(len(np.unique(lab[node_in])))
    # the complement: tets not in the piece, plus OUTSIDE (index t) and INSIDE M (t + 1)
    t = len(mesh.tets)
    count = np.bincount(mesh.tet_faces.ravel(), minlength=len(mesh.faces))
    owner = np.full((len(mesh.faces), 2), -1, np.int64)
    flat_f = mesh.tet_faces.ravel()
    flat_t = np.repeat(np.arange(t), 4)
    order = np.argsort(flat_f, kind="stable")
    ff, tt = flat_f[order], flat_t[order]
    first = np.ones(len(ff), bool)
    first[1:] = ff[1:] != ff[:-1]
    owner[ff[first], 0] = tt[first]
    owner[ff[~first], 1] = tt[~first]
    bound = count == 1
    # every boundary face leads to the region beyond it: outside dH, or the inside of one part
    # of M; one complement node per boundary component
    comp = _boundary_components(mesh, bound)
    k = int(comp.max()) + 1 if len(comp) else 0
    owner[np.nonzero(bound)[0], 1] = t + comp
    keep = ~face_in
    u, v = owner[keep, 0], owner[keep, 1]
    g2 = coo_matrix((np.ones(len(u)), (u, v)), shape=(t + k, t + k))
    _, lab2 = connected_components(g2, directed=False)
    nodes_c = np.concatenate([np.nonzero(~tet_in)[0], t + np.arange(k)])
    b2 = int(len(np.unique(lab2[nodes_c]))) - 1
    return (b0, b0 + b2 - chi, b2)


def _boundary_components(mesh: TetMesh, bound):
    """Component number (0, 1, ...) of every boundary face, by shared edges."""
    bf = mesh.faces[bound]
    if len(bf) == 0:
        return np.zeros(0, np.int64)
    n = len(mesh.nodes)
    g = coo_matrix((np.ones(3 * len(bf)), (bf[:, [0, 1, 2]].ravel(), bf[:, [1, 2, 0]].ravel())), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    _, comp = np.unique(lab[bf[:, 0]], return_inverse=True)
    return comp.reshape(-1)
