"""The generated planetary gear set with castable 3 mm gaps, 120 mm across, at 1 mm voxels (issue
33): seven interlocked bodies cast by two silicone pieces (run with -m slow; minutes)."""

import pytest

from vdbmold import pipeline
from vdbmold.synthetic import gears, shapes

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def gear_design(tmp_path_factory):
    p = tmp_path_factory.mktemp("gears") / "gears_3.stl"
    shapes.write_stl(p, *gears.gear_set(3.0, 120.0))
    return pipeline.run(p, {"voxel_size": 1.0})


def test_the_gaps_are_measured_and_the_pieces_are_balls(gear_design):
    d = gear_design
    assert d.gaps["bodies"] == 7 and d.gaps["narrowest_mm"] == pytest.approx(3.0, rel=1e-3)
    assert d.grid.voxel_size == 1.0 and not d.has("gap_voxel")
    assert all(p["ball"] for p in d.pieces)
    for k in (1, 2):
        assert d.parts_json[f"silicone_{k}"]["euler_channels_plugged"] == 2
    # no runner joins the bodies: a resin pour hole each
    assert sum(c["part"] == "resin" for c in d.fabrication_json["pour_holes"]) == 7


@pytest.mark.xfail(
    strict=True,
    reason="issue 33: the slits and gaps between the pieces are 1.85 % of H at 1 mm, and the pour holes of the "
    "sun and the planets find no straight way out past the carrier's plate",
)
def test_every_check_passes_and_every_channel_is_clear(gear_design):
    d = gear_design
    assert d.fabrication_json["fill"]["unfilled_share"] < 0.01
    assert [c for c in d.fabrication_json["checks"] if not c["ok"]] == []
    assert all(c["clear"] for c in d.fabrication_json["pour_holes"] + d.fabrication_json["vents"])
