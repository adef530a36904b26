"""Bad input, damaged files and accidents, as a user meets them: each is answered with one error
line naming the problem (exit 2, or 3 where a stage finds no solution), no traceback, within 10 s,
and nothing left behind beside the output folder it names."""

import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vdbmold import cli

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = ROOT / "data" / "trefoil_tube.stl"

TRI = "v 0 0 0\nv 30 0 0\nv 0 30 0\nv 0 0 30\n"


def _binary_stl(tri: np.ndarray, count: int | None = None) -> bytes:
    rec = np.zeros(len(tri), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = tri
    return b"x" * 80 + struct.pack("<I", len(tri) if count is None else count) + rec.tobytes()


def _cube(side: float) -> np.ndarray:
    v = np.array([[x, y, z] for x in (0, side) for y in (0, side) for z in (0, side)], float)
    f = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6], [0, 2, 6],
         [0, 6, 4], [1, 5, 7], [1, 7, 3]]  # fmt: skip
    return v[np.array(f)]


def _files(d: Path) -> dict:
    """The bad inputs, written into `d`: {name: path}."""
    good = DEFAULT_MODEL.read_bytes()
    files = {
        "empty.stl": b"",
        "nan.obj": (TRI + "v nan 0 0\nf 1 2 3\nf 1 2 5\n").encode(),
        "inf.obj": (TRI + "v inf 0 0\nf 1 2 3\nf 1 2 5\n").encode(),
        "flat.obj": b"v 0 0 0\nv 30 0 0\nv 30 30 0\nv 0 30 0\nf 1 2 3\nf 1 3 4\n",
        "one_triangle.obj": b"v 0 0 0\nv 30 0 0\nv 0 30 0\nf 1 2 3\n",
        "bad_index.obj": (TRI + "f 1 2 9\n").encode(),
        "points.ply": b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        b"property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n",
        "garbage.glb": os.urandom(3000),
        "page.obj": b"<!doctype html><html><body><h1>404 Not Found</h1></body></html>\n",
        "binary.obj": bytes(range(256)) * 20,
        "truncated.stl": good[: len(good) // 2],
        "random.stl": np.random.default_rng(1).bytes(5000),
        "huge_header.stl": good[:80] + struct.pack("<I", 10**9) + good[84:2084],
        "bad_ascii.stl": b"solid x\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0\n",
        "giant_cube.stl": _binary_stl(_cube(3e10)),
        "tiny_cube.stl": _binary_stl(_cube(3e-8)),
        "bad.toml": b"resolution = = 3\n",
        "misspelt.toml": b"silicon_thickness = 12\n",
    }
    out = {}
    for name, data in files.items():
        (d / name).write_bytes(data)
        out[name] = d / name
    (d / "a_folder").mkdir()
    out["a_folder"] = d / "a_folder"
    (d / "not_empty").mkdir()
    (d / "not_empty" / "keep.txt").write_text("mine")
    (d / "a_file").write_text("mine")
    out.update(not_empty=d / "not_empty", a_file=d / "a_file")
    return out


def _cases(f: dict, out: Path) -> list:
    m = str(DEFAULT_MODEL)
    design = ["design", "--resolution", "24"]
    cases = [(f"mesh {n}", [*design, str(f[n]), "-o", str(out)], str(f[n])) for n in (
        "empty.stl", "nan.obj", "inf.obj", "flat.obj", "one_triangle.obj", "bad_index.obj", "points.ply",
        "garbage.glb", "page.obj", "binary.obj", "truncated.stl", "random.stl", "huge_header.stl", "bad_ascii.stl",
        "a_folder",
    )]  # fmt: skip
    cases += [
        ("giant cube", [*design, str(f["giant_cube.stl"]), "-o", str(out)], "more than 5 m"),
        ("tiny cube", [*design, str(f["tiny_cube.stl"]), "-o", str(out)], "less than 1 mm"),
        ("150 m knot", [*design, m, "-o", str(out), "--units", "m"], "more than 5 m"),
        ("bad TOML", [*design, m, "-o", str(out), "--config", str(f["bad.toml"])], "not valid TOML"),
        ("misspelt TOML", [*design, m, "-o", str(out), "--config", str(f["misspelt.toml"])], "silicon_thickness"),
        ("unknown flag", [*design, m, "-o", str(out), "--frobnicate"], "unrecognized arguments"),
        ("not empty", [*design, m, "-o", str(f["not_empty"])], "not empty"),
        ("-o a file", [*design, m, "-o", str(f["a_file"])], "not a folder"),
        ("check a folder", ["check", str(f["a_folder"])], "missing"),
        ("report a folder", ["report", str(f["a_folder"])], "not a design folder"),
        ("info a folder", ["info", str(f["a_folder"])], "is a folder"),
        ("impossible voxel", ["design", m, "-o", str(out), "--voxel-size", "0.001"], "voxel"),
    ]
    for bad in ("0", "nan", "inf", "-5"):
        cases.append((f"--size {bad}", [*design, m, "-o", str(out), "--size", bad], "size"))
        cases.append((f"--voxel-size {bad}", ["design", m, "-o", str(out), "--voxel-size", bad], "voxel"))
    return cases


def test_every_bad_input_is_one_line_exit_2_in_seconds_and_leaves_nothing(tmp_path, capsys):
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    files = _files(inputs)
    work = tmp_path / "work"
    work.mkdir()
    out = work / "mold"
    for name, argv, says in _cases(files, out):
        t0 = time.perf_counter()
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse's own refusal (usage, then one error line)
            code = exc.code
        seconds = time.perf_counter() - t0
        err = capsys.readouterr().err
        errors = [ln for ln in err.splitlines() if "error:" in ln]
        assert code in (2, 3), (name, code, err)
        assert "Traceback" not in err and len(errors) == 1, (name, err)
        assert says.lower() in errors[0].lower(), (name, errors[0])
        assert seconds < 10, (name, seconds)
        assert sorted(p.name for p in work.iterdir()) == [], (name, list(work.iterdir()))
    assert (inputs / "not_empty" / "keep.txt").read_text() == "mine" and (inputs / "a_file").read_text() == "mine"


def test_a_damaged_stl_says_what_is_wrong_with_it(tmp_path):
    files = _files(tmp_path)
    r = subprocess.run(
        [sys.executable, "-m", "vdbmold", "info", str(files["truncated.stl"])], capture_output=True, text=True
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr and r.stderr.count("\n") == 1
    assert "truncated: the header says 9600 triangles (480084 bytes), the file holds 240042 bytes" in r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "vdbmold", "info", str(files["huge_header.stl"])], capture_output=True, text=True
    )
    assert "the header says 1000000000 triangles" in r.stderr and "charset" not in r.stderr


@pytest.mark.parametrize("size", [3e10, 3e-8])
def test_an_absurd_size_is_refused_but_size_wins(size, tmp_path):
    from vdbmold.io import load

    p = tmp_path / "cube.stl"
    p.write_bytes(_binary_stl(_cube(size)))
    with pytest.raises(Exception, match="probably in other units"):
        load.load(p)
    m = load.load(p, size=100.0)
    assert np.ptp(m.vertices, axis=0).max() == pytest.approx(100.0)
    info = load.load(p, strict=False)
    assert "probably in other units" in info.refusal


def test_two_designs_into_one_new_folder_one_wins_the_other_is_refused_at_once(tmp_path):
    out = tmp_path / "mold"
    cmd = [sys.executable, "-m", "vdbmold", "design", str(DEFAULT_MODEL), "-o", str(out), "--resolution", "24"]
    cmd += ["--no-parts", "--quiet"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    t0 = time.perf_counter()
    ends = {}
    while len(ends) < 2:
        for i, p in enumerate(procs):
            if i not in ends and p.poll() is not None:
                ends[i] = (p.returncode, time.perf_counter() - t0, p.stderr.read())
        time.sleep(0.05)
    (win, win_s, _), (lose, lose_s, err) = sorted(ends.values())
    assert (win, lose) == (0, 2), ends
    assert "is being written by process" in err and err.count("error:") == 1
    assert lose_s < win_s  # refused at once, not after designing
    assert (out / "design.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mold"]  # no lock, no temporary folder left


def test_a_stale_lock_is_taken_over_and_its_leftovers_removed(tmp_path):
    from vdbmold.io import atomic

    out = tmp_path / "mold"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    lock = atomic.lock_path(out)
    lock.write_text(f'{{"pid": {int(dead.stdout)}, "host": "{os.uname().nodename}"}}')
    (tmp_path / ".mold.tmp-abc123").mkdir()  # what a killed run leaves
    with atomic.folder_lock(out):
        assert lock.is_file() and not (tmp_path / ".mold.tmp-abc123").exists()
        with pytest.raises(Exception, match="is being written by process"), atomic.folder_lock(out):
            pass  # a second writer, now
        out.mkdir()
        with pytest.raises(Exception, match="is being written by process"):  # and a reader
            atomic.ensure_not_written(out)
    assert not lock.exists()
    atomic.ensure_not_written(out)


def test_check_and_report_refuse_a_folder_being_written(default_design, tmp_path):
    from vdbmold.io import atomic

    folder, _ = default_design
    with atomic.folder_lock(folder):  # this process, alive, writing it
        assert cli.main(["check", str(folder)]) == 2
        assert cli.main(["report", str(folder)]) == 2
