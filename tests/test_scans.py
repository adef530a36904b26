"""Real scans as they come: overlapping range scans and a scan missing its base
become one solid, what was invented is measured, a one-sided scan is refused, and the
analysis runs on the solid's surface. The scans are made by vdbmold's own scanner."""

import numpy as np
import pytest
import trimesh

from vdbmold import params, pipeline
from vdbmold.analysis import parting, solid
from vdbmold.cli import main
from vdbmold.errors import InputError
from vdbmold.grid import grid_for_bounds
from vdbmold.io import load, repair
from vdbmold.synthetic import scan_sim, shapes


def _save(path, v, f):
    trimesh.Trimesh(v, f, process=False).export(path)
    return path


@pytest.fixture(scope="module")
def critter(tmp_path_factory):
    """The closed model, eight overlapping scans of it, and one scan of one side."""
    d = tmp_path_factory.mktemp("critter")
    v, f = shapes.critter(h=1.0)
    sv, sf, patch = scan_sim.range_scans(v, f, scans=8, triangles=8000, seed=1)
    ov, of, _ = scan_sim.range_scans(v, f, scans=1, triangles=8000, stray=0, seed=2)
    return {
        "closed": _save(d / "closed.stl", v, f),
        "scans": _save(d / "scans.ply", sv, sf),
        "one_side": _save(d / "one_side.ply", ov, of),
        "volume": trimesh.Trimesh(v, f).volume,
        "patch": patch,
        "vf": (v, f),
        "dir": d,
    }


@pytest.fixture(scope="module")
def designs(critter):
    p = {"voxel_size": 2.0, "directions": 128, "parts": False}
    return pipeline.run(critter["closed"], p), pipeline.run(critter["scans"], p)


def test_overlapping_scans_become_the_closed_models_solid(critter, designs):
    closed, scans = designs
    m = scans.mesh
    assert not m.closed and m.report.boundary_loops > 8
    assert any(r["what"] == "left openings to the winding number" for r in m.repairs)
    assert abs(scans.solid_report["volume_mm3"] / critter["volume"] - 1) < 0.03
    assert abs(closed.solid_report["volume_mm3"] / critter["volume"] - 1) < 0.03
    assert scans.solid_report["layers"].get("2", 0) > 0  # the scans overlap
    # the base was never seen: a few percent invented, nothing on the closed model
    assert 0.01 < scans.solid_report["invented_share"] < 0.1
    assert closed.solid_report["invented_share"] == 0.0
    sv, sf = scans.object_surface
    assert load.diagnose(sv, sf).closed


def test_the_analysis_sees_the_solid_not_the_stacked_scans(designs):
    closed, scans = designs
    # parting: the hidden area of the scans' solid is the closed model's, within a few points;
    # on the scans' own triangles, stacked and inner ones hide each other
    assert abs(scans.parting.hidden_fraction - closed.parting.hidden_fraction) < 0.03
    raw = parting.parting_directions(scans.mesh.vertices, scans.mesh.faces, k=128)
    assert raw.hidden_fraction > 0.1 > scans.parting.hidden_fraction
    # the samples lie on the solid's surface, not on stacked or stray inner triangles
    pts = scans.parting.samples[0]
    g = scans.grid
    ijk = np.clip(np.rint(g.world_to_index(pts)).astype(int), 0, np.array(g.shape) - 1)
    assert np.abs(scans.object_sdf[tuple(ijk.T)]).max() < 1.5 * g.voxel_size
    assert all(p["betti"] == [1, 0, 0] for p in scans.pieces), [p["betti"] for p in scans.pieces]
    assert all(p["betti"] == [1, 0, 0] for p in closed.pieces)


def test_a_scan_of_one_side_is_refused_and_the_flag_overrides(critter):
    with pytest.raises(InputError, match=r"scan of one side.*--max-invented"):
        pipeline.run(critter["one_side"], {"voxel_size": 2.0}, stages=["load", "grid", "solid"])
    d = pipeline.run(critter["one_side"], {"voxel_size": 2.0, "max_invented": 0.8}, stages=["load", "grid", "solid"])
    assert 0.3 < d.solid_report["invented_share"] < 0.6 and any("invented" in n for n in d.notes)


def test_info_never_refuses_a_readable_mesh(critter, capsys, tmp_path):
    assert main(["info", str(critter["one_side"]), "--voxel-size", "2"]) == 0
    out = capsys.readouterr().out
    assert "invented" in out and "would refuse" in out and "scan of one side" in out
    assert main(["info", str(critter["scans"]), "--voxel-size", "2"]) == 0
    out = capsys.readouterr().out
    assert "left openings to the winding number" in out and "would go ahead" in out
    sheet = tmp_path / "sheet.obj"
    sheet.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n")
    assert main(["info", str(sheet)]) == 0
    assert "would refuse" in capsys.readouterr().out


def test_scans_stored_facing_inward_are_turned(critter):
    sv, sf, patch = scan_sim.range_scans(*critter["vf"], scans=8, triangles=8000, seed=1)
    sf = sf.copy()
    turn = np.isin(patch, [1, 4, 6])
    sf[turn] = sf[turn][:, ::-1]
    v, f, repairs, _, _ = repair.repair_mesh(sv, sf, params.defaults())
    what = {r["what"]: r["count"] for r in repairs}
    assert what.get("turned open parts outward", 0) >= 3
    g = grid_for_bounds(np.array([sv.min(0), sv.max(0)]), 10.0, voxel_size=2.0)
    s = solid.make_solid(v, f, g, clean=False, closed=False)
    assert abs(s.report["volume_mm3"] / critter["volume"] - 1) < 0.03


def test_a_vessel_missing_its_base_is_capped():
    v, f = shapes.vessel(wall=6.0, base=8.0, h=1.0)
    bv, bf = scan_sim.remove_base(v, f)
    m_v, m_f, repairs, _, _ = repair.repair_mesh(bv, bf, params.defaults())
    assert load.diagnose(bv, bf).boundary_loops > 20  # a ragged rim
    g = grid_for_bounds(np.array([v.min(0), v.max(0)]), 10.0, voxel_size=1.5)
    s = solid.make_solid(m_v, m_f, g, clean=False, closed=False)
    assert abs(s.report["volume_mm3"] / trimesh.Trimesh(v, f).volume - 1) < 0.03
    assert abs(s.report["flat_caps"]["area_mm2"] / (np.pi * 23.0**2) - 1) < 0.1  # the base, 23 mm in radius
    assert load.diagnose(*s.surface).closed
    # the base is what was invented: its share of the surface, no more
    base = np.pi * 23.0**2 / trimesh.Trimesh(v, f).area
    assert 0.5 * base < s.report["invented_share"] < 1.5 * base


@pytest.mark.parametrize("mesh", ["box", "critter"])
def test_nothing_is_invented_on_a_closed_mesh(mesh, box_mesh):
    v, f = box_mesh if mesh == "box" else shapes.critter(h=2.0)
    g = grid_for_bounds(np.array([v.min(0), v.max(0)]), 10.0, voxel_size=2.0)
    s = solid.make_solid(v, f, g, clean=True, closed=True)
    assert s.report["invented_share"] == 0.0 and not s.invented.any()
