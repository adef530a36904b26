"""Reading, scaling, diagnosing and repairing meshes; every bad input gets a clear error."""

import numpy as np
import pytest
import trimesh

from vdbmold import params
from vdbmold.errors import InputError
from vdbmold.io import load, repair
from vdbmold.synthetic import shapes


def _save(tmp_path, mesh, name, **kw):
    p = tmp_path / name
    mesh.export(p, **kw)
    return p


@pytest.mark.parametrize(
    "name,kw",
    [("b.obj", {}), ("b.stl", {}), ("a.stl", {"file_type": "stl_ascii"}), ("b.ply", {}), ("b.off", {}), ("b.glb", {})],
)
def test_every_format_reads_as_the_same_closed_box(tmp_path, name, kw):
    box = trimesh.creation.box(extents=(40.0, 30.0, 20.0))
    m = load.load(_save(tmp_path, box, name, **kw))
    assert m.report.closed and m.report.genus == 0 and m.report.components == 1
    assert m.clean
    assert np.allclose(np.ptp(m.vertices, axis=0), (40, 30, 20), atol=1e-4)
    if name.endswith("stl"):
        assert m.repairs[0]["what"] == "welded vertices"


def test_units_and_size(tmp_path):
    p = _save(tmp_path, trimesh.creation.box(extents=(0.04, 0.03, 0.02)), "m.stl")
    with pytest.raises(
        InputError, match=r"0\.04 mm long \(read as millimetres\), less than 1 mm.*metres would make it 40"
    ):
        load.load(p)  # a file in metres, read as mm: refused before any grid, with the fix
    assert "less than 1 mm" in load.load(p, strict=False).refusal  # `vdbmold info` says so, and goes on
    assert np.isclose(np.ptp(load.load(p, units="m").vertices, axis=0).max(), 40.0)
    assert np.isclose(np.ptp(load.load(p, size=150).vertices, axis=0).max(), 150.0)
    big = _save(tmp_path, trimesh.creation.box(extents=(40000.0, 3.0, 2.0)), "um.stl")
    with pytest.raises(InputError, match=r"more than 5 m.*micrometres would make it 40 mm"):
        load.load(big)
    with pytest.raises(InputError, match=r"read in m\), more than 5 m"):
        load.load(_save(tmp_path, trimesh.creation.box(extents=(150.0, 3.0, 2.0)), "mm.stl"), units="m")
    with pytest.raises(InputError, match="not both"):
        load.scale_factor(1.0, 10.0, "mm")
    with pytest.raises(InputError, match="--units"):
        load.load(p, units="furlong")
    with pytest.raises(InputError, match="--size"):
        load.load(p, size=-3)


def test_genus_and_components_of_generated_shapes():
    r = load.diagnose(*shapes.linked_rings())
    assert (r.closed, r.components, r.genus) == (True, 2, 2)


@pytest.mark.parametrize(
    "content,match",
    [
        (b"", "empty"),
        (b"this is not a mesh at all\n", "triangles|could not be read|no triangle"),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "not triangles|no triangle"),
        (b"v 0 0 0\nv 1 0 nan\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n", "NaN"),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n", "flat"),
    ],
)
def test_bad_files_get_clear_errors(tmp_path, content, match):
    p = tmp_path / "bad.obj"
    p.write_bytes(content)
    with pytest.raises(InputError, match=match):
        load.load(p)


def test_missing_folder_and_unsupported(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load.load(tmp_path / "nope.stl")
    with pytest.raises(InputError, match="folder"):
        load.load(tmp_path)
    (tmp_path / "x.step").write_text("ISO-10303-21;")
    with pytest.raises(InputError, match="unsupported"):
        load.load(tmp_path / "x.step")


def test_small_holes_get_a_fan_and_openings_are_left_to_the_winding_number():
    s = trimesh.creation.icosphere(4, radius=30.0)
    c = s.triangles_center
    cap = c[:, 2] > 27.0  # a cap cut off: an opening ~ 28 mm across
    dropout = np.zeros(len(c), bool)  # a dropout of two triangles, a few mm across
    dropout[np.argsort(np.linalg.norm(c - (3.0, 29.0, 5.0), axis=1))[:2]] = True
    v, f, repairs, clean, _ = repair.repair_mesh(s.vertices, s.faces[~cap & ~dropout], params.defaults())
    assert not clean
    what = {r["what"]: r for r in repairs}
    assert what["filled small holes"]["count"] == 1
    assert what["left openings to the winding number"]["count"] == 1
    r = load.diagnose(v, f)
    assert not r.closed and r.boundary_loops == 1  # no fan across the large opening
    m = trimesh.Trimesh(v, f)
    assert m.is_winding_consistent


def test_a_scan_stored_facing_inward_is_turned_outward():
    s = trimesh.creation.icosphere(3, radius=30.0)
    dome = s.faces[s.triangles_center[:, 2] > -10.0][:, ::-1]  # an open dome facing inward
    v, f, repairs, _, _ = repair.repair_mesh(s.vertices, dome, params.defaults())
    assert {r["what"] for r in repairs} >= {"turned open parts outward"}
    tri = v[f]
    flux = np.einsum("ij,ij->", tri.mean(axis=1), np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    assert flux > 0


def test_debris_inverted_parts_and_duplicates():
    main = trimesh.creation.icosphere(2, radius=30.0)
    crumb = trimesh.creation.icosphere(1, radius=1.0)
    crumb.apply_translation((50, 0, 0))
    flipped = trimesh.creation.box(extents=(10, 10, 10))
    flipped.apply_translation((0, 60, 0))
    flipped.invert()
    parts = [main, crumb, flipped]
    v = np.concatenate([p.vertices for p in parts])
    offs = np.cumsum([0] + [len(p.vertices) for p in parts])
    f = np.concatenate([p.faces + o for p, o in zip(parts, offs)] + [main.faces[:3]])
    v2, f2, repairs, clean, _ = repair.repair_mesh(v, f, params.defaults())
    what = {r["what"]: r["count"] for r in repairs}
    assert what == {"removed duplicate faces": 3, "dropped debris": 1, "turned inside-out parts outward": 1}
    assert len(f2) == len(main.faces) + len(flipped.faces)
    assert trimesh.Trimesh(v2, f2).volume > 0
