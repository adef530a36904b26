"""OpenVDB works in this environment: both calls that crash next to numpy 2 are exercised."""

import uuid

import numpy as np
import trimesh

from vdbmold.grid import Grid
from vdbmold.io import vdb


def test_openvdb_imports_with_numpy_1():
    mod = vdb.openvdb()
    assert tuple(mod.LIBRARY_VERSION) >= (10, 0, 0)
    assert int(np.__version__.split(".")[0]) < 2 or tuple(mod.LIBRARY_VERSION) >= (12, 0, 0)


def test_level_set_round_trip_copy_to_array_and_convert_to_polygons():
    m = trimesh.creation.icosphere(4, radius=10.0)
    g = Grid(0.5, (-14.0, -14.0, -14.0), (57, 57, 57))
    band = vdb.mesh_to_level_set(m.vertices, m.faces, g, 3.0)  # copyToArray
    X, Y, Z = g.centers()
    exact = np.sqrt(X**2 + Y**2 + Z**2) - 10.0
    near = np.abs(exact) < 0.5
    assert np.abs(band - exact)[near].max() < 0.02
    assert band.max() <= 1.5 + 1e-6  # background: 3 voxels of 0.5 mm
    verts, faces = vdb.level_set_to_mesh(band, g)  # convertToPolygons
    r = np.linalg.norm(verts, axis=1)
    assert len(faces) > 1000
    assert np.abs(r - 10.0).max() < 0.05
    out = trimesh.Trimesh(verts, faces)
    assert out.is_watertight and out.volume > 0  # outward-oriented
    assert abs(out.volume / (4 / 3 * np.pi * 1000) - 1) < 0.02


def test_vdb_file_round_trip(tmp_path):
    g = Grid(0.75, (1.0, -2.0, 3.5), (7, 9, 11))
    a = np.random.default_rng(0).normal(size=g.shape).astype(np.float32)
    vdb.write_grids(tmp_path / "a.vdb", [("phi", a, "level_set", g)])
    b, g2 = vdb.read_grid(tmp_path / "a.vdb", "phi")
    assert g2.voxel_size == g.voxel_size
    assert np.allclose(g2.origin, g.origin)
    assert np.array_equal(a, b[: g.shape[0], : g.shape[1], : g.shape[2]])


def test_vdb_files_of_the_same_grids_are_the_same_bytes(tmp_path):
    """OpenVDB stamps every file with a random UUID; vdbmold replaces it with one derived from
    the content, so the same grids give the same file, and other grids another UUID."""

    g = Grid(0.75, (1.0, -2.0, 3.5), (7, 9, 11))
    a = np.random.default_rng(1).normal(size=g.shape).astype(np.float32)
    for name in ("a.vdb", "b.vdb"):
        vdb.write_grids(tmp_path / name, [("phi", a, "level_set", g), ("f", a, "float", g)])
    data = (tmp_path / "a.vdb").read_bytes()
    assert data == (tmp_path / "b.vdb").read_bytes()
    stamp = data[21:57].decode()
    assert str(uuid.UUID(stamp)) == stamp  # still a UUID where OpenVDB reads one
    b, _ = vdb.read_grid(tmp_path / "a.vdb", "f")
    assert np.array_equal(a, b[: g.shape[0], : g.shape[1], : g.shape[2]])
    a[3, 4, 5] += 1.0
    vdb.write_grids(tmp_path / "c.vdb", [("phi", a, "level_set", g), ("f", a, "float", g)])
    assert (tmp_path / "c.vdb").read_bytes()[21:57].decode() != stamp
