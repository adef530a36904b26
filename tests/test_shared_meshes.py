"""Every shared test mesh either solidifies (with its repairs listed) or fails with a clear error."""

import numpy as np
import pytest
import trimesh
from conftest import MESHES, catalog

from vdbmold import pipeline
from vdbmold.errors import InputError

REFUSED = {"bunny_rangescan_bun000.ply": "scan of one side"}
ENTRIES = catalog()
STAGE_1 = ("load", "grid", "solid")


@pytest.mark.parametrize("entry", ENTRIES, ids=[e["file"] for e in ENTRIES])
def test_shared_mesh_solidifies_or_is_refused_clearly(entry, shared_meshes):
    path = MESHES / entry["file"]
    size = entry["suggested_size_mm"]
    if entry["file"] in REFUSED:
        with pytest.raises(InputError, match=REFUSED[entry["file"]]):
            pipeline.run(path, {"resolution": 48}, size=size, stages=STAGE_1)
        return
    d = pipeline.run(path, {"resolution": 48}, size=size, stages=STAGE_1)
    m = d.mesh
    assert np.isclose(np.ptp(m.vertices, axis=0).max(), size, rtol=1e-6)
    if entry["watertight"]:
        assert m.clean, m.repairs  # a closed, consistent mesh needs no repair but welding
    if not entry["watertight"]:
        assert not m.clean and m.repairs, "an open or defective mesh must list its repairs"
    vol = d.solid_report["volume_mm3"]
    assert vol > 0 and d.object_sdf.min() < 0 < d.object_sdf.max()
    if entry["watertight"]:
        # the voxel solid's volume is the mesh's, within what 48 voxels across can resolve
        tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
        assert abs(vol / tm.volume - 1) < 0.12, (vol, tm.volume)


def test_info_says_what_it_found_on_the_single_range_scan(shared_meshes, capsys):
    from vdbmold.cli import main

    assert main(["info", str(MESHES / "bunny_rangescan_bun000.ply"), "--size", "150", "--resolution", "64"]) == 0
    out = capsys.readouterr().out
    assert "left openings to the winding number" in out and "invented" in out
    assert "would refuse" in out and "scan of one side" in out
