"""`vdbmold info` and `vdbmold design` end to end, as a user runs them."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import DEFAULT_MODEL, run_cli

from vdbmold.cli import main
from vdbmold.io import vdb


def test_design_on_the_default_model_writes_the_design_folder(default_design):
    out, r = default_design
    names = sorted(p.name for p in out.iterdir())
    need = [
        "INSTRUCTIONS.md",
        "assembly.glb",
        "cuts.vdb",
        "design.json",
        "escape.vdb",
        "figures",
        "invented.png",
        "membranes.ply",
        "membranes.png",
        "metamold_1.3mf",
        "metamold_1.stl",
        "metamold_2.3mf",
        "metamold_2.stl",
        "object.stl",
        "object_sdf.vdb",
        "parting.ply",
        "parts.png",
        "pins.3mf",
        "pouring.png",
        "report.html",
        "shell_1.3mf",
        "shell_1.stl",
        "shell_2.3mf",
        "shell_2.stl",
        "sides.png",
        "sides.vdb",
        "silicone_1.stl",
        "silicone_2.stl",
    ]
    assert set(need) <= set(names), sorted(set(need) - set(names))
    optional = {"metamold_1_plate.stl", "metamold_1_plate.3mf", "metamold_2_plate.stl", "metamold_2_plate.3mf"}
    assert set(names) - set(need) - optional <= {n for n in names if n.startswith("pin_") and n.endswith(".stl")}, names
    doc = json.loads((out / "design.json").read_text())
    for key in ("version", "input", "parameters", "grid", "timings", "peak_memory_mb", "solid"):
        assert key in doc
    assert doc["input"]["closed"] and doc["input"]["triangles"] == 9600
    # the versions of the libraries that shaped the result, as installed
    import platform
    from importlib import metadata

    from vdbmold.io.design_json import VERSIONED

    v = doc["versions"]
    assert set(v) == set(VERSIONED) | {"openvdb", "python"}
    assert v["openvdb"] == vdb.library_version() and v["python"] == platform.python_version()
    for name in VERSIONED:
        assert v[name] == metadata.version(name)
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
    inside = (sdf < 0).sum() * g.voxel_size**3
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
    for stage in (
        "load",
        "grid",
        "solid",
        "parting",
        "hull",
        "escape",
        "cuts",
        "release",
        "membranes",
        "smoothing",
        "pouring",
    ):
        assert any(line.split()[:1] == [stage] for line in r.stderr.splitlines())


def test_refuses_to_overwrite_and_force_replaces(default_design, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    r = run_cli("design", DEFAULT_MODEL, "-o", out, "--resolution", "32", "--no-parts")
    assert r.returncode == 2 and "not empty" in r.stderr and "Traceback" not in r.stderr
    assert (out / "keep.txt").read_text() == "mine"
    r = run_cli("design", DEFAULT_MODEL, "-o", out, "--resolution", "32", "--force", "--quiet", "--no-parts")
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


@pytest.mark.parametrize(
    "args,match",
    [
        (["--silicone-thickness", "-1"], "silicone-thickness"),
        (["--voxel-size", "0"], "voxel-size|voxel_size"),
        (["--resolution", "3"], "resolution"),
        (["--size", "-5"], "--size"),
    ],
)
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


def _refused_early(r, match):
    """Exit status 2, one line saying why, no traceback, and no stage started."""
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and lines[0].startswith("vdbmold: error:") and match in lines[0], r.stderr
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr


def test_output_under_a_regular_file_is_refused_before_any_stage(tmp_path):
    # os.access says a regular file is writable (and as root says yes to everything): the
    # folder cannot be made there all the same
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    for out in (blocker / "mold", blocker / "deeper" / "mold"):
        r = run_cli("design", DEFAULT_MODEL, "-o", out, "--resolution", "32")
        _refused_early(r, "not a folder" if out.parent == blocker else "does not exist")
    r = run_cli("compare", DEFAULT_MODEL, "-o", blocker / "cmp", "--resolution", "32")
    _refused_early(r, "not a folder")
    assert blocker.read_text() == "not a folder" and [p.name for p in tmp_path.iterdir()] == ["a_file"]


def _as_nobody():
    os.setgid(65534)
    os.setuid(65534)


def test_output_in_a_folder_that_cannot_be_written_is_refused_before_any_stage():
    """A folder without write permission, tried by a user the permission applies to: as root
    (whom os.access, and chmod, do not stop) the command runs as 'nobody' instead."""
    import shutil
    import tempfile

    base = Path(tempfile.mkdtemp(prefix="vdbmold-ro-"))  # under /tmp, reachable by nobody
    try:
        os.chmod(base, 0o755)
        locked = base / "locked"
        locked.mkdir()
        cache = base / "cache"
        cache.mkdir()
        os.chmod(cache, 0o777)
        os.chmod(locked, 0o555)
        env = dict(os.environ, MPLCONFIGDIR=str(cache), NUMBA_CACHE_DIR=str(cache), HOME=str(cache))
        kw = {}
        if os.geteuid() == 0:
            kw["preexec_fn"] = _as_nobody
            try:  # nobody must reach the interpreter and the package (not under a 0700 folder)
                pre = subprocess.run(
                    [sys.executable, "-c", "import vdbmold.cli"],
                    capture_output=True,
                    text=True,
                    env=env,
                    cwd=base,
                    **kw,
                )
            except PermissionError as exc:
                pytest.skip(f"user nobody cannot run {sys.executable}: {exc}")
            if pre.returncode != 0:
                pytest.skip(f"user nobody cannot import vdbmold here: {pre.stderr.strip().splitlines()[-1:]}")
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "vdbmold",
                "design",
                str(DEFAULT_MODEL),
                "-o",
                str(locked / "mold"),
                "--resolution",
                "32",
            ],
            capture_output=True,
            text=True,
            env=env,
            cwd=base,
            **kw,
        )
        _refused_early(r, f"cannot write in {locked}")
        assert list(locked.iterdir()) == []
    finally:
        os.chmod(base / "locked", 0o755)
        shutil.rmtree(base)


def test_check_target_tries_to_write(tmp_path, monkeypatch):
    """The check creates and removes a folder in the parent: whatever makes that fail (a
    read-only mount: EROFS) is refused, and nothing is left behind when it works."""
    import errno
    import tempfile

    from vdbmold.errors import InputError
    from vdbmold.io.atomic import check_target

    assert check_target(tmp_path / "new", force=False) == tmp_path / "new"
    assert list(tmp_path.iterdir()) == []

    def read_only(*a, **k):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(tempfile, "mkdtemp", read_only)
    with pytest.raises(InputError, match=r"cannot write in .*Read-only file system"):
        check_target(tmp_path / "new", force=False)


@pytest.mark.parametrize("command", [None, "design", "report", "check", "info", "compare", "batch"])
def test_help_says_what_it_does_with_an_example(command):
    r = run_cli(*([command] if command else []), "--help")
    assert r.returncode == 0
    assert "example" in r.stdout and "vdbmold " + (command or "design") in r.stdout.split("example", 1)[1]


def test_errors_are_one_line_and_the_traceback_only_with_debug(tmp_path):
    r = run_cli("report", tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "not a design folder" in r.stderr
    for args in (["--debug", "report", tmp_path], ["report", tmp_path, "--debug"]):
        r = run_cli(*args)
        assert r.returncode == 2 and "Traceback" in r.stderr and "InputError" in r.stderr
        assert r.stderr.strip().splitlines()[-1].startswith("vdbmold: error: ")


def test_a_bug_is_one_line_too_and_debug_shows_where(monkeypatch, capsys):
    from vdbmold import cli

    def broken(args):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(cli, "cmd_info", broken)
    assert cli.main(["info", str(DEFAULT_MODEL)]) == 70
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1
    assert "internal error" in err and "ZeroDivisionError" in err and "--debug" in err
    assert cli.main(["--debug", "info", str(DEFAULT_MODEL)]) == 70
    err = capsys.readouterr().err
    assert "Traceback" in err and "in broken" in err


def _params(argv):
    from vdbmold import cli

    p = cli.design_params(cli.build_parser().parse_args(argv))
    return p, p["size"], p["units"]


def test_config_file_gives_any_parameter_and_options_override_it(tmp_path):
    f = tmp_path / "mold.toml"
    f.write_text(
        'resolution = 90\nsilicone-thickness = 11.5\nhull_split = "greedy"\ntilt_deg = 12.0\n'
        "membranes = false\nsize = 120.0\n"
    )
    base = ["design", str(DEFAULT_MODEL), "-o", str(tmp_path / "o"), "--config", str(f)]
    p, size, units = _params(base)
    assert (p["resolution"], p["silicone_thickness"], p["hull_split"], p["tilt_deg"], p["membranes"]) == (
        90,
        11.5,
        "greedy",
        12.0,
        False,
    )
    assert size == 120.0 and units is None and p["shell_thickness"] == 5.0  # not in the file: the default
    p, size, units = _params(base + ["--resolution", "50", "--hull-split", "region-grow", "--units", "cm"])
    assert (p["resolution"], p["hull_split"], p["silicone_thickness"]) == (50, "region-grow", 11.5)
    assert size is None and units == "cm"  # --units on the command line replaces the file's --size
    p, _, _ = _params(base + ["--voxel-size", "2"])
    assert p["voxel_size"] == 2.0 and p["resolution"] == 200  # the file's resolution gives way too
    p, _, _ = _params(["design", str(DEFAULT_MODEL), "-o", "x"])
    assert p["resolution"] == 200 and p["membranes"] is True  # no file: the defaults


def test_config_file_with_an_unknown_name_is_one_clear_error(tmp_path):
    f = tmp_path / "mold.toml"
    f.write_text("resolution = 40\nsilicon_thickness = 12\n")
    r = run_cli("design", DEFAULT_MODEL, "-o", tmp_path / "o", "--config", f)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "unknown parameter(s) silicon_thickness" in r.stderr and r.stderr.strip().count("\n") == 0
    f.write_text("resolution = 40\nsilicone-thickness = [12]\n")
    r = run_cli("design", DEFAULT_MODEL, "-o", tmp_path / "o", "--config", f)
    assert r.returncode == 2 and "single value" in r.stderr
    assert not (tmp_path / "o").exists()


def test_design_json_as_config_reproduces_the_design(tmp_path):
    f = tmp_path / "mold.toml"
    f.write_text('resolution = 36\nsilicone_thickness = 12.0\nhull-split = "greedy"\ndirections = 64\nparts = false\n')
    r = run_cli("design", DEFAULT_MODEL, "-o", tmp_path / "a", "--config", f, "--quiet")
    assert r.returncode == 0, r.stderr
    a = json.loads((tmp_path / "a" / "design.json").read_text())
    assert (a["parameters"]["resolution"], a["parameters"]["hull_split"], a["parameters"]["directions"]) == (
        36,
        "greedy",
        64,
    )
    r = run_cli("design", DEFAULT_MODEL, "-o", tmp_path / "b", "--config", tmp_path / "a" / "design.json", "--quiet")
    assert r.returncode == 0, r.stderr
    b = json.loads((tmp_path / "b" / "design.json").read_text())
    assert b["parameters"] == a["parameters"]
    for key in ("grid", "directions", "vents", "metrics", "release"):
        assert b[key] == a[key], key


class _Stream:
    def __init__(self, tty):
        self.tty, self.text = tty, ""

    def isatty(self):
        return self.tty

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_progress_shows_a_bar_on_a_terminal_only():
    from vdbmold.cli import Progress

    for tty in (True, False):
        s = _Stream(tty)
        with Progress(False, stream=s, total=4) as p:
            for i, stage in enumerate(("load", "grid", "solid", "parting")):
                p(stage, "start", None)
                if tty and stage == "grid":
                    p._bar.refresh()  # what rich's refresh thread draws a moment later
                    assert "25%" in s.text and "grid" in s.text  # the bar: a quarter done, grid running
                p(stage, "done", 0.5 * i)
        plain = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", s.text).replace("\r", "\n")
        lines = [ln.split() for ln in plain.splitlines() if ln.strip()]
        done = [["load", "0.00", "s"], ["grid", "0.50", "s"], ["solid", "1.00", "s"], ["parting", "1.50", "s"]]
        if tty:
            assert "\x1b[" in s.text  # drawn live, then taken down: the finished steps' lines stay
            assert [ln for ln in lines if ln in done] == done
        else:
            assert "%" not in s.text and "\x1b" not in s.text and "\r" not in s.text
            assert lines == done
    s = _Stream(True)
    with Progress(True, stream=s, total=4) as p:
        p("load", "start", None)
        p("load", "done", 1.0)
        p.message("hello")
    assert s.text == ""
