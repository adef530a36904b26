"""Fine grids and the largest model (run with -m slow)."""

import numpy as np
import pytest
from conftest import MESHES

from vdbmold import pipeline

pytestmark = pytest.mark.slow


# the chain's links are 4.32 mm apart at 150 mm: three voxels of 1.5 mm would close the gap (refused,
# analysis/gaps.py), 1.4 mm resolves it
@pytest.mark.parametrize(
    "name,size,h",
    [("knot_tube.obj", 150, 1.5), ("fertility_genus4.off", 150, 1.5), ("torus_chain_3links.ply", 150, 1.4)],
)
def test_membranes_release_at_one_and_a_half_millimetres(name, size, h, shared_meshes):
    without = pipeline.run(MESHES / name, {"voxel_size": h, "membranes": False, "parts": False}, size=size)
    assert any(p["betti"][1] > 0 for p in without.pieces)
    d = pipeline.run(MESHES / name, {"voxel_size": h, "parts": False}, size=size)
    assert all(p["betti"] == [1, 0, 0] for p in d.pieces), [p["betti"] for p in d.pieces]


def test_million_triangle_scan_solidifies(shared_meshes):
    d = pipeline.run(
        MESHES / "bunny_zipper_subdiv_1M.ply", {"resolution": 256}, size=150, stages=["load", "grid", "solid"]
    )
    assert d.mesh.report.triangles == 1111216
    assert [r["what"] for r in d.mesh.repairs] == ["left openings to the winding number"]
    assert abs(d.solid_report["volume_mm3"] / 675.5e3 - 1) < 0.01


@pytest.mark.parametrize("name,size", [("victorian_goblet.stl", 100), ("stanford_dragon_100k.ply", 200)])
def test_tunnels_the_loop_test_misses_are_cut_and_located(name, size, shared_meshes):
    d = pipeline.run(MESHES / name, {"voxel_size": 1.5, "parts": False}, size=size)
    assert all(p["betti"] == [1, 0, 0] for p in d.pieces), [p["betti"] for p in d.pieces]
    steps = d.release_report["steps"]
    # the loop test alone leaves tunnels on the dragon; on the goblet it depends on which of its
    # nearly tied parting pairs is chosen (on the solid's surface since issue 12: none left)
    if name == "stanford_dragon_100k.ply":
        assert steps[0]["tunnels"] > 0
    if steps[0]["tunnels"] == 0:
        return
    last = steps[-1]
    assert last["step"] == "tunnels cut at their thinnest section" and last["tunnels"] == 0
    lo = np.asarray(d.grid.origin)
    hi = lo + d.grid.voxel_size * (np.asarray(d.grid.shape) - 1)
    for c in last["cuts"]:
        assert c["edges"] > 0 and np.all(np.asarray(c["at_mm"]) >= lo) and np.all(np.asarray(c["at_mm"]) <= hi)


def test_compare_meets_the_expected_agreement_on_fertility(shared_meshes):
    from vdbmold.reference import compare

    design, res, doc = compare.run(MESHES / "fertility_genus4.off", {"voxel_size": 3.0}, size=150, samples=50000)
    a = doc["agreement"]
    assert a["sides"]["fraction"] >= 0.9
    assert a["parting_surfaces_away_from_seam"]["chamfer_mm"] < 2 * 3.0
    assert a["tet_over_voxel_time"] > 5  # the voxel stages are faster by a large factor
    assert a["releases"]["voxel"]


def test_ten_overlapping_scans_of_the_bunny_design_like_the_closed_bunny(shared_meshes, tmp_path):
    import trimesh

    from vdbmold.io import load
    from vdbmold.synthetic import scan_sim

    v, f = load.read_mesh(MESHES / "stanford_bunny_closed_hr.obj")
    v, f, _ = load._weld(v, f)
    v = v * 150 / np.ptp(v, axis=0).max()
    v = np.column_stack([v[:, 0], -v[:, 2], v[:, 1]])  # the bunny's up (y) is z: it sits on the table
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "closed.ply")
    sv, sf, _ = scan_sim.range_scans(v, f, scans=10, triangles=30000, seed=0)
    trimesh.Trimesh(sv, sf, process=False).export(tmp_path / "scans.ply")
    p = {"voxel_size": 1.5, "parts": False}
    closed = pipeline.run(tmp_path / "closed.ply", p)
    scans = pipeline.run(tmp_path / "scans.ply", p)
    assert abs(scans.solid_report["volume_mm3"] / trimesh.Trimesh(v, f).volume - 1) < 0.03
    assert abs(scans.parting.hidden_fraction - closed.parting.hidden_fraction) < 0.03
    assert 0.03 < scans.solid_report["invented_share"] < 0.2  # the base
    assert all(p["betti"] == [1, 0, 0] for p in scans.pieces), [p["betti"] for p in scans.pieces]
