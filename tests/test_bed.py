"""The printer's bed (vdbmold/parts/bed.py): each printed part's 3MF lies on a flat base of its
own, turned about the vertical, so that it fits the bed; a part that fits no way fails the check
with its least size lying flat and the smallest bed that would hold it."""

import numpy as np
import pytest
import trimesh

from vdbmold.parts import bed, checks, export
from vdbmold.parts.meshes import TriMesh

BED = (250.0, 210.0, 220.0)


def _box(size, tilt_deg=0.0):
    m = trimesh.creation.box(extents=size)
    m.apply_transform(trimesh.transformations.rotation_matrix(np.radians(tilt_deg), [1.0, 1.0, 0.0]))
    m.apply_translation([7.0, -3.0, 11.0])
    return TriMesh(np.asarray(m.vertices, float), np.asarray(m.faces, np.int64))


def _on_bed(placed: TriMesh, b=BED) -> bool:
    lo, hi = placed.vertices.min(axis=0), placed.vertices.max(axis=0)
    return bool(np.all(lo >= -1e-6) and np.all(hi <= np.asarray(b) + 1e-6) and abs(lo[2]) < 1e-9)


def test_a_part_that_fits_as_it_is_keeps_the_pose_it_had():
    m = _box((100, 50, 20))
    p = bed.pose(m, BED)
    assert p.fits and p.base == 0 and p.turn_deg == 0.0 and p.least_bed is None
    assert p.footprint == pytest.approx((100, 50)) and p.height == pytest.approx(20)
    assert _on_bed(p.placed(m))
    # the same base as without a bed (the pose the 3MF files always had), centred on the bed
    _, _, down = export.print_pose(m)
    assert np.allclose(p.down, down)
    assert p.placed(m).vertices.mean(axis=0)[:2] == pytest.approx([125.0, 105.0])


def test_a_long_part_fits_turned_on_the_bed():
    # 280 mm is longer than the bed's 250 x 210 sides but shorter than its diagonal (326 mm)
    m = _box((280, 30, 10), tilt_deg=30)
    p = bed.pose(m, BED)
    assert p.fits and p.base == 0 and p.height == pytest.approx(10)  # still on its largest face
    t = np.radians(p.turn_deg)
    w = 280 * abs(np.cos(t)) + 30 * abs(np.sin(t))
    d = 280 * abs(np.sin(t)) + 30 * abs(np.cos(t))
    assert 0 < p.turn_deg < 180 and p.footprint == pytest.approx((w, d), abs=1e-6)
    assert w <= 250 and d <= 210
    placed = p.placed(m)
    assert _on_bed(placed)
    assert np.ptp(placed.vertices, axis=0) == pytest.approx((w, d, 10), abs=1e-6)
    # as it lay before the bed was known (untilted: along x) it does not fit
    assert bed.pose(_box((280, 30, 10))).footprint == pytest.approx((280, 30))


def test_a_part_that_fits_only_on_another_face_stands_on_it():
    # 215 x 215 lying flat is wider than the bed's 210 mm depth at any turn; standing on a side
    # (215 x 100, 215 high) it fits under the 220 mm height
    m = _box((215, 215, 100))
    p = bed.pose(m, BED)
    assert p.fits and p.base > 0 and p.base_area_mm2 == pytest.approx(215 * 100)
    assert p.height == pytest.approx(215) and sorted(p.footprint) == pytest.approx([100, 215])
    assert _on_bed(p.placed(m))
    assert p.to_dict()["fits"] is True and p.to_dict()["height_mm"] == 215.0


def test_a_part_that_fits_no_way_fails_the_check_with_the_bed_it_needs():
    cube = _box((300, 300, 300))
    p = bed.pose(cube, BED)
    assert p.fits is False and p.least_bed == pytest.approx((300, 300, 300))
    c = checks.bed_check({"shell_1": cube, "metamold_1": _box((100, 50, 20)), "silicone_1": cube}, BED)
    assert c["name"] == "every printed part fits the 250 x 210 x 220 mm bed as its 3MF lies"
    assert not c["ok"]
    assert "shell_1 fits no way: at least 300.0 x 300.0 x 300.0 mm lying flat" in c["detail"]
    assert "the smallest bed that holds it is 300 x 300 x 300 mm" in c["detail"]
    assert "metamold_1" not in c["detail"] and "silicone" not in c["detail"]  # it fits; silicone is cast
    # a long bar: the bed grows only where it must (400 mm along x, the rest as it was)
    bar = bed.pose(_box((400, 60, 40)), BED)
    assert bar.fits is False and bar.least_bed[1:] == pytest.approx((210, 220))
    assert bar.least_bed[0] <= 400 + 1e-6


def test_the_check_passes_with_every_part_on_the_bed_and_the_pins_plate():
    pins = {f"pin_{i}": _box((30, 4, 4)) for i in range(3)}
    c = checks.bed_check({"shell_1": _box((280, 30, 10)), "shell_2": _box((215, 215, 100)), **pins}, BED)
    assert c["ok"], c["detail"]
    assert "shell_1 280.0" not in c["detail"] and "turned" in c["detail"] and "pins.3mf" in c["detail"]
    small = checks.bed_check({"shell_1": _box((280, 30, 10))}, (100, 100, 100))
    assert not small["ok"] and "the smallest bed that holds it is" in small["detail"]


def test_the_3mf_holds_the_part_as_the_pose_lays_it(tmp_path):
    m = _box((280, 30, 10))
    placed, T, down = export.print_pose(m, BED)
    assert _on_bed(placed)
    assert np.allclose(m.vertices @ T[:, :3].T + T[:, 3], placed.vertices)
    assert export.print_pose(m, BED)[0] is not placed  # a new mesh each time, from one cached pose
    assert export.bed_pose(m, BED) is export.bed_pose(m, BED)


def test_channel_pins_are_packed_in_rows_on_as_few_plates_as_the_bed_takes():
    # 25 pins of 6 x 6 x 120 mm (a cylinder's box): in a row of a 250 mm bed go 23 (6 mm + 5 mm
    # gap each, the last without), two rows of 120 mm do not fit its 210 mm depth
    pins = [_box((120, 6, 6), tilt_deg=17.0 * i) for i in range(25)]
    plates = bed.pin_plates(pins, 5.0, BED)
    assert [len(p) for p in plates] == [23, 2]
    assert sorted(i for p in plates for i, _ in p) == list(range(25))
    for p in plates:
        v = np.concatenate([m.vertices for _, m in p])
        assert np.all(v.min(axis=0) >= -1e-6) and np.all(v.max(axis=0) <= np.asarray(BED) + 1e-6)
        boxes = [(m.vertices.min(axis=0), m.vertices.max(axis=0)) for _, m in p]
        for a in range(len(boxes)):
            lo, hi = boxes[a]
            assert np.ptp([lo[1], hi[1]]) == pytest.approx(120.0, abs=1e-6)  # long side along y
            for b in range(a):
                lo2, hi2 = boxes[b]
                assert hi[0] + 5.0 <= lo2[0] + 1e-6 or hi2[0] + 5.0 <= lo[0] + 1e-6  # side by side, 5 mm apart
    files = bed.pin_files([f"pin_{i}" for i in range(25)], pins, 5.0, BED)
    assert set(files.values()) == {"pins_1.3mf", "pins_2.3mf"}
    assert set(bed.pin_files(["pin_0", "pin_1"], pins[:2], 5.0, BED).values()) == {"pins.3mf"}
    c = checks.bed_check({f"pin_{i}": m for i, m in enumerate(pins)}, BED)
    assert c["ok"] and "pins_1.3mf" in c["detail"] and "pins_2.3mf" in c["detail"]


def test_a_pin_longer_than_the_bed_is_deep_lies_along_its_width():
    pins = [_box((230, 6, 6)), _box((100, 6, 6))]
    (plate,) = bed.pin_plates(pins, 5.0, BED)
    long = dict(plate)[0]
    assert np.ptp(long.vertices, axis=0)[:2] == pytest.approx((230, 6), abs=1e-6)
    assert checks.bed_check({"pin_1": pins[0], "pin_2": pins[1]}, BED)["ok"]
