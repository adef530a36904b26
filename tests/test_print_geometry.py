"""The printed parts' meshes as a reader of their STL sees them: stored normals that agree with
the float32 vertices, and no sliver triangles (parts/slivers.py, io/stl.py)."""

from __future__ import annotations

import naive
import numpy as np

from vdbmold.io.stl import RECORD, stl_bytes
from vdbmold.parts.meshes import TriMesh, _manifold3d, counts, from_manifold, slicer_mesh, split_pinches, unpinch, weld
from vdbmold.parts.slivers import SLIVER_QUALITY, collapse_slivers, quality


def _float32_normals(rec: np.ndarray) -> np.ndarray:
    """Each facet's unit normal recomputed from its stored vertices in float32 arithmetic, as
    admesh does (zero where the cross product vanishes)."""
    v = rec["v"]
    c = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]).astype(np.float32)
    ln = np.sqrt((c.astype(np.float64) ** 2).sum(axis=1))
    return np.where(ln[:, None] > 1e-12, c / np.maximum(ln, 1e-300)[:, None], 0.0)


def _records(mesh: TriMesh) -> np.ndarray:
    data = stl_bytes(mesh.vertices, mesh.faces, "test")
    return np.frombuffer(data, dtype=RECORD, offset=84)


def _a_part_with_slivers():
    """A cube less a sphere, less a box whose faces lie micrometres off the cube's: the
    booleans leave needles and micrometre triangles, as the parts' do."""
    mf = _manifold3d()
    m = mf.Manifold.cube([40.0, 30.0, 20.0]).translate([100.0, -80.0, 30.0])
    m = m - mf.Manifold.sphere(12.0, 64).translate([120.0, -65.0, 40.0])
    m = m - mf.Manifold.cube([10.0, 10.0, 30.0]).translate([100.0 - 10.0 + 3e-4, -80.0 + 7.0, 25.0])
    return m - mf.Manifold.cube([5.0, 40.0, 3.0]).rotate([0.0, 0.0, 0.01]).translate([110.0, -90.0, 30.0 - 3.0 + 2e-4])


def test_stored_normals_are_those_of_the_float32_vertices():
    mesh = slicer_mesh(_a_part_with_slivers())
    rec = _records(mesh)
    assert len(rec) == len(mesh.faces) > 100
    assert np.abs(_float32_normals(rec) - rec["n"]).max() < 1e-3


def test_a_written_part_has_no_slivers_and_keeps_its_topology():
    m = _a_part_with_slivers()
    raw = split_pinches(weld(unpinch(from_manifold(m))))
    assert quality(raw.vertices, raw.faces).min() < 1e-5  # the booleans leave slivers
    mesh = slicer_mesh(m)
    q = quality(mesh.vertices, mesh.faces)
    assert q.min() > 0.5 * SLIVER_QUALITY  # (a few just below it where no flip nor collapse helps)
    assert np.count_nonzero(q < SLIVER_QUALITY) <= 2  # of 28 before
    c = counts(mesh, welded=True)
    assert c.closed and c.manifold and c.oriented and c.bodies == 1
    assert c.euler == 2 - 2 * m.genus()
    assert abs(c.volume - m.volume()) < 1e-3 * m.volume()


def test_collapsing_a_needle_removes_its_short_edge_only():
    # an octahedron with one vertex split into two a micrometre apart along an edge: a needle pair
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64) * 10
    f = np.array(
        [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]], dtype=np.int64
    )
    # split edge 0-4 at a point a micrometre from vertex 0: faces (0, 2, 4) and (3, 0, 4) each in two
    p = v[0] + 1e-3 * (v[4] - v[0]) / np.linalg.norm(v[4] - v[0])
    v = np.vstack([v, p])
    f = np.vstack([f[[1, 2, 4, 5, 6, 7]], [[0, 2, 6], [6, 2, 4], [3, 0, 6], [3, 6, 4]]])
    assert counts(TriMesh(v, f), welded=True).closed
    assert np.count_nonzero(quality(v, f) < SLIVER_QUALITY) == 2
    v2, f2, made, left = collapse_slivers(v, f)
    assert made == 1 and left == 0
    assert len(f2) == 8 and len(v2) == 6
    c = counts(TriMesh(v2, f2), welded=True)
    assert c.closed and c.manifold and c.oriented and c.euler == 2
    assert abs(c.volume - counts(TriMesh(v, f), welded=True).volume) < 1e-2


def test_the_sliver_kernels_give_the_plain_loops_result():
    raw = split_pinches(weld(unpinch(from_manifold(_a_part_with_slivers()))))
    assert np.count_nonzero(quality(raw.vertices, raw.faces) < SLIVER_QUALITY) > 10
    v, f, made, left = collapse_slivers(raw.vertices, raw.faces)
    v0, f0, made0, left0 = naive.collapse_slivers(raw.vertices, raw.faces)
    assert made == made0 > 0 and left == left0
    assert np.array_equal(f, f0) and np.array_equal(v, v0)
