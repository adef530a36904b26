"""The non-manifold dual-contouring extractor and the constrained smoothing."""

import numpy as np
import pytest
import trimesh

from vdbmold.analysis import cut_mesh
from vdbmold.analysis.escape import parting_cut
from vdbmold.analysis.smoothing import smooth
from vdbmold.errors import InputError
from vdbmold.grid import Grid


def label_cuts(labels):
    """Cut every edge between two labelled (> 0) voxels of different labels."""
    return parting_cut(labels)


def edge_face_counts(faces):
    e = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    return uniq, count


def naive_extract(cuts, grid):
    """Loop-by-loop reference: per cell the mean of its cut-edge midpoints; per cut edge the
    quad of its four cells. Returns the set of quads as frozensets of rounded vertex tuples."""
    cells = {}
    quads = []
    for a in range(3):
        u, v = (a + 1) % 3, (a + 2) % 3
        for ijk in zip(*np.nonzero(cuts[a])):
            mid = grid.index_to_world(np.array(ijk, float) + 0.5 * np.eye(3)[a])
            ring = []
            for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
                c = list(ijk)
                c[u] -= du
                c[v] -= dv
                cells.setdefault(tuple(c), []).append(mid)
                ring.append(tuple(c))
            quads.append(ring)
    pos = {c: np.mean(m, axis=0) for c, m in cells.items()}
    out = {frozenset(tuple(np.round(pos[c], 6)) for c in q) for q in quads}

    def has_area(q):
        p = np.array(sorted(q))
        return (
            len(p) >= 3
            and max(
                np.linalg.norm(np.cross(p[b] - p[0], p[c] - p[0]))
                for b in range(1, len(p))
                for c in range(b + 1, len(p))
            )
            > 1e-9
        )

    # an isolated cut edge makes a quad whose corners coincide or line up: no area, dropped
    return {q for q in out if has_area(q)}


def _quads_of(mesh):
    """Reassemble the quads from the triangles of each cut edge."""
    out = {}
    for f, e in zip(mesh.faces, mesh.face_edge):
        out.setdefault(e, set()).update(f.tolist())
    return {frozenset(tuple(np.round(mesh.vertices[i], 6)) for i in q) for q in out.values()}


@pytest.mark.parametrize("seed", range(6))
def test_random_cut_sets_match_the_naive_extractor(seed):
    rng = np.random.default_rng(seed)
    g = Grid(1.0, (0.0, 0.0, 0.0), (7, 6, 8))
    cuts = []
    for a in range(3):
        shp = list(g.shape)
        shp[a] -= 1
        c = rng.random(shp) < 0.15
        u, v = (a + 1) % 3, (a + 2) % 3
        idx = [slice(None)] * 3
        for ax in (u, v):
            idx2 = list(idx)
            idx2[ax] = [0, -1]
            c[tuple(idx2)] = False
        cuts.append(c)
    mesh = cut_mesh.extract(tuple(cuts), g)
    assert _quads_of(mesh) == naive_extract(cuts, g)
    # one vertex per cell, no degenerate or duplicate faces
    assert len(np.unique(mesh.cells, axis=0)) == len(mesh.vertices)
    tri = mesh.vertices[mesh.faces]
    assert np.all(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) > 0)
    assert len(np.unique(np.sort(mesh.faces, axis=1), axis=0)) == len(mesh.faces)
    assert np.all(np.ptp(mesh.faces, axis=1) > 0)


def _grid(n=12):
    return Grid(1.0, (0.0, 0.0, 0.0), (n, n, n))


def test_plane_is_flat_and_manifold():
    g = _grid()
    lab = np.zeros(g.shape, np.int8)
    lab[1:-1, 1:-1, 1:6] = 1
    lab[1:-1, 1:-1, 6:-1] = 2
    m = cut_mesh.extract(label_cuts(lab), g, side=lab)
    _, count = edge_face_counts(m.faces)
    assert count.max() == 2  # manifold
    assert np.allclose(m.vertices[:, 2], 5.5)
    assert np.allclose(
        np.cross(
            m.vertices[m.faces[:, 1]] - m.vertices[m.faces[:, 0]], m.vertices[m.faces[:, 2]] - m.vertices[m.faces[:, 0]]
        )[:, 2]
        > 0,
        True,
    )
    # its boundary is the one ring around the box
    assert (count == 1).sum() == 4 * 10  # 10 x 10 quads


def test_t_junction_is_non_manifold_exactly_on_the_junction():
    g = _grid()
    lab = np.zeros(g.shape, np.int8)
    lab[1:-1, 1:-1, 1:6] = 1
    lab[1:6, 1:-1, 6:-1] = 2
    lab[6:-1, 1:-1, 6:-1] = 3
    m = cut_mesh.extract(label_cuts(lab), g)
    edges, count = edge_face_counts(m.faces)
    nm = edges[count >= 3]
    assert len(nm) > 0 and count.max() == 3
    p = m.vertices[np.unique(nm)]
    # one straight line along y, within a voxel of where the three regions meet (x = z = 5.5)
    assert np.ptp(p[:, 0]) < 1e-9 and np.ptp(p[:, 2]) < 1e-9
    assert abs(p[0, 0] - 5.5) < 0.5 and abs(p[0, 2] - 5.5) < 0.5 and np.ptp(p[:, 1]) >= 8
    # and only there: no vertex off that line has a non-manifold edge
    x0, z0 = p[0, 0], p[0, 2]
    on_line = np.isclose(m.vertices[:, 0], x0) & np.isclose(m.vertices[:, 2], z0)
    assert set(np.flatnonzero(on_line)) == set(np.unique(nm))


def test_slit_ending_mid_volume_has_its_open_boundary_there():
    g = _grid()
    cz = np.zeros((12, 12, 11), bool)
    cz[1:6, 1:-1, 5] = True  # a half-plane z = 5.5, x <= 5
    cuts = (np.zeros((11, 12, 12), bool), np.zeros((12, 11, 12), bool), cz)
    m = cut_mesh.extract(cuts, g)
    edges, count = edge_face_counts(m.faces)
    bnd = m.vertices[edges[count == 1]].reshape(-1, 3)
    inner = bnd[(bnd[:, 1] > 1.5) & (bnd[:, 1] < 9.5) & (bnd[:, 0] > 2)]  # away from the box walls
    assert np.allclose(inner[:, 0], 5.0)  # the slit's end, x between voxel 5 and the cut's end


def test_three_patches_meet_at_a_line():
    g = _grid(14)
    X, Y, Z = (np.broadcast_to(c, g.shape) for c in g.centers())
    ang = np.arctan2(Y - 6.6, X - 6.6)
    lab = (np.floor((ang + np.pi) / (2 * np.pi / 3)).astype(np.int8) % 3) + 1
    lab[[0, -1], :, :] = 0
    lab[:, [0, -1], :] = 0
    lab[:, :, [0, -1]] = 0
    m = cut_mesh.extract(label_cuts(lab), g)
    edges, count = edge_face_counts(m.faces)
    nm = edges[count >= 3]
    p = m.vertices[np.unique(nm)]
    assert len(p) >= 10 and np.all(np.hypot(p[:, 0] - 6.6, p[:, 1] - 6.6) < 1.0)


def test_cylinder_area_and_smoothing_makes_it_round():
    g = Grid(1.0, (0.0, 0.0, 0.0), (30, 30, 16))
    X, Y, Z = (np.broadcast_to(c, g.shape) for c in g.centers())
    r = np.hypot(X - 14.5, Y - 14.5)
    lab = np.where(r < 9.3, 1, 2).astype(np.int8)
    lab[:, :, [0, -1]] = 0
    lab[[0, -1]] = 0
    lab[:, [0, -1]] = 0
    m = cut_mesh.extract(label_cuts(lab), g, side=lab)
    L = np.ptp(m.vertices[:, 2])
    rr = np.hypot(m.vertices[:, 0] - 14.5, m.vertices[:, 1] - 14.5)
    assert abs(m.area() / (2 * np.pi * 9.3 * L) - 1) < 0.1  # staircase area before smoothing
    s = smooth(m, g, iterations=30)
    rs = np.hypot(s.vertices[:, 0] - 14.5, s.vertices[:, 1] - 14.5)
    mid = (s.vertices[:, 2] > 3) & (s.vertices[:, 2] < 11)
    assert rs[mid].std() < 0.4 * rr[mid].std()
    assert abs(s.area() / (2 * np.pi * 9.3 * L) - 1) < 0.06


def test_staircase_plane_becomes_flat_without_flips():
    g = Grid(1.0, (0.0, 0.0, 0.0), (24, 24, 24))
    X, Y, Z = (np.broadcast_to(c, g.shape) for c in g.centers())
    n = np.array([0.35, 0.2, 1.0])
    n /= np.linalg.norm(n)
    lab = np.where(X * n[0] + Y * n[1] + Z * n[2] < 13.0, 1, 2).astype(np.int8)
    lab[[0, -1]] = 0
    lab[:, [0, -1]] = 0
    lab[:, :, [0, -1]] = 0
    m = cut_mesh.extract(label_cuts(lab), g, side=lab)
    s = smooth(m, g, iterations=40)

    def residual(v):
        c = v.mean(axis=0)
        nn = np.linalg.svd(v - c)[2][-1]
        return np.abs((v - c) @ nn)

    inner = np.all((m.vertices > 4) & (m.vertices < 19), axis=1)
    assert residual(m.vertices[inner]).max() > 0.2
    assert residual(s.vertices[inner]).max() < 0.05
    n0 = np.cross(
        m.vertices[m.faces[:, 1]] - m.vertices[m.faces[:, 0]], m.vertices[m.faces[:, 2]] - m.vertices[m.faces[:, 0]]
    )
    n1 = np.cross(
        s.vertices[s.faces[:, 1]] - s.vertices[s.faces[:, 0]], s.vertices[s.faces[:, 2]] - s.vertices[s.faces[:, 0]]
    )
    assert np.all(np.einsum("ij,ij->i", n0, n1) > 0)


def test_vertices_next_to_the_object_lie_on_it_before_and_after_smoothing():
    g = Grid(1.0, (-16.0, -16.0, -16.0), (33, 33, 33))
    X, Y, Z = (np.broadcast_to(c, g.shape) for c in g.centers())
    R = np.sqrt(X**2 + Y**2 + Z**2)
    phi_m = (R - 6.3).astype(np.float32)
    phi_h = (R - 14.2).astype(np.float32)
    omega = (phi_m > 0) & (phi_h < 0)
    lab = np.where(omega, np.where(Z + 0.3 * X < 0.4, 1, 2), 0).astype(np.int8)
    m = cut_mesh.extract(label_cuts(lab), g, object_sdf=phi_m, hull_sdf=phi_h, side=lab)
    assert np.any(m.vertex_class == cut_mesh.CLASS_OBJECT) and np.any(m.vertex_class == cut_mesh.CLASS_HULL)
    for mesh in (m, smooth(m, g, phi_m, phi_h, iterations=10)):
        on_m = mesh.vertex_class == cut_mesh.CLASS_OBJECT
        on_h = mesh.vertex_class == cut_mesh.CLASS_HULL
        r = np.linalg.norm(mesh.vertices, axis=1)
        assert np.abs(r[on_m] - 6.3).max() < 0.05
        assert np.abs(r[on_h] - 14.2).max() < 0.05
    # an annulus between the two spheres: boundary loops on M and dH only
    edges, count = edge_face_counts(m.faces)
    bv = np.unique(edges[count == 1])
    assert np.all(m.vertex_class[bv] > 0)


def test_bad_input():
    g = _grid(6)
    with pytest.raises(InputError, match="shape"):
        cut_mesh.extract((np.zeros((6, 6, 6), bool),) * 3, g)
    cz = np.zeros((6, 6, 5), bool)
    cz[0, 2, 2] = True
    with pytest.raises(InputError, match="border"):
        cut_mesh.extract((np.zeros((5, 6, 6), bool), np.zeros((6, 5, 6), bool), cz), g)
    m = cut_mesh.extract((np.zeros((5, 6, 6), bool), np.zeros((6, 5, 6), bool), np.zeros((6, 6, 5), bool)), g)
    assert len(m.faces) == 0
    with pytest.raises(InputError):
        smooth(m, g, damping=0)


def test_matches_vtk_surface_nets_on_a_two_label_partition():
    vtk = pytest.importorskip("vtk")
    from vtk.util import numpy_support

    g = Grid(1.0, (0.0, 0.0, 0.0), (40, 40, 40))
    X, Y, Z = (np.broadcast_to(c, g.shape) for c in g.centers())
    r = np.sqrt((X - 19.5) ** 2 + (Y - 19.5) ** 2 + (Z - 19.5) ** 2)
    lab = np.where(r < 12.7, 2, 1).astype(np.int8)
    lab[[0, -1]] = 0
    lab[:, [0, -1]] = 0
    lab[:, :, [0, -1]] = 0
    m = smooth(cut_mesh.extract(label_cuts(lab), g, side=lab), g, iterations=10)
    img = vtk.vtkImageData()
    img.SetDimensions(*g.shape)
    img.GetPointData().SetScalars(numpy_support.numpy_to_vtk(lab.ravel(order="F").astype(np.int16), deep=True))
    sn = vtk.vtkSurfaceNets3D()
    sn.SetInputData(img)
    sn.SetLabel(0, 2)
    sn.Update()  # VTK's own constrained smoothing, default settings
    tri = vtk.vtkTriangleFilter()
    tri.SetInputData(sn.GetOutput())
    tri.Update()
    mass = vtk.vtkMassProperties()
    mass.SetInputData(tri.GetOutput())
    mass.Update()
    assert abs(m.area() / mass.GetSurfaceArea() - 1) < 0.03
    assert abs(m.area() / (4 * np.pi * 12.7**2) - 1) < 0.03


def test_ply_keeps_the_face_tags(tmp_path):
    g = _grid()
    lab = np.zeros(g.shape, np.int8)
    lab[1:-1, 1:-1, 1:6] = 1
    lab[1:-1, 1:-1, 6:-1] = 2
    cuts = label_cuts(lab)
    tags = tuple(np.where(c, cut_mesh.TAG_MEMBRANE, 0).astype(np.int8) for c in cuts)
    tags[2][:6] = np.where(cuts[2][:6], cut_mesh.TAG_PARTING, 0)
    m = cut_mesh.extract(cuts, g, tags=tags)
    cut_mesh.write_ply(tmp_path / "c.ply", m)
    raw = (tmp_path / "c.ply").read_bytes()
    body = raw[raw.index(b"end_header\n") + len(b"end_header\n") :]
    nv = len(m.vertices)
    faces = np.frombuffer(body[nv * 13 :], dtype=[("n", "u1"), ("i", "<i4", 3), ("t", "u1")])
    assert np.array_equal(faces["i"], m.faces) and np.array_equal(faces["t"], m.tags)
    assert set(np.unique(m.tags)) == {cut_mesh.TAG_PARTING, cut_mesh.TAG_MEMBRANE}

    t = trimesh.load(tmp_path / "c.ply", process=False)
    assert len(t.faces) == len(m.faces) and np.allclose(t.vertices, m.vertices, atol=1e-5)
    part = m.part(cut_mesh.TAG_PARTING)
    assert np.all(part.tags == cut_mesh.TAG_PARTING) and 0 < len(part.faces) < len(m.faces)
