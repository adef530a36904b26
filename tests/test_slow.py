"""Fine grids and the largest model (run with -m slow)."""

import numpy as np
import pytest

from conftest import MESHES
from vdbmold import pipeline

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("name,size", [("knot_tube.obj", 150), ("fertility_genus4.off", 150),
                                       ("torus_chain_3links.ply", 150)])
def test_membranes_release_at_one_and_a_half_millimetres(name, size, shared_meshes):
    without = pipeline.run(MESHES / name, {"voxel_size": 1.5, "membranes": False}, size=size)
    assert any(p["betti"][1] > 0 for p in without.pieces)
    d = pipeline.run(MESHES / name, {"voxel_size": 1.5}, size=size)
    assert all(p["betti"] == [1, 0, 0] for p in d.pieces), [p["betti"] for p in d.pieces]


def test_million_triangle_scan_solidifies(shared_meshes):
    d = pipeline.run(MESHES / "bunny_zipper_subdiv_1M.ply", {"resolution": 256}, size=150,
                     stages=["load", "grid", "solid"])
    assert d.mesh.report.triangles == 1111216
    assert [r["what"] for r in d.mesh.repairs] == ["filled holes"]
    assert abs(d.solid_report["volume_mm3"] / 675.5e3 - 1) < 0.01


@pytest.mark.parametrize("name,size", [("victorian_goblet.stl", 100), ("stanford_dragon_100k.ply", 200)])
def test_tunnels_the_loop_test_misses_are_cut_and_located(name, size, shared_meshes):
    d = pipeline.run(MESHES / name, {"voxel_size": 1.5}, size=size)
    assert all(p["betti"] == [1, 0, 0] for p in d.pieces), [p["betti"] for p in d.pieces]
    steps = d.release_report["steps"]
    assert steps[0]["tunnels"] > 0  # the loop test alone leaves tunnels on these two
    last = steps[-1]
    assert last["step"] == "tunnels cut at their thinnest section" and last["tunnels"] == 0
    lo = np.asarray(d.grid.origin)
    hi = lo + d.grid.voxel_size * (np.asarray(d.grid.shape) - 1)
    for c in last["cuts"]:
        assert c["edges"] > 0 and np.all(np.asarray(c["at_mm"]) >= lo) and np.all(np.asarray(c["at_mm"]) <= hi)


def test_compare_meets_the_expected_agreement_on_fertility(shared_meshes):
    from vdbmold import compare

    design, res, doc = compare.run(MESHES / "fertility_genus4.off", {"voxel_size": 3.0}, size=150, samples=50000)
    a = doc["agreement"]
    assert a["sides"]["fraction"] >= 0.9
    assert a["parting_surfaces_away_from_seam"]["chamfer_mm"] < 2 * 3.0
    assert a["tet_over_voxel_time"] > 5  # the voxel stages are faster by a large factor
    assert a["releases"]["voxel"]
