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
- the membrane loop test on the tet graph (kernels/loop_test.loop_test_graph, the voxel test's
  hull segment and fan code);
- the parting surface by marching tetrahedra on the side labels, the membranes likewise through
  the midpoints of their cut edges in every tet they split in two (barycentric dual faces where
  three or more groups meet), from which their area comes;
- the release check on the tet complex: the Betti numbers of each piece with its cuts as gaps.
(The surfaces and the Betti numbers are computed in reference/tet_mesh.py.)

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
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tetgen
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from vdbmold import memory
from vdbmold.analysis.loop_test import PREFILTER_VOXELS
from vdbmold.errors import InputError, StageError
from vdbmold.grid import Grid
from vdbmold.io import vdb
from vdbmold.kernels.loop_test import loop_test_graph
from vdbmold.reference.tet_mesh import TetMesh, area, betti_numbers, cut_surface, parting_surface, patches, topology
from vdbmold.state import Design

# TetGen's quality meshes under a volume bound V (fixed volume) have a median edge about 0.7 times
# the edge of the regular tet of volume V (torus at 3 mm: 2.16 mm; bound for L / 0.7: 3.75 mm): the bound is set for L / 0.85
EDGE_TO_VOLUME_EDGE = 0.85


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


def sample_field(field_: np.ndarray, grid: Grid, points: np.ndarray) -> np.ndarray:
    """Trilinear values of a voxel field at points (mm)."""
    g = (np.asarray(points, float) - np.asarray(grid.origin)) / grid.voxel_size
    return ndimage.map_coordinates(np.asarray(field_, np.float32), g.T, order=1, mode="nearest")


def hole_points(vertices: np.ndarray, faces: np.ndarray, object_sdf: np.ndarray, grid: Grid) -> np.ndarray:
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
            val = sample_field(object_sdf, grid, p)
            i = int(np.argmin(val))
            if val[i] < best_val:
                best, best_val = p[i], float(val[i])
        if best is not None:
            out.append(best)
    return np.array(out).reshape(-1, 3)


def mesh_omega(
    obj_v: np.ndarray,
    obj_f: np.ndarray,
    hull_v: np.ndarray,
    hull_f: np.ndarray,
    holes: np.ndarray,
    edge_length: float,
    timeout_s: float = 3600.0,
) -> TetMesh:
    """TetGen's quality tetrahedralisation of the space between the object and the hull.

    TetGen runs in a child process (`python -m vdbmold.reference.tet IN OUT`): on self-intersecting input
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
    mesh = topology(np.asarray(nodes, float), tets)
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
    np.savez(dst, nodes=np.asarray(nodes, float), tets=np.asarray(tets, np.int32), peak_mb=memory.window_peak_mb())
    return 0


def escape(
    mesh: TetMesh,
    object_sdf: np.ndarray,
    grid: Grid,
    hull_point: np.ndarray,
    hull_side: np.ndarray,
    hull_target: np.ndarray,
    hull_sdf: np.ndarray,
    eps: float,
) -> tuple:
    """Sides, exits and parents of every node by multi-source Dijkstra from the escape
    targets on dH (the nodes on dH nearest to target hull voxels)."""
    on_boundary = _boundary_nodes(mesh)
    nb = np.nonzero(on_boundary)[0]
    p = mesh.nodes[nb]
    # boundary nodes on dH, not on M
    on_hull = np.abs(sample_field(hull_sdf, grid, p)) < np.abs(sample_field(object_sdf, grid, p))
    hn = nb[on_hull]
    _, near = cKDTree(hull_point).query(mesh.nodes[hn])
    src = hn[hull_target[near]]
    src_side = hull_side[near][hull_target[near]]
    if not (np.any(src_side == 1) and np.any(src_side == 2)):
        raise StageError("the tetrahedral mesh has no escape targets on one side of the hull")
    a, b = mesh.edges[:, 0], mesh.edges[:, 1]
    length = np.linalg.norm(mesh.nodes[a] - mesh.nodes[b], axis=1)
    d = np.maximum(sample_field(object_sdf, grid, 0.5 * (mesh.nodes[a] + mesh.nodes[b])), 0.0)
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


def membranes_loop_test(
    mesh: TetMesh,
    side: np.ndarray,
    exit_: np.ndarray,
    parent: np.ndarray,
    parting: np.ndarray,
    object_sdf: np.ndarray,
    hull_sdf: np.ndarray,
    grid: Grid,
    spacing: float,
) -> tuple[np.ndarray, int]:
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


class _Stages:
    """Runs the reference's stages one by one, each timed and its peak memory measured, with
    the `progress` callback told of its start and end (as the pipeline's stages are)."""

    def __init__(self, progress: Callable | None) -> None:
        self.progress = progress
        self.timings = {}
        self.memory = {}

    def run(self, name: str, fn: Callable[[], object]) -> object:
        if self.progress:
            self.progress(f"tet {name}", "start", None)
        memory.reset_peak()
        t = time.perf_counter()
        out = fn()
        self.timings[name] = round(time.perf_counter() - t, 4)
        self.memory[name] = round(memory.window_peak_mb(), 1)
        if self.progress:
            self.progress(f"tet {name}", "done", self.timings[name])
        return out


def _edge_length(design: Design, edge_length: float | None) -> float:
    """The target tet edge (mm): `edge_length`, or the voxel size; refuses a design that has not
    reached the hull stage and an edge that is not a positive number."""
    for name in ("mesh", "object_sdf", "hull_sdf", "hull_boundary", "hull_side", "escape_targets"):
        if not design.has(name):
            raise InputError(f"the tetrahedral reference needs the voxel design up to the hull stage ({name} missing)")
    L = float(edge_length if edge_length is not None else design.grid.voxel_size)
    if not np.isfinite(L) or L <= 0:
        raise InputError(f"tet edge length must be a positive number of mm, not {edge_length!r}")
    return L


def reference(
    design: Design, edge_length: float | None = None, progress: Callable | None = None, timeout_s: float = 3600.0
) -> TetResult:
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
        sys.exit("usage: python -m vdbmold.reference.tet IN.npz OUT.npz")
    sys.exit(_worker(sys.argv[1], sys.argv[2]))
