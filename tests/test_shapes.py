from pathlib import Path

import numpy as np
import trimesh

from vdbmold.io import load
from vdbmold.synthetic import shapes

ROOT = Path(__file__).resolve().parents[1]


def _read_binary_stl(path):
    """(header bytes, normals (m, 3) float32, triangles (m, 3, 3) float32) of a binary STL."""
    data = Path(path).read_bytes()
    n = int(np.frombuffer(data, "<u4", 1, 80)[0])
    rec = np.frombuffer(data, [("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")], n, 84)
    assert len(data) == 84 + 50 * n
    return data[:80], rec["n"], rec["v"]


def test_shipped_default_model_is_what_the_generator_makes(tmp_path):
    """The shipped data/trefoil_tube.stl is the generator's output, as geometry: the same
    triangles in the same order, within 1e-4 mm. Not as bytes: the generator's floating point
    (BLAS dot products in the tube's frames) differs between processors in the last bits, e.g.
    a coordinate that is 0 on one machine is 3e-15 mm on another."""
    v, f = shapes.torus_knot_tube(2, 3, size=150.0)
    shapes.write_stl(tmp_path / "k.stl", v, f)
    head, normals, tri = _read_binary_stl(ROOT / "data" / "trefoil_tube.stl")
    head2, normals2, tri2 = _read_binary_stl(tmp_path / "k.stl")
    assert head == head2 and tri.shape == tri2.shape == (len(f), 3, 3)
    assert np.abs(tri.astype(float) - v[f]).max() < 1e-4  # mm, the shipped file against the generator
    assert np.abs(tri - tri2).max() < 1e-4
    assert np.abs(normals - normals2).max() < 1e-5
    # the same connectivity: welding the shipped triangles gives the generator's vertices and faces
    welded = trimesh.Trimesh(tri.reshape(-1, 3).astype(float), np.arange(3 * len(tri)).reshape(-1, 3))
    welded.merge_vertices()
    assert len(welded.vertices) == len(v) and len(welded.faces) == len(f)
    ref = trimesh.Trimesh(v, f, process=False)
    assert abs(welded.volume / ref.volume - 1) < 1e-6 and abs(welded.area / ref.area - 1) < 1e-6


def test_default_model_is_a_closed_knotted_tube():
    v, f = shapes.torus_knot_tube(2, 3, size=150.0)
    r = load.diagnose(v, f)
    assert r.closed and r.genus == 1 and r.components == 1 and r.winding_consistent
    assert np.isclose(max(r.extents), 150.0)
    assert trimesh.Trimesh(v, f).volume > 0
