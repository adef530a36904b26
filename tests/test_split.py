"""Printed parts cut into pieces for the bed (vdbmold/parts/split.py): a part that fits no way is
cut across the side that overhangs the bed, each piece one body that fits it, the pieces joined
by a tongue (the section shrunk by the clearance and a wall) in a groove (the tongue grown by the
clearance); the checks, the print files and the instructions take the pieces."""

import json

import manifold3d as mf
import numpy as np
import pytest
from conftest import DEFAULT_MODEL, run_cli

from vdbmold import config, params
from vdbmold.errors import InputError
from vdbmold.parts import bed, checks, export, slicing, split, verify
from vdbmold.parts.meshes import TriMesh, counts, from_manifold, slicer_mesh
from vdbmold.report.design_folder import DesignFolder
from vdbmold.report.printing_notes import joining_lines, measured_wall_lines, piece_rows

BED = (250.0, 210.0, 220.0)
C, W, T = 0.2, 0.8, config.JOINT_TONGUE_MM


def _tube(length=300.0, outer=40.0, inner=30.0):
    """A square tube along x, `length` long, walls (outer - inner) / 2 thick, centred at the origin."""
    o = mf.Manifold.cube((length, outer, outer), True)
    i = mf.Manifold.cube((length + 2, inner, inner), True)
    return o - i


def _rounded_square_area(side: float, radius: float) -> float:
    return side**2 - (4 - np.pi) * radius**2


def test_plane_frame_takes_the_plane_to_z_0_and_its_normal_to_plus_z():
    n = np.array([1.0, 2.0, -2.0]) / 3.0
    T = split.plane_frame(n, 5.0)
    R, t = T[:, :3], T[:, 3]
    assert np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
    assert np.allclose(R @ n, [0, 0, 1])
    on_plane = 5.0 * n + np.cross(n, [0.0, 0.0, 1.0])  # a point with x . n = 5
    assert (R @ on_plane + t)[2] == pytest.approx(0.0, abs=1e-12)
    assert (R @ (7.0 * n) + t)[2] == pytest.approx(2.0)


def test_a_tube_too_long_for_the_bed_is_cut_in_two_joined_by_a_tongue_and_groove():
    M = _tube()
    mesh = slicer_mesh(M)
    assert not bed.pose(mesh, BED).fits  # at no turn, on no face
    pl = split.plan("shell_1", mesh, BED, C, W)
    assert pl.fits and [n for n, _ in pl.pieces] == ["shell_1_piece_1", "shell_1_piece_2"]
    for _, m in pl.pieces:
        assert checks.part_problems(m)[1] == [] and counts(m).bodies == 1
        assert bed.pose(m, BED).fits
    (j,) = pl.joints
    assert j.kind == "tongue and groove" and j.tongue_pieces == ["shell_1_piece_1"]
    assert j.groove_pieces == ["shell_1_piece_2"]
    assert abs(j.normal[0]) == pytest.approx(1.0) and j.point[0] == pytest.approx(0.0, abs=1e-9)  # halfway
    assert j.section_area_mm2 == pytest.approx(40**2 - 30**2, abs=1e-6)
    # the tongue: the 5 mm wall shrunk by clearance + wall on each side, opened by half a wall
    # (the outside's corners rounded by W / 2, the hole's by C + W and the margin)
    m = C + W + config.JOINT_WALL_MARGIN
    tongue = _rounded_square_area(40 - 2 * m, W / 2) - _rounded_square_area(30 + 2 * m, m)
    assert j.tongue_area_mm2 == pytest.approx(tongue, abs=1.0)
    # the groove is the tongue grown by the clearance and that much deeper: the pieces together
    # are the tube less the joint's gap
    groove = _rounded_square_area(40 - 2 * m + 2 * C, W / 2 + C) - _rounded_square_area(30 + 2 * m - 2 * C, m - C)
    gap = groove * (T + C) - tongue * T
    assert j.gap_mm3 == pytest.approx(gap, abs=3.0)
    total = sum(counts(p).volume for _, p in pl.pieces)
    assert total == pytest.approx(M.volume() - gap, abs=3.0)


def test_the_groove_leaves_a_wall_on_either_side_and_the_tongue_fits_it_with_the_clearance():
    M = _tube()
    cut = split.cut_with_joint(M, np.array([1.0, 0.0, 0.0]), 0.0, C, W)
    assert cut is not None
    far = cut.far  # the groove's piece, x >= 0
    mid = far.transform(split.plane_frame(np.array([1.0, 0.0, 0.0]), T / 2)).slice(0.0)  # halfway down the groove
    polys = [np.asarray(p) for p in mid.to_polygons()]
    assert len(polys) == 4  # the wall ring less the groove's ring: two rings
    # the contours' half widths: the tube's faces at 15 and 20, the groove's at 15 + W and 20 - W:
    # a wall of W on either side of it
    half = sorted(float(np.abs(p).max()) for p in polys)
    w = W + config.JOINT_WALL_MARGIN
    assert half == pytest.approx([15.0, 15.0 + w, 20.0 - w, 20.0], abs=1e-3)
    # the tongue's piece: the tongue stands T proud of the cut
    near = cut.near
    assert near.bounding_box()[3] == pytest.approx(T, abs=1e-6)


def test_where_the_cut_crosses_a_wall_aslant_the_groove_still_leaves_a_wall_across_it():
    """A tube sheared so that its top and bottom walls lean 45 degrees through the cut: 5 mm tall
    in the cut's plane, 3.54 mm across. Every point of the groove's faces lies a wall from every
    face of the tube, not only in the cut's plane."""
    M = _tube(100.0).transform([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 1.0, 0.0]])
    cut = split.cut_with_joint(M, np.array([1.0, 0.0, 0.0]), 0.0, C, W)
    assert cut is not None and cut.tongue_area > 0
    far = from_manifold(cut.far)
    _, pts = verify.thickness(far, 40000, seed=3)  # points uniform over the piece's faces
    whole = from_manifold(M.split_by_plane([1.0, 0.0, 0.0], 0.0)[0])  # the piece without its groove
    faces = whole.faces[whole.vertices[whole.faces][:, :, 0].max(axis=1) > 1e-9]  # less the cut's face
    tube = TriMesh(whole.vertices, faces)
    groove = pts[(pts[:, 0] > 0.05) & (verify.closest_distance(pts, tube) > 1e-3)]  # not a face of the tube
    assert len(groove) > 500 and groove[:, 0].max() < T + C + 1e-6
    assert verify.closest_distance(groove, tube).min() >= W - 0.05  # a wall across the leaning walls too
    # the straight side walls keep their tongue: 5 mm less a wall and the clearance each side
    assert cut.tongue_area >= 2 * 0.5 * (30.0 + 2 * C + 2 * W) * (5.0 - 2 * (C + W))


def test_a_part_that_fits_is_printed_whole():
    pl = split.plan("shell_1", slicer_mesh(_tube(length=200)), BED, C, W)
    assert pl.fits and pl.pieces == [] and pl.joints == []
    assert split.plan_text(pl) == "shell_1 whole"


def test_a_cut_that_would_leave_two_bodies_is_not_taken():
    # a U: cut across its two arms, the far side would be two bodies
    u = mf.Manifold.cube((400, 60, 20)) - mf.Manifold.cube((380, 40, 30)).translate((20, 10, -5))
    assert split.cut_with_joint(u, np.array([1.0, 0.0, 0.0]), 200.0, C, W) is None
    pl = split.plan("metamold_1", slicer_mesh(u), BED, C, W)
    assert pl.fits and len(pl.pieces) >= 2
    assert all(counts(m).bodies == 1 for _, m in pl.pieces)


def test_the_bed_check_takes_the_pieces_and_names_one_that_does_not_fit():
    mesh = slicer_mesh(_tube())
    pl = split.plan("shell_1", mesh, BED, C, W)
    ok = checks.bed_check({"shell_1": mesh}, BED, {"shell_1": pl})
    assert ok["ok"] and "shell_1_piece_1" in ok["detail"] and "shell_1_piece_2" in ok["detail"]
    whole = checks.bed_check({"shell_1": mesh}, BED)
    assert not whole["ok"] and "shell_1 fits no way" in whole["detail"]
    big = split.PrintPlan("shell_1", [("shell_1_piece_1", mesh)], [], True, "")
    bad = checks.bed_check({"shell_1": mesh}, BED, {"shell_1": big})
    assert not bad["ok"] and "shell_1_piece_1 (a piece of shell_1) does not fit" in bad["detail"]
    half = split.PrintPlan("shell_1", pl.pieces[:1], pl.joints, True, "")
    lost = checks.bed_check({"shell_1": mesh}, BED, {"shell_1": half})
    assert not lost["ok"] and "the pieces of shell_1 hold" in lost["detail"]
    failed = split.PrintPlan("shell_1", [], [], False, "no plane across it leaves both sides one body")
    why = checks.bed_check({"shell_1": mesh}, BED, {"shell_1": failed})
    assert not why["ok"] and "cannot be cut into pieces that do: no plane across it" in why["detail"]


def test_a_bed_too_small_for_any_piece_is_refused_before_any_grid():
    with pytest.raises(InputError, match="no printed part can be cut into pieces that fit it") as e:
        params.validate({"bed": "12x200x200"})
    least = 2 * 5.0 + T + C
    assert f"the smallest bed that would do is {least:g} mm on every side" in str(e.value)
    params.validate({"bed": (least, least, least)})  # that one is taken


def test_overhangs_are_what_faces_down_steeper_than_the_limit_off_the_bed():
    # a table on one leg: the underside of its top (40 x 40 less the 10 x 10 leg) overhangs
    table = mf.Manifold.cube((10, 10, 20)).translate((15, 15, 0)) + mf.Manifold.cube((40, 40, 10)).translate((0, 0, 20))
    m = from_manifold(table)
    pose = bed.BedPose(np.eye(3), np.zeros(3), np.array([0, 0, -1.0]), 0, 100.0, 0.0, (40.0, 40.0), 30.0, True)
    assert bed.overhang_mm2(m, pose) == pytest.approx(40 * 40 - 10 * 10)
    # on its top, upside down, nothing overhangs
    assert bed.overhang_mm2(m, bed.pose(m, BED)) == pytest.approx(0.0)


def test_the_print_files_the_printing_and_the_instructions_take_the_pieces(tmp_path):
    mesh = slicer_mesh(_tube())
    pl = split.plan("metamold_1", mesh, BED, C, W)
    out = tmp_path / "d"
    out.mkdir()
    pieces = []
    for n, m in pl.pieces:
        export.write_stl(out / f"{n}.stl", m, n)
        export.write_3mf(out / f"{n}.3mf", [(n, export.print_pose(m, BED)[0])])
        p = export.bed_pose(m, BED)
        pieces.append(
            {"name": n, "file": f"{n}.stl", "print_file": f"{n}.3mf", "print_volume_cm3": 1.0, "bed": p.to_dict()}
        )
    plate = slicer_mesh(mf.Manifold.cube((60, 40, 8)))
    export.write_stl(out / "metamold_1_plate.stl", plate, "metamold_1_plate")
    parts = {
        "metamold_1": {
            "file": "metamold_1.stl",
            "material": "printed",
            "print_file": None,
            "pieces": pieces,
            "joints": [j.to_dict() for j in pl.joints],
        },
        "metamold_1_plate": {
            "file": "metamold_1_plate.stl",
            "material": "printed",
            "print_file": "metamold_1_plate.3mf",
        },
    }
    export.write_stl(out / "metamold_1.stl", mesh, "metamold_1")
    doc = {"parts": parts, "parameters": {}, "printer": {"bed_mm": list(BED)}}
    (out / "design.json").write_text(json.dumps(doc))
    assert slicing.groups(parts) == {
        "metamold_1_piece_1.3mf": ["metamold_1_piece_1"],
        "metamold_1_piece_2.3mf": ["metamold_1_piece_2"],
        "metamold_1_plate.3mf": ["metamold_1_plate"],
    }
    got = slicing.slice_folder(out, params.validate({"slicer": str(tmp_path / "none")}))
    assert set(got["forms"]["metamold_1"]["files"]) == {"metamold_1_piece_1.3mf", "metamold_1_piece_2.3mf"}
    t = sum(got["files"][f]["time_s"] for f in got["forms"]["metamold_1"]["files"])
    assert got["forms"]["metamold_1"]["time_s"] == pytest.approx(t, abs=0.1)
    assert got["metamold_form"] == {"metamold_1": "metamold_1_plate"}  # the small plate prints faster
    assert slicing.part_of("metamold_1_piece_12.3mf") == "metamold_1" and slicing.part_of("pins.3mf") == "pins"
    folder = DesignFolder(out)
    rows = piece_rows("metamold_1", parts["metamold_1"], folder, "PLA")
    assert [r["file"] for r in rows] == ["metamold_1_piece_1.3mf", "metamold_1_piece_2.3mf"]
    assert rows[0]["role"].startswith("piece 1 of 2 of") and "fits the 250 x 210 x 220 mm bed" in rows[0]["orientation"]
    lines = joining_lines(folder)
    assert "metamold_1 does not fit the bed whole: it is printed in 2 pieces" in lines[0]
    assert "tongue on metamold_1_piece_1 goes into the groove of metamold_1_piece_2" in lines[1]


@pytest.mark.slow
def test_the_default_design_on_a_small_bed_prints_in_pieces_and_passes_every_check(tmp_path):
    out = tmp_path / "small_bed"
    r = run_cli("design", DEFAULT_MODEL, "-o", out, "--resolution", "48", "--bed", "160x160x160")
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "design.json").read_text())
    assert doc["fabrication"]["ok"], [c for c in doc["fabrication"]["checks"] if not c["ok"]]
    split_parts = [n for n, e in doc["parts"].items() if e.get("pieces")]
    assert {"shell_1", "shell_2", "metamold_1", "metamold_2"} <= set(split_parts)  # 218 mm: none fits 160 mm
    for n in split_parts:
        for piece in doc["parts"][n]["pieces"]:
            assert (out / piece["file"]).exists() and (out / piece["print_file"]).exists()
            assert piece["bed"]["fits"] and max(piece["print_size_mm"]) <= 160 + 1e-6
        assert not (out / f"{n}.3mf").exists()  # no print file of the whole part
        assert doc["parts"][n]["joints"] and all(j["kind"] == "tongue and groove" for j in doc["parts"][n]["joints"])
    assert set(doc["printing"]["files"]) == {
        p["print_file"] for n in split_parts for p in doc["parts"][n]["pieces"]
    } | {"pins.3mf"}
    text = (out / "INSTRUCTIONS.md").read_text()
    assert "shell_1 does not fit the bed whole" in text and "shell_1_piece_1.3mf" in text
    # `vdbmold check` reads the pieces from their files
    c = run_cli("check", out)
    assert c.returncode == 0, c.stdout + c.stderr


def test_the_instructions_say_what_the_wall_check_measured(tmp_path):
    walls = {
        "shell_1": {
            "share_below_minimum": 0.0018,
            "thinnest_mm": 0.004,
            "thinnest_at": [1.0, 2.0, 3.0],
            "samples": 20000,
        },
        "metamold_1": {
            "share_below_minimum": 0.0065,
            "thinnest_mm": 0.1,
            "thinnest_at": [4.0, 5.0, 6.3],
            "samples": 20000,
        },
        "silicone_1": {
            "share_below_minimum": 0.5,
            "thinnest_mm": 0.0,
            "thinnest_at": [0.0, 0.0, 0.0],
            "samples": 20000,
        },
    }
    doc = {
        "parameters": {},
        "parts": {
            n: {"material": "silicone" if n.startswith("sil") else "printed", "walls": w} for n, w in walls.items()
        },
    }
    (tmp_path / "design.json").write_text(json.dumps(doc))
    (line,) = measured_wall_lines(DesignFolder(tmp_path), 0.8)
    assert "0.18% to 0.65%" in line and "the most on metamold_1 (its thinnest 0.10 mm at (4.0, 5.0, 6.3) mm)" in line
    for w in walls.values():
        w["share_below_minimum"] = 0.0
    (tmp_path / "design.json").write_text(json.dumps(doc))
    assert measured_wall_lines(DesignFolder(tmp_path), 0.8) == [
        "Measured: no printed part has a wall thinner than 0.8 mm (rays from 20000 points of each)."
    ]
