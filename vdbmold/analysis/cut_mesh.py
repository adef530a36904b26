"""Stage 7: cut flags on grid edges -> one triangle mesh C (non-manifold dual contouring).

Every cut edge between two neighbouring voxel centres becomes one quad whose corners are the
dual vertices of the four grid cells around that edge (a cell is the cube spanned by eight
neighbouring voxel centres). Each cell with at least one cut edge has exactly one dual vertex,
at the mean of the midpoints of its cut edges (surface nets, Gibson 1998), so quads that share
a cell share the vertex: junctions where three or more patches meet come out as non-manifold
edges, a membrane that ends inside the silicone keeps an open boundary there, and nothing is
duplicated. Vertices of cells that touch the object (a corner with phi_M <= 0) are moved onto M,
those of cells that touch the outside of H (a corner with phi_H >= 0) onto dH, by Newton steps
on the trilinear field. Each quad is split along its shorter diagonal; faces keep the tag of
their edge (TAG_PARTING, TAG_MEMBRANE) and parting faces are oriented from side 1 to side 2.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from vdbmold.errors import InputError
from vdbmold.grid import Grid
from vdbmold.kernels.dual_contouring import dual_quads, split_quads

TAG_PARTING = 1
TAG_MEMBRANE = 2
CLASS_FREE, CLASS_OBJECT, CLASS_HULL = 0, 1, 2


@dataclass
class CutMesh:
    """The mesh C: vertices (n, 3) mm, faces (m, 3), per-face tag, per-vertex class
    (CLASS_FREE / CLASS_OBJECT / CLASS_HULL) and the grid cell of each vertex."""

    vertices: np.ndarray
    faces: np.ndarray
    tags: np.ndarray
    vertex_class: np.ndarray
    cells: np.ndarray  # (n, 3) int, the cell whose dual vertex it is
    face_edge: np.ndarray = None  # (m,) the cut edge each face comes from (x-, then y-, then z-edges)

    def part(self, tag: int) -> CutMesh:
        """The sub-mesh of faces with `tag` (vertices compacted)."""
        keep = self.tags == tag
        f = self.faces[keep]
        used = np.unique(f)
        remap = np.full(len(self.vertices), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        fe = None if self.face_edge is None else self.face_edge[keep]
        return CutMesh(self.vertices[used], remap[f], self.tags[keep], self.vertex_class[used], self.cells[used], fe)

    def area(self) -> float:
        tri = self.vertices[self.faces]
        return float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum() / 2)


def _check_cuts(cuts, shape):
    if len(cuts) != 3:
        raise InputError("cuts must be three arrays (x-, y- and z-edges)")
    for a, c in enumerate(cuts):
        want = list(shape)
        want[a] -= 1
        if tuple(np.shape(c)) != tuple(want):
            raise InputError(
                f"cut array {a} must have shape {tuple(want)} for a grid of {tuple(shape)}, got {np.shape(c)}"
            )


def trilinear(field: np.ndarray, grid: Grid, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Field value and gradient (central differences of the interpolant) at points (n, 3)."""
    q = grid.world_to_index(pts).T
    val = ndimage.map_coordinates(field, q, order=1, mode="nearest")
    h = grid.voxel_size
    grad = np.empty((len(pts), 3))
    for a in range(3):
        qp = q.copy()
        qm = q.copy()
        qp[a] += 0.5
        qm[a] -= 0.5
        grad[:, a] = (
            ndimage.map_coordinates(field, qp, order=1, mode="nearest")
            - ndimage.map_coordinates(field, qm, order=1, mode="nearest")
        ) / h
    return val, grad


def project(points: np.ndarray, field: np.ndarray, grid: Grid, iterations: int = 4) -> np.ndarray:
    """Move points onto the zero level of a signed distance field (Newton steps)."""
    p = np.array(points, dtype=np.float64)
    if len(p) == 0:
        return p
    for _ in range(iterations):
        val, g = trilinear(field, grid, p)
        n2 = np.maximum((g * g).sum(axis=1), 1e-12)
        p -= (val / n2)[:, None] * g
    return p


def extract(
    cuts: tuple,
    grid: Grid,
    object_sdf: np.ndarray | None = None,
    hull_sdf: np.ndarray | None = None,
    tags: tuple | None = None,
    side: np.ndarray | None = None,
) -> CutMesh:
    """The mesh C of a set of cut grid edges.

    Parameters
    ----------
    cuts : (cut_x (nx-1, ny, nz), cut_y (nx, ny-1, nz), cut_z (nx, ny, nz-1)) bool
    grid : Grid
    object_sdf, hull_sdf : (nx, ny, nz) float, optional — vertices of cells touching the object
        (phi_M <= 0 at a corner) go onto M, those touching the outside of H onto dH
    tags : three int arrays like `cuts`, optional (default TAG_PARTING everywhere)
    side : (nx, ny, nz) int, optional — orients each face from side 1 to side 2
    """
    shape = tuple(grid.shape)
    _check_cuts(cuts, shape)
    cell_shape = tuple(s - 1 for s in shape)
    ijks, axes, ftags, fdir = _cut_edges(cuts, shape, tags, side)
    if not ijks:
        empty = np.zeros((0, 3))
        return CutMesh(
            empty,
            np.zeros((0, 3), np.int64),
            np.zeros(0, np.int8),
            np.zeros(0, np.int8),
            np.zeros((0, 3), np.int64),
            np.zeros(0, np.int64),
        )
    ftags = np.concatenate(ftags)
    fdir = np.concatenate(fdir)
    scratch = np.full(int(np.prod(cell_shape)), -1, dtype=np.int32)
    verts, qv, active = dual_quads(
        np.concatenate(ijks),
        np.concatenate(axes),
        np.asarray(shape, np.int64),
        np.asarray(grid.origin, np.float64),
        float(grid.voxel_size),
        scratch,
    )
    cell_ijk = np.stack(np.unravel_index(active, cell_shape), axis=1)
    vclass = np.zeros(len(active), np.int8)
    if hull_sdf is not None:
        touch_h = _cell_touch(hull_sdf >= 0, cell_ijk)
        vclass[touch_h] = CLASS_HULL
        verts[touch_h] = project(verts[touch_h], hull_sdf, grid)
    if object_sdf is not None:
        touch_m = _cell_touch(object_sdf <= 0, cell_ijk)
        vclass[touch_m] = CLASS_OBJECT
        verts[touch_m] = project(verts[touch_m], object_sdf, grid)
    # orientation: reverse the ring where the face must point the other way
    qv = np.where(fdir[:, None] > 0, qv, qv[:, ::-1])
    # two triangles per quad (kernels/dual_contouring.split_quads: shorter diagonal, avoiding degenerate ones)
    tiny = (1e-9 * grid.voxel_size) ** 2
    faces, keep = split_quads(verts, np.ascontiguousarray(qv), tiny)
    tags_f = np.concatenate([ftags, ftags])
    edge_f = np.concatenate([np.arange(len(qv)), np.arange(len(qv))])
    faces = faces[keep]
    used = np.zeros(len(verts), dtype=bool)
    used[faces.ravel()] = True
    remap = np.cumsum(used) - 1
    return CutMesh(verts[used], remap[faces].astype(np.int64), tags_f[keep], vclass[used], cell_ijk[used], edge_f[keep])


def _cut_edges(cuts, shape: tuple, tags, side) -> tuple:
    """Per axis with a cut edge: the edges' voxel indices (k, 3), their axis, their tag
    (TAG_PARTING where `tags` is None) and the direction of their face (+1, or -1 where the edge
    starts on side 2, so that faces point from side 1 to side 2). Refuses an edge on the grid's
    border, where it has no four cells. Returns four lists of arrays, empty when nothing is cut."""
    ijks, axes, ftags, fdir = [], [], [], []
    for a in range(3):
        ijk = np.argwhere(cuts[a])
        if len(ijk) == 0:
            continue
        u, v = (a + 1) % 3, (a + 2) % 3
        if (
            np.any(ijk[:, u] == 0)
            or np.any(ijk[:, v] == 0)
            or np.any(ijk[:, u] == shape[u] - 1)
            or np.any(ijk[:, v] == shape[v] - 1)
        ):
            raise InputError("a cut edge lies on the border of the grid, where it has no four cells")
        ijks.append(ijk)
        axes.append(np.full(len(ijk), a, dtype=np.int64))
        ftags.append(
            np.full(len(ijk), TAG_PARTING, np.int8)
            if tags is None
            else np.asarray(tags[a])[tuple(ijk.T)].astype(np.int8)
        )
        if side is not None:
            fdir.append(np.where(side[tuple(ijk.T)] == 2, -1, 1).astype(np.int8))  # normal from side 1 to 2
        else:
            fdir.append(np.ones(len(ijk), np.int8))
    return ijks, axes, ftags, fdir


def _cell_touch(mask, cell_ijk):
    """Cells (n, 3) with at least one of their eight corners in `mask`."""
    out = np.zeros(len(cell_ijk), dtype=bool)
    for d in np.ndindex(2, 2, 2):
        out |= mask[tuple((cell_ijk + np.array(d)).T)]
    return out


def patch_count(mesh: CutMesh) -> int:
    """Connected patches (faces sharing an edge) of a cut mesh."""
    if len(mesh.faces) == 0:
        return 0
    f = mesh.faces
    e = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    n = len(mesh.vertices)
    key = e[:, 0] * n + e[:, 1]
    face = np.repeat(np.arange(len(f)), 3)
    order = np.argsort(key, kind="stable")
    k = key[order]
    same = k[1:] == k[:-1]
    a, b = face[order][:-1][same], face[order][1:][same]
    g = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(len(f), len(f)))
    return int(connected_components(g, directed=False)[0])


def write_ply(path: str | Path, mesh: CutMesh) -> None:
    """Binary PLY with a per-face `tag` (1 parting, 2 membrane) and per-vertex `class`."""
    v = np.asarray(mesh.vertices, dtype="<f4")
    f = np.asarray(mesh.faces)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment vdbmold cut mesh C: tag 1 parting, 2 membrane; "
        "class 0 free, 1 on object, 2 on outer boundary\n"
        f"element vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar class\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nproperty uchar tag\n"
        "end_header\n"
    ).encode()
    vrec = np.zeros(len(v), dtype=[("p", "<f4", 3), ("c", "u1")])
    vrec["p"] = v
    vrec["c"] = mesh.vertex_class
    frec = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", 3), ("t", "u1")])
    frec["n"] = 3
    frec["i"] = f
    frec["t"] = mesh.tags
    with open(path, "wb") as fh:
        fh.write(header)
        fh.write(vrec.tobytes())
        fh.write(frec.tobytes())


def read_ply(path: str | Path) -> CutMesh:
    """Read back a PLY written by `write_ply` (the cut mesh C with its tags and classes)."""
    with open(path, "rb") as fh:
        data = fh.read()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise InputError(f"{path} is not a PLY file")
    header = data[:end].decode("ascii", "replace").splitlines()
    counts = {ln.split()[1]: int(ln.split()[2]) for ln in header if ln.startswith("element ")}
    if "property uchar class" not in header or "property uchar tag" not in header:
        raise InputError(f"{path} has no per-face tag or per-vertex class: not a vdbmold cut mesh")
    nv, nf = counts.get("vertex", 0), counts.get("face", 0)
    body = data[end + len(b"end_header\n") :]
    vrec = np.frombuffer(body, dtype=[("p", "<f4", 3), ("c", "u1")], count=nv)
    frec = np.frombuffer(body, dtype=[("n", "u1"), ("i", "<i4", 3), ("t", "u1")], count=nf, offset=vrec.nbytes)
    return CutMesh(
        vrec["p"].astype(np.float64),
        frec["i"].astype(np.int64),
        frec["t"].astype(np.int8),
        vrec["c"].astype(np.int8),
        np.zeros((nv, 3), np.int64),
    )
