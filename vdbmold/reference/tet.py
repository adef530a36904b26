"""The tetrahedral reference: the method of Alderighi et al. 2019 on a tetrahedral mesh of Omega.

What the paper does, with the voxel pipeline's own choices wherever the two must agree so that
a comparison measures the discretisation and not different inputs:
- Omega, the space between the object M and the hull dH, tetrahedralised by TetGen (a PLC of
  M as given, after the loader's repairs, and dH as the zero level of phi_H; one hole point
  inside each part of M). TetGen, not fTetWild: fTetWild is robust to bad input but took
  124 s for 90 k tetrahedra of knot_tube at a 6 mm edge on this 2-core machine, TetGen 15 s for
  390 k; TetGen refuses self-intersecting input, and that refusal is reported as it is.
- the same parting directions, hull split and seam zone: every node on dH takes the side and
  the escape-target flag of the nearest hull boundary voxel;
- the same metric: an edge costs its length / (d^2 + eps), d = phi_M at the edge's midpoint
  (sampled from the voxel phi_M, the distance field both methods share);
- multi-source Dijkstra on the tet edges from the escape targets (sides, exits, parents);
- the parting rule on tet edges (an edge is cut where its ends escape to different sides);
- the membrane loop test on the tet graph (`kernels.cuts.loop_test_graph`, the voxel test's
  hull segment and fan code);
- the parting surface by marching tetrahedra on the side labels, the membranes likewise through
  the midpoints of their cut edges in every tet they split in two (barycentric dual faces where
  three or more groups meet), from which their area comes;
- the release check on the tet complex: the Betti numbers of each piece with its cuts as gaps.

What the method does not promise is that the pieces are balls: it has no repair of its labels.
Where the parting line meets M, a node on M escapes to both sides at nearly the same cost (the
torus of tests/test_tet.py at 3 mm: within 1-4 %, against ~10 % a few mm out in the silicone,
and less than the graph distance's own error on unstructured tets), so its side is decided by
the mesh's irregularity and by rounding: the labels interleave along the line, and a one-node
finger of one side on M is a tunnel of the other piece, since M is a hole of the complex. Which
nodes those are changes with the last bits of the input (TetGen meshes a torus whose vertices
differ by 1e-15 mm into another mesh), so on such models the Betti numbers change between
processors. They are reported as they are (docs/compare.md).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tetgen
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from vdbmold.analysis.loop_test import PREFILTER_VOXELS
from vdbmold.errors import InputError, StageError
from vdbmold.io import vdb
from vdbmold.kernels.loop_test import loop_test_graph

# the six edges and four faces of a tetrahedron (local vertex numbers)
TET_EDGES = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)], dtype=np.int64)
TET_FACES = np.array([(1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2)], dtype=np.int64)
# TetGen's quality meshes under a volume bound V (fixed volume) have a median edge about 0.7 times
# the edge of the regular tet of volume V (torus at 3 mm: 2.16 mm; bound for L / 0.7: 3.75 mm): the bound is set for L / 0.85
EDGE_TO_VOLUME_EDGE = 0.85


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


@dataclass
class TetResult:
    mesh: TetMesh
    side: np.ndarray  # (n,) int8 per node
    exit: np.ndarray  # (n,) source node each node escapes to (-1 unreached)
    parent: np.ndarray  # (n,) int32 previous node on the escape path (-1 at sources)
    parting: np.ndarray  # (e,) bool
    membrane: np.ndarray  # (e,) bool
    pieces: list
    parting_surface: tuple  # (vertices, faces)
    membrane_surface: tuple  # (vertices, faces)
    timings: dict = field(default_factory=dict)
    memory_mb: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)


def _sample(field_, grid, points):
    """Trilinear values of a voxel field at points (mm)."""
    g = (np.asarray(points, float) - np.asarray(grid.origin)) / grid.voxel_size
    return ndimage.map_coordinates(np.asarray(field_, np.float32), g.T, order=1, mode="nearest")


def hole_points(vertices, faces, object_sdf, grid):
    """One point inside each connected part of M (TetGen's holes): of the face centroids
    pushed inwards by a quarter to two voxels, the one deepest in phi_M, per part."""
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    n = len(v)
    g = coo_matrix((np.ones(3 * len(f)), (f[:, [0, 1, 2]].ravel(), f[:, [1, 2, 0]].ravel())), shape=(n, n))
    k, lab = connected_components(g, directed=False)
    tri = v[f]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-30)
    cen = tri.mean(axis=1)
    face_lab = lab[f[:, 0]]
    out = []
    for part in range(k):
        sel = np.nonzero(face_lab == part)[0]
        if len(sel) == 0:
            continue
        best, best_val = None, 0.0
        for t in (0.25, 0.5, 1.0, 2.0):
            p = cen[sel] - t * grid.voxel_size * nrm[sel]
            val = _sample(object_sdf, grid, p)
            i = int(np.argmin(val))
            if val[i] < best_val:
                best, best_val = p[i], float(val[i])
        if best is not None:
            out.append(best)
    return np.array(out).reshape(-1, 3)


def mesh_omega(obj_v, obj_f, hull_v, hull_f, holes, edge_length: float, timeout_s: float = 3600.0) -> TetMesh:
    """TetGen's quality tetrahedralisation of the space between the object and the hull.

    TetGen runs in a child process (`python -m vdbmold.tet IN OUT`): on self-intersecting input
    it can abort the whole process (seen: malloc() invalid size on two overlapping spheres),
    which must not take the voxel result with it. Raises StageError when it fails."""
    V = np.vstack([np.asarray(hull_v, float), np.asarray(obj_v, float)])
    F = np.vstack([np.asarray(hull_f, np.int64), np.asarray(obj_f, np.int64) + len(hull_v)]).astype(np.int32)
    with tempfile.TemporaryDirectory(prefix="vdbmold-tet-") as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(
            src,
            vertices=V,
            faces=F,
            holes=np.asarray(holes, float).reshape(-1, 3),
            maxvolume=(float(edge_length) / EDGE_TO_VOLUME_EDGE) ** 3 / (6 * np.sqrt(2)),
        )
        try:
            # in the temporary folder: TetGen writes files of what it skipped into its working folder
            env = dict(
                os.environ,
                PYTHONPATH=os.pathsep.join(
                    [str(Path(__file__).resolve().parents[1])] + [p for p in [os.environ.get("PYTHONPATH")] if p]
                ),
            )
            proc = subprocess.run(
                [sys.executable, "-m", "vdbmold.reference.tet", str(src), str(dst)],
                capture_output=True,
                text=True,
                timeout=timeout_s,
                cwd=tmp,
                env=env,
            )
        except subprocess.TimeoutExpired as exc:
            raise StageError(f"TetGen did not finish within {timeout_s:.0f} s") from exc
        if proc.returncode != 0 or not dst.exists():
            why = (proc.stderr or proc.stdout).strip().splitlines()
            why = why[-1] if why else f"exit status {proc.returncode}"
            raise StageError(
                f"TetGen could not tetrahedralise Omega ({why}); the object's surface is probably "
                f"self-intersecting or not closed, as scans often are"
            )
        with np.load(dst) as z:
            nodes, tets, peak = z["nodes"], z["tets"].astype(np.int64), float(z["peak_mb"])
    if len(tets) == 0:
        raise StageError("TetGen returned no tetrahedra for Omega")
    mesh = _topology(np.asarray(nodes, float), tets)
    mesh.mesher_peak_mb = peak
    return mesh


def _worker(src, dst) -> int:
    """The child process of `mesh_omega`."""
    with np.load(src) as z:
        tg = tetgen.TetGen(z["vertices"], z["faces"])
        for p in z["holes"]:
            tg.add_hole(np.asarray(p, float))
        nodes, tets = tg.tetrahedralize(
            quality=True, minratio=1.5, fixedvolume=True, maxvolume=float(z["maxvolume"]), verbose=0
        )[:2]
    np.savez(dst, nodes=np.asarray(nodes, float), tets=np.asarray(tets, np.int32), peak_mb=_peak_mb())
    return 0


def _topology(nodes, tets) -> TetMesh:
    e = np.sort(tets[:, TET_EDGES].reshape(-1, 2), axis=1)
    edges, inv = np.unique(e, axis=0, return_inverse=True)
    f = np.sort(tets[:, TET_FACES].reshape(-1, 3), axis=1)
    faces, finv = np.unique(f, axis=0, return_inverse=True)
    return TetMesh(nodes, tets, edges, inv.reshape(-1, 6), faces, finv.reshape(-1, 4))


def escape(mesh: TetMesh, object_sdf, grid, hull_point, hull_side, hull_target, hull_sdf, eps: float):
    """Sides, exits and parents of every node by multi-source Dijkstra from the escape
    targets on dH (the nodes on dH nearest to target hull voxels)."""
    on_boundary = _boundary_nodes(mesh)
    nb = np.nonzero(on_boundary)[0]
    p = mesh.nodes[nb]
    # boundary nodes on dH, not on M
    on_hull = np.abs(_sample(hull_sdf, grid, p)) < np.abs(_sample(object_sdf, grid, p))
    hn = nb[on_hull]
    _, near = cKDTree(hull_point).query(mesh.nodes[hn])
    src = hn[hull_target[near]]
    src_side = hull_side[near][hull_target[near]]
    if not (np.any(src_side == 1) and np.any(src_side == 2)):
        raise StageError("the tetrahedral mesh has no escape targets on one side of the hull")
    a, b = mesh.edges[:, 0], mesh.edges[:, 1]
    length = np.linalg.norm(mesh.nodes[a] - mesh.nodes[b], axis=1)
    d = np.maximum(_sample(object_sdf, grid, 0.5 * (mesh.nodes[a] + mesh.nodes[b])), 0.0)
    w = length / (d * d + eps)
    n = len(mesh.nodes)
    G = coo_matrix((w, (a, b)), shape=(n, n)).tocsr()
    dist, pred, origin = dijkstra(G, directed=False, indices=src, min_only=True, return_predecessors=True)
    side_of = np.zeros(n, np.int8)
    side_of[src] = src_side
    reached = origin >= 0
    side = np.zeros(n, np.int8)
    side[reached] = side_of[origin[reached]]
    parent = np.where(pred < 0, -1, pred).astype(np.int32)
    exit_ = np.where(reached, origin, -1).astype(np.int64)
    return side, exit_, parent, dist, int((~reached).sum()), len(src)


def _boundary_nodes(mesh: TetMesh):
    count = np.bincount(mesh.tet_faces.ravel(), minlength=len(mesh.faces))
    out = np.zeros(len(mesh.nodes), bool)
    out[mesh.faces[count == 1].ravel()] = True
    return out


def membranes_loop_test(mesh: TetMesh, side, exit_, parent, parting, object_sdf, hull_sdf, grid, spacing: float):
    """Membrane cuts by the loop test on the tet graph: uncut same-side edges whose exit
    points are more than PREFILTER_VOXELS * spacing apart."""
    a, b = mesh.edges[:, 0], mesh.edges[:, 1]
    ok = (side[a] > 0) & (side[a] == side[b]) & ~parting & (exit_[a] >= 0) & (exit_[b] >= 0)
    wa = mesh.nodes[np.maximum(exit_[a], 0)]
    wb = mesh.nodes[np.maximum(exit_[b], 0)]
    cand = np.nonzero(ok & (np.linalg.norm(wa - wb, axis=1) > PREFILTER_VOXELS * spacing))[0]
    cut = np.zeros(len(mesh.edges), bool)
    if len(cand):
        res = loop_test_graph(
            a[cand].astype(np.int64),
            b[cand].astype(np.int64),
            parent,
            np.ascontiguousarray(mesh.nodes),
            np.ascontiguousarray(wa[cand]),
            np.ascontiguousarray(wb[cand]),
            np.ascontiguousarray(object_sdf, np.float32).ravel(),
            np.ascontiguousarray(hull_sdf, np.float32).ravel(),
            np.array(grid.shape, np.int64),
            np.array(grid.origin, float),
            float(grid.voxel_size),
            8 * int(sum(grid.shape)),
            0.5 * spacing,
        )
        cut[cand[res == 1]] = True
    return cut, len(cand)


def parting_surface(mesh: TetMesh, side):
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


def cut_surface(mesh: TetMesh, cut):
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


def dual_faces(mesh: TetMesh, cut, tets=None):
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


def area(vertices, faces) -> float:
    if len(faces) == 0:
        return 0.0
    tri = vertices[faces]
    return float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum() / 2)


def patches(mesh: TetMesh, cut) -> int:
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


def betti_numbers(mesh: TetMesh, side, cut, s: int):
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


def _peak_mb():
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM"):
                    return int(line.split()[1]) / 1024.0
    except OSError:  # pragma: no cover - not Linux
        pass
    return float("nan")


def reset_peak():
    """Start a new peak-memory window (Linux: clear_refs 5 resets VmHWM)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:  # pragma: no cover
        pass


class _Stages:
    """Runs the reference's stages one by one, each timed and its peak memory measured, with
    the `progress` callback told of its start and end (as the pipeline's stages are)."""

    def __init__(self, progress) -> None:
        self.progress = progress
        self.timings = {}
        self.memory = {}

    def run(self, name: str, fn):
        if self.progress:
            self.progress(f"tet {name}", "start", None)
        reset_peak()
        t = time.perf_counter()
        out = fn()
        self.timings[name] = round(time.perf_counter() - t, 4)
        self.memory[name] = round(_peak_mb(), 1)
        if self.progress:
            self.progress(f"tet {name}", "done", self.timings[name])
        return out


def _edge_length(design, edge_length: float | None) -> float:
    """The target tet edge (mm): `edge_length`, or the voxel size; refuses a design that has not
    reached the hull stage and an edge that is not a positive number."""
    for name in ("mesh", "object_sdf", "hull_sdf", "hull_boundary", "hull_side", "escape_targets"):
        if not design.has(name):
            raise InputError(f"the tetrahedral reference needs the voxel design up to the hull stage ({name} missing)")
    L = float(edge_length if edge_length is not None else design.grid.voxel_size)
    if not np.isfinite(L) or L <= 0:
        raise InputError(f"tet edge length must be a positive number of mm, not {edge_length!r}")
    return L


def reference(design, edge_length: float | None = None, progress=None, timeout_s: float = 3600.0) -> TetResult:
    """The paper's method on a tet mesh of the design's Omega (needs the voxel stages up to
    'hull' for the object, phi_M, phi_H and the hull split). edge_length defaults to the voxel
    size; the tets' median edge length is reported."""
    L = _edge_length(design, edge_length)
    g = design.grid
    stages = _Stages(progress)
    m = design.mesh
    # a clean closed input is meshed as it is; any other (open scans, repaired parts) as the
    # solid's surface, the zero level of phi_M that the voxel stages saw
    ov, of = (m.vertices, m.faces) if m.clean else design.object_surface

    def build():
        hv, hf = vdb.level_set_to_mesh(design.hull_sdf, g, adaptivity=0.5)
        holes = hole_points(ov, of, design.object_sdf, g)
        return mesh_omega(ov, of, hv, hf, holes, L, timeout_s)

    mesh = stages.run("tetrahedralise", build)
    b = design.hull_boundary
    side, exit_, parent, dist, unreached, n_src = stages.run(
        "escape",
        lambda: escape(
            mesh,
            design.object_sdf,
            g,
            b.point,
            design.hull_side,
            design.escape_targets,
            design.hull_sdf,
            design.params["epsilon"],
        ),
    )
    parting = side[mesh.edges[:, 0]] != side[mesh.edges[:, 1]]
    parting &= (side[mesh.edges[:, 0]] > 0) & (side[mesh.edges[:, 1]] > 0)
    spacing = mesh.edge_length
    membrane, n_cand = stages.run(
        "membranes",
        lambda: membranes_loop_test(mesh, side, exit_, parent, parting, design.object_sdf, design.hull_sdf, g, spacing),
    )
    cuts = parting | membrane

    def check():
        return [
            {"side": s, "nodes": int((side == s).sum()), "betti": list(betti_numbers(mesh, side, cuts, s))}
            for s in (1, 2)
        ]

    pieces = stages.run("release", check)
    psurf = stages.run("parting surface", lambda: parting_surface(mesh, side))
    msurf = cut_surface(mesh, membrane)
    report = {
        "mesher": "TetGen",
        "nodes": int(len(mesh.nodes)),
        "tets": int(len(mesh.tets)),
        "edges": int(len(mesh.edges)),
        "target_edge_length_mm": L,
        "median_edge_length_mm": spacing,
        "tetgen_peak_memory_mb": round(mesh.mesher_peak_mb, 1),
        "escape_targets": n_src,
        "unreached_nodes": unreached,
        "parting_cut_edges": int(parting.sum()),
        # the same without the membranes, to tell tunnels the membranes closed from label artefacts
        "pieces_without_membranes": [list(betti_numbers(mesh, side, parting, s)) for s in (1, 2)],
        "membrane_candidates": n_cand,
        "membrane_edges": int(membrane.sum()),
        "membrane_area_mm2": area(*msurf),
        "membrane_patches": patches(mesh, membrane),
        "parting_surface_area_mm2": area(*psurf),
    }
    return TetResult(
        mesh, side, exit_, parent, parting, membrane, pieces, psurf, msurf, stages.timings, stages.memory, report
    )


if __name__ == "__main__":  # the TetGen child process of mesh_omega
    if len(sys.argv) != 3:
        sys.exit("usage: python -m vdbmold.tet IN.npz OUT.npz")
    sys.exit(_worker(sys.argv[1], sys.argv[2]))
