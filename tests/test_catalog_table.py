"""tools/catalog_table.py's pure parts: a design.json turned into a table row, the findings, and
the shells' negative draft measured on written STL files (hand-made boxes whose answer is known)."""

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from vdbmold.parts.export import write_stl
from vdbmold.parts.meshes import TriMesh

TOOLS = Path(__file__).resolve().parents[1] / "tools"


@pytest.fixture(scope="module")
def ct():
    sys.path.insert(0, str(TOOLS))  # the tool imports tools/common.py as a script does
    try:
        yield importlib.import_module("catalog_table")
    finally:
        sys.path.remove(str(TOOLS))


def _box(lo, hi, inward=False) -> TriMesh:
    """A box of 192 triangles (verify.closest_distance finds nothing on a mesh of 32 samples or
    fewer: a bug of its own, reported in the notes of issue 32)."""
    b = trimesh.creation.box(bounds=[lo, hi]).subdivide().subdivide()
    f = np.asarray(b.faces)
    return TriMesh(np.asarray(b.vertices, float), f[:, ::-1] if inward else f)


def _tilted(deg: float):
    """Two faces: one turned `deg` against +z from vertical (area 2), one along it (area 3)."""
    t = np.radians(deg)
    n = np.array([[np.cos(t), 0.0, -np.sin(t)], [1.0, 0.0, 0.0]])
    return n, np.array([2.0, 3.0])


def test_draft_counts_faces_turned_beyond_the_tolerance(ct):
    n, a = _tilted(2.0)
    d1 = ct.draft(n, a, [0, 0, 5.0], 1.0)
    assert d1["negative_draft_mm2"] == pytest.approx(2.0)
    assert d1["worst_draft_deg"] == pytest.approx(-2.0, abs=0.01)
    assert ct.draft(n, a, [0, 0, 1.0], 3.0)["negative_draft_mm2"] == 0.0  # 2 deg is within 3
    assert ct.draft(n, a, [0, 0, -1.0], 1.0)["negative_draft_mm2"] == 0.0  # positive draft the other way


def test_shell_inner_face_is_the_faces_on_the_silicone(ct, tmp_path):
    # silicone piece 1 fills the 10 mm cube, piece 2 lies far off; the shell is a 2 mm hollow box round
    # piece 1 (its inner faces point into the cube): its inner face is the cube's 600 mm^2
    write_stl(tmp_path / "silicone_1.stl", _box([0, 0, 0], [10, 10, 10]))
    write_stl(tmp_path / "silicone_2.stl", _box([50, 50, 50], [51, 51, 51]))
    outer, inner = _box([-2, -2, -2], [12, 12, 12]), _box([0, 0, 0], [10, 10, 10], inward=True)
    shell = TriMesh(
        np.vstack([outer.vertices, inner.vertices]), np.vstack([outer.faces, inner.faces + len(outer.vertices)])
    )
    write_stl(tmp_path / "shell_1.stl", shell)
    n, a, c = ct.shell_inner_face(tmp_path, 1)
    assert a.sum() == pytest.approx(600.0)
    assert np.allclose(np.abs(n).sum(axis=1), 1.0)  # H's outward normals: the cube's faces
    doc = {"parts": {"shell_1": {"pull_direction": [0.0, 0.0, 1.0]}}}
    d = ct.shell_drafts(tmp_path, doc)["shell_1"]
    assert d["inner_face_mm2"] == pytest.approx(600.0)
    assert d["beyond_1deg_near_seam_mm2"] is None  # no shell_2.stl
    assert np.allclose(c.min(axis=0), 0.0, atol=2.0) and np.allclose(c.max(axis=0), 10.0, atol=2.0)
    assert d["beyond_1deg"]["negative_draft_mm2"] == pytest.approx(100.0)  # the cube's bottom faces the pull
    assert d["beyond_1deg"]["worst_draft_deg"] == pytest.approx(-90.0)
    # a second shell 1 mm below the cube's bottom: all its 100 mm^2 of negative draft lie along the seam
    write_stl(tmp_path / "shell_2.stl", _box([0, 0, -3], [10, 10, -1]))
    assert ct.shell_drafts(tmp_path, doc)["shell_1"]["beyond_1deg_near_seam_mm2"] == pytest.approx(100.0)


def _doc():
    walls = {"thinnest_mm": 0.5, "share_below_minimum": 0.01, "p1_mm": 1.1}
    return {
        "timings": {"load": 1.0, "parts": 2.5},
        "fabrication": {
            "checks": [
                {"name": "a", "ok": True, "detail": "ok"},
                {"name": "fill", "ok": False, "detail": "2 % unfilled"},
                {
                    "name": "every printed part fits the bed",
                    "ok": False,
                    "detail": "the pins' plate (pins.3mf) is 300 mm",
                },
            ]
        },
        "printer": {"min_wall_mm": 0.8, "bed_mm": [250, 210, 220]},
        "parts": {
            "silicone_1": {"material": "silicone", "silicone_ml": 10.0},
            "silicone_2": {"material": "silicone", "silicone_ml": 5.5},
            "shell_1": {
                "material": "printed",
                "walls": walls,
                "print_size_mm": [100, 100, 50],
                "bed": {"fits": True},
                "pull_direction": [0, 0, 1],
                "negative_draft_mm2": 7.0,
                "worst_draft_deg": -4.0,
            },
            "metamold_1": {
                "material": "printed",
                "walls": {"thinnest_mm": 1.2, "share_below_minimum": 0.0, "p1_mm": 1.5},
                "print_size_mm": [300, 100, 50],
                "bed": {"fits": False},
            },
            "pin_1": {"material": "printed", "print_size_mm": [1, 1, 1]},
        },
        "printing": {
            "files": {
                "shell_1.3mf": {"filament_g": 100.0, "time_s": 3600.0},
                "metamold_1.3mf": {"filament_g": 50.0, "time_s": 7200.0},
                "metamold_1_plate.3mf": {"filament_g": 40.0, "time_s": 1800.0},
                "pins.3mf": {"filament_g": 1.0, "time_s": 360.0},
            },
            "total": {
                "files": ["shell_1.3mf", "pins.3mf", "metamold_1_plate.3mf"],
                "filament_g": 141.0,
                "time_s": 5760.0,
                "estimate": True,
            },
            "metamold_form": {"metamold_1": "metamold_1_plate.3mf"},
        },
    }


def test_row_of_a_design_json(ct):
    run = {"model": "m.obj", "size_mm": 150.0, "command": "vdbmold design M -o /tmp/x/y --size 150", "exit_status": 3}
    run.update(timed_out=False, timeout_s=900.0, wall_s=12.0, stderr_tail=[])
    drafts = {"shell_1": {"beyond_1deg": {"negative_draft_mm2": 9.0, "worst_draft_deg": -4.0}}}
    drafts["shell_1"]["beyond_1deg_near_seam_mm2"] = 2.0
    r = ct.row(_doc(), run, drafts)
    assert r["command"] == "vdbmold design M -o OUT --size 150"
    assert r["design_s"] == 3.5 and r["checks"] == 3
    assert r["failed_checks"][0] == {"name": "fill", "detail": "2 % unfilled"}
    assert r["thinnest_printed_wall"]["mm"] == 0.5 and r["thinnest_printed_wall"]["part"] == "shell_1"
    assert r["thinnest_printed_wall"]["parts_below_minimum"] == ["shell_1"]
    assert r["thinnest_printed_wall"]["least_p1_mm"] == 1.1
    assert r["largest_part"] == {"part": "metamold_1", "size_mm": [300, 100, 50]}
    assert r["not_on_bed"] == ["metamold_1.3mf", "the pins' plate"] and r["pieces"] == {}
    k = r["printing"]["per_kind"]
    assert k["shell"] == {"filament_g": 100.0, "time_s": 3600.0}
    assert k["metamold"] == {"filament_g": 40.0, "time_s": 1800.0}  # the form printed only
    assert r["silicone_ml"] == 15.5
    assert r["shells"]["shell_1"]["negative_draft_mm2"] == 7.0
    line = ct.markdown_row(r)
    assert line.count("|") == ct.HEADER[0].count("|")
    # a part cut for the bed counts by its pieces: one that does not fit is named by its file
    doc = _doc()
    doc["parts"]["metamold_1"]["pieces"] = [
        {"name": "metamold_1_piece_1", "print_file": "metamold_1_piece_1.3mf", "print_size_mm": [200, 100, 50],
         "bed": {"fits": True}},
        {"name": "metamold_1_piece_2", "print_file": "metamold_1_piece_2.3mf", "print_size_mm": [260, 100, 50],
         "bed": {"fits": False}},
    ]  # fmt: skip
    r = ct.row(doc, run, drafts)
    assert r["pieces"] == {"metamold_1": 2} and r["not_on_bed"] == ["metamold_1_piece_2.3mf", "the pins' plate"]
    assert r["largest_part"] == {"part": "metamold_1_piece_2", "size_mm": [260, 100, 50]}
    assert "(metamold_1 in 2 pieces)" in ct.markdown_row(r)
    assert "2 of 3" in line and "0.50 (shell_1, 1.00%); p1 1.10" in line and "1.6 (est.): 1.0 + 0.5 + 0.1" in line
    found = "\n".join(ct.findings([r]))
    assert (
        "fill: 2 % unfilled" in found
        and "metamold_1" in found
        and "9 mm^2" in found
        and "(2 of them within 3 mm" in found
    )


def test_row_of_a_design_that_wrote_nothing(ct):
    run = {"model": "m.obj", "size_mm": None, "command": "c", "exit_status": None, "timed_out": True}
    run.update(timeout_s=900.0, wall_s=900.0, stderr_tail=[])
    r = ct.row(None, run)
    line = ct.markdown_row(r)
    assert "timed out (900 s)" in line and line.count("|") == ct.HEADER[0].count("|")
    assert "timed out" in ct.findings([r])[0]
