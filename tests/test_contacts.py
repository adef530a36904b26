"""The angle between the cuts and the object along their contact line (analysis/contacts.py), on
a sphere cut by planes whose angle with it is known: a plane at distance d from the centre of a
sphere of radius R meets it at arccos(d / R)."""

import numpy as np
import pytest

from vdbmold.analysis import contacts, cut_mesh, smoothing
from vdbmold.analysis.cut_mesh import CLASS_FREE, CLASS_OBJECT, TAG_MEMBRANE, TAG_PARTING, CutMesh
from vdbmold.grid import Grid

R = 20.0
H = 0.5


def _sphere():
    n = int(2 * 32 / H) + 1
    grid = Grid(H, (-32.0, -32.0, -32.0), (n, n, n))
    x, y, z = np.meshgrid(*(grid.axis(a) for a in range(3)), indexing="ij")
    return grid, np.sqrt(x * x + y * y + z * z) - R


def _annulus(d, tilt_deg, tag=TAG_PARTING, rings=41, seg=180, width=8.0):
    """The part outside the sphere of the plane at distance d from its centre, normal tilted by
    tilt_deg from +z towards +x, as a triangulated annulus; the inner ring on the sphere."""
    t = np.radians(tilt_deg)
    n = np.array([np.sin(t), 0.0, np.cos(t)])
    u = np.array([np.cos(t), 0.0, -np.sin(t)])
    v = np.cross(n, u)
    rho = np.sqrt(R * R - d * d)
    phi = np.linspace(0, 2 * np.pi, seg, endpoint=False)
    verts, cls = [], []
    for i in range(rings):
        r = rho + width * i / (rings - 1)
        verts.append(d * n + r * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v))
        cls.append(np.full(seg, CLASS_OBJECT if i == 0 else CLASS_FREE, np.int8))
    faces = []
    for i in range(rings - 1):
        for j in range(seg):
            a, b = i * seg + j, i * seg + (j + 1) % seg
            faces += [[a, b, b + seg], [a, b + seg, a + seg]]
    f = np.array(faces, np.int64)
    return CutMesh(
        np.concatenate(verts), f, np.full(len(f), tag, np.int8), np.concatenate(cls), np.zeros((rings * seg, 3), int)
    )


@pytest.mark.parametrize("d, tilt", [(0.0, 0.0), (10.0, 0.0), (15.0, 30.0), (6.0, 55.0)])
def test_a_plane_through_a_sphere_meets_it_at_the_angle_of_the_geometry(d, tilt):
    grid, sdf = _sphere()
    mesh = _annulus(d, tilt)
    idx, ang, at = contacts.face_angles(mesh, sdf, grid)
    c = mesh.vertices[mesh.faces[idx]].mean(axis=1)
    r = np.linalg.norm(c, axis=1)
    # the first ring (a vertex on the sphere) and every face whose centroid is within a voxel
    assert set(range(2 * 180)) <= set(idx.tolist()) and np.all(r <= R + H + 1e-9)
    far = np.linalg.norm(mesh.vertices[mesh.faces].mean(axis=1), axis=1)
    assert np.sum(far <= R + H) == len(idx)
    # the plane meets the sphere's normal through a point at radius r at arccos(d / r): at the
    # contact line arccos(d / R)
    assert np.all(np.abs(ang - np.degrees(np.arccos(d / r))) < 0.5)
    want = np.degrees(np.arccos(d / R))
    assert np.all(np.abs(ang - want) < 2.0) and abs(np.median(ang) - want) < 1.0, (ang.min(), ang.max())
    assert np.allclose(np.linalg.norm(at, axis=1), R, atol=0.02)  # where: on the sphere


def test_the_distribution_the_share_below_60_and_the_worst_place():
    grid, sdf = _sphere()
    a = _annulus(0.0, 0.0, TAG_PARTING)  # square: 90 deg
    b = _annulus(15.0, 0.0, TAG_MEMBRANE)  # arccos(0.75) = 41.4 deg
    m = CutMesh(
        np.concatenate([a.vertices, b.vertices]),
        np.concatenate([a.faces, b.faces + len(a.vertices)]),
        np.concatenate([a.tags, b.tags]),
        np.concatenate([a.vertex_class, b.vertex_class]),
        np.concatenate([a.cells, b.cells]),
    )
    r = contacts.contact_angles(m, sdf, grid)
    assert r["parting"]["median_deg"] == pytest.approx(90, abs=1)
    assert r["parting"]["share_below_acute"] == 0
    assert r["membrane"]["median_deg"] == pytest.approx(41.41, abs=1)
    assert r["membrane"]["share_below_acute"] == 1
    assert r["all"]["share_along_object"] == 0  # no face has its three corners on the sphere
    # both: the faces within a voxel of the sphere cover pi ((R + H)^2 - d^2) - pi (R^2 - d^2) =
    # pi (2 R H + H^2) of any plane, whatever d: half the contact is the membrane's (the rings of
    # the annuli, 0.2 mm apart, quantise that band)
    assert r["all"]["share_below_acute"] == pytest.approx(0.5, abs=0.04)
    w = r["worst"]
    assert len(w) == contacts.WORST_COUNT and w[0]["cut"] == "membrane"
    assert w[0]["angle_deg"] == pytest.approx(41.41, abs=1)
    assert abs(w[0]["at"][2] - 15.0) < 0.1  # on the membrane's contact circle, z = 15 mm
    pts = np.array([x["at"] for x in w])
    gaps = np.linalg.norm(pts[:, None] - pts[None], axis=2)[np.triu_indices(len(pts), 1)]
    assert gaps.min() >= contacts.WORST_SPACING_MM


def test_no_contact_no_numbers():
    grid, sdf = _sphere()
    m = _annulus(0.0, 0.0)
    m.vertex_class[:] = CLASS_FREE
    m.vertices[:] *= (R + 2 * H) / R  # the annulus 2 voxels off the sphere
    r = contacts.contact_angles(m, sdf, grid)
    assert r["all"] == {"faces": 0} and r["worst"] == []


@pytest.mark.parametrize("k, want, measured", [(64, 89.3, 89.4), (84, 59.2, 66.5), (94, 40.3, 53.0)])
def test_on_the_cut_mesh_of_a_plane_the_last_voxel_bends_towards_square(k, want, measured):
    """C of the z-edges cut between voxel layers k and k + 1 outside a sphere (as stage 7 makes it,
    smoothed as stage 8 does): the projection of its last vertices onto M bends it towards the
    object's normal, so it measures more square than the plane (docs/method.md, section 8)."""
    grid, sdf = _sphere()
    hull = sdf - 8.0
    cz = np.zeros(tuple(s - (a == 2) for a, s in enumerate(grid.shape)), bool)
    cz[:, :, k] = (sdf[:, :, k] > 0) & (sdf[:, :, k + 1] > 0) & (hull[:, :, k] < 0) & (hull[:, :, k + 1] < 0)
    n = grid.shape
    cuts = (np.zeros((n[0] - 1, n[1], n[2]), bool), np.zeros((n[0], n[1] - 1, n[2]), bool), cz)
    c = smoothing.smooth(cut_mesh.extract(cuts, grid, object_sdf=sdf, hull_sdf=hull), grid, sdf, hull, iterations=10)
    d = grid.axis(2)[k] + H / 2
    assert np.degrees(np.arccos(d / R)) == pytest.approx(want, abs=0.05)
    r = contacts.contact_angles(c, sdf, grid)["parting"]
    assert r["median_deg"] == pytest.approx(measured, abs=0.5)
    assert want - 0.5 <= r["p5_deg"] <= r["median_deg"] <= want + 14


def test_a_face_lying_on_the_object_counts_as_along_it_at_0_deg():
    grid, sdf = _sphere()
    a = _annulus(0.0, 0.0)
    q = np.sqrt(R * R - 1.0)
    tri = np.array([[0.0, 0.0, R], [1.0, 0.0, q], [0.0, 1.0, q]])  # on the sphere, at its pole
    m = CutMesh(
        np.concatenate([a.vertices, tri]),
        np.concatenate([a.faces, [[len(a.vertices), len(a.vertices) + 1, len(a.vertices) + 2]]]),
        np.concatenate([a.tags, [TAG_PARTING]]).astype(np.int8),
        np.concatenate([a.vertex_class, np.full(3, CLASS_OBJECT, np.int8)]),
        np.zeros((len(a.vertices) + 3, 3), int),
    )
    idx, ang, _ = contacts.face_angles(m, sdf, grid)
    assert idx[-1] == len(m.faces) - 1 and ang[-1] < 3.0
    r = contacts.contact_angles(m, sdf, grid)
    sel_area = (
        np.linalg.norm(
            np.cross(*(m.vertices[m.faces[idx]][:, 1:] - m.vertices[m.faces[idx]][:, :1]).transpose(1, 0, 2)), axis=1
        )
        / 2
    )
    assert r["all"]["share_along_object"] == pytest.approx(0.5 / sel_area.sum(), abs=1e-4)
    assert r["worst"][0]["angle_deg"] < 3.0 and r["worst"][0]["at"][2] == pytest.approx(R, abs=0.1)
