"""`vdbmold info` and `vdbmold design` end to end, as a user runs them."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vdbmold import vdb
from vdbmold.cli import main

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = ROOT / "data" / "trefoil_tube.stl"


def run_cli(*args):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "vdbmold", *map(str, args)], capture_output=True,
                          text=True, env=env, cwd=ROOT)


@pytest.fixture(scope="module")
def default_design(tmp_path_factory):
    out = tmp_path_factory.mktemp("d") / "trefoil"
    r = run_cli("design", DEFAULT_MODEL, "-o", out, "--resolution", "64")
    assert r.returncode == 0, r.stderr
    return out, r


def test_design_on_the_default_model_writes_the_design_folder(default_design):
    out, r = default_design
    assert sorted(p.name for p in out.iterdir()) == ["cuts.vdb", "design.json", "escape.vdb", "invented.png",
                                                    "membranes.ply", "membranes.png", "object_sdf.vdb", "parting.ply",
                                                    "pouring.png", "sides.png", "sides.vdb"]
    doc = json.loads((out / "design.json").read_text())
    for key in ("version", "input", "parameters", "grid", "timings", "peak_memory_mb", "solid"):
        assert key in doc
    assert doc["input"]["closed"] and doc["input"]["triangles"] == 9600
    assert doc["input"]["invented_share"] == 0.0  # a closed mesh: nothing invented
    assert set(doc["timings"]) >= {"load", "grid", "solid", "parting", "hull", "escape", "membranes", "smoothing"}
    d1, d2 = np.array(doc["directions"]["parting"])
    assert np.isclose(np.linalg.norm(d1), 1) and np.isclose(np.linalg.norm(d2), 1)
    assert d1 @ d2 < 0 and 0 < doc["directions"]["hidden_area_fraction"] < 0.3
    assert doc["escape"]["parting_cut_edges"] > 0 and doc["escape"]["unreached_voxels"] == 0
    sides, _ = vdb.read_grid(out / "sides.vdb", "sides")
    assert set(np.unique(sides)) == {0.0, 1.0, 2.0}
    assert abs((sides == 1).sum() - doc["escape"]["side_voxels"][0]) == 0
    assert doc["parameters"]["silicone_thickness"] == 15.0 and doc["parameters"]["resolution"] == 64
    assert doc["peak_memory_mb"] > 0
    sdf, g = vdb.read_grid(out / "object_sdf.vdb", "object_sdf")
    assert np.isclose(g.voxel_size, doc["grid"]["voxel_size"])
    assert np.allclose(g.origin, doc["grid"]["origin"])
    inside = (sdf < 0).sum() * g.voxel_size ** 3
    assert abs(inside / doc["solid"]["volume_mm3"] - 1) < 1e-6
    # the cut mesh: every face tagged parting so far, its area in design.json
    import trimesh

    c = trimesh.load(out / "membranes.ply", process=False)
    assert len(c.faces) == doc["metrics"]["cut_mesh_faces"] > 0
    assert abs(c.area / (doc["metrics"]["parting_area"] + doc["metrics"]["membrane_area"]) - 1) < 1e-3
    # not a terminal: plain progress lines, one per stage
    assert [p["betti"] for p in doc["metrics"]["pieces"]] == [[1, 0, 0], [1, 0, 0]]
    dirs = doc["directions"]
    for key in ("resin", "resin_unconstrained"):
        assert np.isclose(np.linalg.norm(dirs[key]["up"]), 1) and dirs[key]["score"] >= 0
    assert len(dirs["silicone"]) == 2
    b = np.add(*[s["up"] for s in dirs["silicone"]])
    assert np.degrees(np.arccos(np.clip(np.dot(b / np.linalg.norm(b), dirs["resin"]["up"]), -1, 1))) <= 10.01
    assert dirs["resin"]["score"] >= dirs["resin_unconstrained"]["score"]
    kinds = [(v["part"], v["kind"]) for v in doc["vents"]]
    for part in ("resin", "silicone_1", "silicone_2"):
        assert (part, "pour hole") in kinds
    for stage in ("load", "grid", "solid", "parting", "hull", "escape", "cuts", "release", "membranes", "smoothing",
                  "pouring"):
        assert any(line.split()[:1] == [stage] for line in r.stderr.splitlines())


def test_refuses_to_overwrite_and_force_replaces(default_design, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    r = run_cli("design", DEFAULT_MODEL, "-o", out, "--resolution", "32")
    assert r.returncode == 2 and "not empty" in r.stderr and "Traceback" not in r.stderr
    assert (out / "keep.txt").read_text() == "mine"
    r = run_cli("design", DEFAULT_MODEL, "-o", out, "--resolution", "32", "--force", "--quiet")
    assert r.returncode == 0 and r.stderr == "" and r.stdout == ""
    assert (out / "design.json").exists() and not (out / "keep.txt").exists()


def test_failed_run_leaves_nothing_behind(tmp_path):
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nendloop\n")
    out = tmp_path / "out"
    r = run_cli("design", bad, "-o", out)
    assert r.returncode != 0 and "error" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.stl"]  # no temporary folder left


@pytest.mark.parametrize("args,match", [
    (["--silicone-thickness", "-1"], "silicone-thickness"),
    (["--voxel-size", "0"], "voxel-size|voxel_size"),
    (["--resolution", "3"], "resolution"),
    (["--size", "-5"], "--size"),
])
def test_bad_parameters_are_refused_before_work(tmp_path, args, match):
    r = run_cli("design", DEFAULT_MODEL, "-o", tmp_path / "o", *args)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    import re

    assert re.search(match, r.stderr)


def test_retired_hole_options_say_what_replaced_them(tmp_path):
    r = run_cli("design", DEFAULT_MODEL, "-o", tmp_path / "o", "--max-hole", "0.5")
    assert r.returncode == 2 and "--max-invented" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()


def test_info_prints_diagnostics(capsys):
    assert main(["info", str(DEFAULT_MODEL), "--resolution", "64"]) == 0
    out = capsys.readouterr().out
    assert "triangles        9600" in out and "genus            1" in out and "closed           yes" in out
    assert "invented         0.0%" in out and "design           would go ahead" in out


def test_info_on_a_missing_file_is_a_clean_error(capsys):
    assert main(["info", "/nonexistent/x.stl"]) == 2
    assert "no such file" in capsys.readouterr().err
