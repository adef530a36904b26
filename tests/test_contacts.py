"""The angle between the cuts and the object along their contact line (analysis/contacts.py), on
a sphere cut by planes whose angle with it is known: a plane at distance d from the centre of a
sphere of radius R meets it at arccos(d / R)."""

import numpy as np
import pytest

from vdbmold.analysis import contacts
from vdbmold.analysis.cut_mesh import CLASS_FREE, CLASS_OBJECT, TAG_MEMBRANE, TAG_PARTING, CutMesh
from vdbmold.grid import Grid

R = 20.0
H = 0.5


def _sphere():
    n = int(2 * 32 / H) + 1
    grid = Grid(H, (-32.0, -32.0, -32.0), (n, n, n))
    x, y, z = np.meshgrid(*(grid.axis(a) for a in range(3)), indexing="ij")
    return grid, np.sqrt(x * x + y * y + z * z) - R


def _annulus(d, tilt_deg, tag=TAG_PARTING, rings=6, seg=180, width=8.0):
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
    want = np.degrees(np.arccos(d / R))
    idx, ang, at = contacts.face_angles(_annulus(d, tilt), sdf, grid)
    assert len(idx) == 2 * 180  # the faces of the first ring, each with a vertex on the sphere
    assert np.all(np.abs(ang - want) < 1.0), (ang.min(), ang.max(), want)
    assert np.allclose(np.linalg.norm(at, axis=1), R, atol=0.01)  # on the sphere (a chord's midpoint)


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
    # both: the membrane's contact ring is shorter (radius 13.2 against 20), so its share of the
    # contact faces' area is 13.2 / (13.2 + 20)
    share = np.sqrt(R * R - 15.0**2) / (np.sqrt(R * R - 15.0**2) + R)
    assert r["all"]["share_below_acute"] == pytest.approx(share, abs=0.01)
    w = r["worst"]
    assert len(w) == contacts.WORST_COUNT and w[0]["cut"] == "membrane"
    assert w[0]["angle_deg"] == pytest.approx(41.41, abs=1)
    assert abs(w[0]["at"][2] - 15.0) < 0.01  # on the membrane's contact circle, z = 15 mm
    pts = np.array([x["at"] for x in w])
    gaps = np.linalg.norm(pts[:, None] - pts[None], axis=2)[np.triu_indices(len(pts), 1)]
    assert gaps.min() >= contacts.WORST_SPACING_MM


def test_no_contact_no_numbers():
    grid, sdf = _sphere()
    m = _annulus(0.0, 0.0)
    m.vertex_class[:] = CLASS_FREE
    r = contacts.contact_angles(m, sdf, grid)
    assert r["all"] == {"faces": 0} and r["worst"] == []
