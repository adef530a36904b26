"""Fine grids and the largest model (run with -m slow)."""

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
