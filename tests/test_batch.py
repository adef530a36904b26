"""`vdbmold batch`: many models locally in a process pool or on a Dask cluster; failures kept
apart, resumable, the summary as CSV and HTML (vdbmold/batch/)."""

import csv
import io
import json
import os
import re
import socket
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from vdbmold import config
from vdbmold.batch import runner
from vdbmold.batch.child import run_isolated
from vdbmold.batch.models import done_earlier, fingerprint
from vdbmold.batch.summary import folder_summary
from vdbmold.cli import main
from vdbmold.errors import InputError
from vdbmold.synthetic import shapes

#: Coarse and without the parts: each model takes a few seconds.
FAST = ["--resolution", "32", "--no-parts"]
FAST_PARAMS = {"resolution": 32, "parts": False}


def _rows(out):
    with open(out / "batch.csv", newline="") as f:
        return {r["model"]: r for r in csv.DictReader(f)}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A folder of two small good models (a ring, a U) and one file that is no mesh."""
    d = tmp_path_factory.mktemp("meshes")
    v, f = shapes.torus(major=30.0, minor=10.0, major_sections=48, minor_sections=24)
    shapes.write_stl(d / "ring.stl", v, f)
    v, f = shapes.u_shape(h=2.0)
    shapes.write_stl(d / "ushape.stl", v, f)
    (d / "broken.stl").write_text("this is not a mesh\n")
    (d / "notes.txt").write_text("not a mesh suffix: left out\n")
    return d


@pytest.fixture(scope="module")
def local_batch(inputs, tmp_path_factory):
    """`vdbmold batch` of the folder in 2 local processes: (OUT, CompletedProcess)."""
    out = tmp_path_factory.mktemp("batch") / "out"
    r = run_cli("batch", inputs, "-o", out, "--workers", "2", *FAST)
    return out, r


def test_failures_are_kept_apart_and_summarised(local_batch, inputs):
    out, r = local_batch
    assert r.returncode == 3, r.stderr
    assert "1 of 3 model(s) failed (broken)" in r.stderr and "Traceback" not in r.stderr
    # progress: a line as each model starts and as it ends
    for m in ("ring", "ushape", "broken"):
        assert re.search(rf"^  start +{m} ", r.stderr, re.M), r.stderr
    assert re.search(r"^  ok +ring ", r.stderr, re.M) and re.search(r"^  FAILED +broken ", r.stderr, re.M)
    rows = _rows(out)
    assert list(rows) == ["broken", "ring", "ushape"]  # the folder's meshes in name order; notes.txt left out
    assert [rows[m]["status"] for m in rows] == ["failed", "ok", "ok"]
    bad = rows["broken"]
    assert "broken.stl" in bad["error"] and bad["report"] == "" and bad["release_check"] == ""
    assert not (out / "broken").exists()  # a failed design leaves nothing behind
    for m in ("ring", "ushape"):
        row = rows[m]
        assert row["error"] == "" and row["release_check"] == "both balls" and row["parts"] == "0"
        assert float(row["seconds"]) > 0 and 50 < float(row["peak_memory_mb"]) < 4000
        assert row["report"] == f"{m}/report.html" and (out / row["report"]).is_file()
        doc = json.loads((out / m / "design.json").read_text())
        assert float(row["membrane_area_mm2"]) == pytest.approx(doc["metrics"]["membrane_area"], abs=0.06)
        assert row["input"] == str(inputs / f"{m}.stl")
    # the page: self-contained, each model's name linking its report relatively
    page = (out / "batch.html").read_text()
    links = re.findall(r'href="([^"]+)"', page)
    assert sorted(links) == ["ring/report.html", "ushape/report.html"]
    assert all((out / h).is_file() for h in links)
    assert "default-src 'none'" in page and not re.search(r"(src|href)=\"(https?:)?//", page)
    assert ">failed<" in page and "is not a readable STL" in page
    rec = json.loads((out / "batch.json").read_text())
    assert rec["models"]["ring"]["input"]["sha256"] == fingerprint(inputs / "ring.stl")["sha256"]
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_a_batch_model_is_the_plain_design(local_batch, inputs, tmp_path):
    out, _ = local_batch
    plain = tmp_path / "plain"
    r = run_cli("design", inputs / "ring.stl", "-o", plain, *FAST)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (out / "ring").iterdir()) == sorted(p.name for p in plain.iterdir())
    a, b = (json.loads((d / "design.json").read_text()) for d in (out / "ring", plain))
    assert a["parameters"] == b["parameters"] and a["grid"] == b["grid"]
    assert a["input"]["path"] == b["input"]["path"]
    assert a["escape"]["side_voxels"] == b["escape"]["side_voxels"]
    assert np.allclose(a["directions"]["parting"], b["directions"]["parting"], atol=1e-9)
    for key in ("parting_area", "membrane_area", "membrane_count", "cut_mesh_faces"):
        assert a["metrics"][key] == pytest.approx(b["metrics"][key], rel=1e-6), key
    for pa, pb in zip(a["metrics"]["pieces"], b["metrics"]["pieces"]):
        assert pa["betti"] == pb["betti"] and pa["volume"] == pytest.approx(pb["volume"], rel=1e-6)
    assert a["solid"]["volume_mm3"] == pytest.approx(b["solid"]["volume_mm3"], rel=1e-9)


def test_rerun_skips_what_was_done_and_force_redoes_it(local_batch, inputs, tmp_path):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(local_batch[0], out)  # the other tests keep the first run's folder as it was
    files = [out / m / n for m in ("ring", "ushape") for n in ("design.json", "report.html", "sides.vdb")]
    before = {f: f.stat().st_mtime_ns for f in files}
    r = run_cli("batch", inputs, "-o", out, "--workers", "2", *FAST)
    assert r.returncode == 3, r.stderr  # the broken one is tried again, and fails again
    assert re.search(r"^  skipped ring +done earlier", r.stderr, re.M)
    assert not re.search(r"^  start +(ring|ushape) ", r.stderr, re.M)
    assert {f: f.stat().st_mtime_ns for f in files} == before  # not redone
    rows = _rows(out)
    assert [(m, rows[m]["status"], rows[m]["note"]) for m in rows] == [
        ("broken", "failed", ""),
        ("ring", "skipped", "done earlier"),
        ("ushape", "skipped", "done earlier"),
    ]
    assert rows["ring"]["release_check"] == "both balls" and float(rows["ring"]["seconds"]) > 0
    page = (out / "batch.html").read_text()
    assert sorted(re.findall(r'href="([^"]+)"', page)) == ["ring/report.html", "ushape/report.html"]
    # a list file (comments, blank lines, paths relative to it) and --force: ring is designed again
    lst = tmp_path / "todo.txt"
    rel = os.path.relpath(inputs / "ring.stl", tmp_path)
    lst.write_text(f"# the ring only\n\n  {rel}\n")
    r = run_cli("batch", lst, "-o", out, "--workers", "1", "--force", *FAST)
    assert r.returncode == 0, r.stderr
    assert re.search(r"^  start +ring ", r.stderr, re.M) and "skipped" not in r.stderr.split("wrote")[0]
    assert (out / "ring" / "design.json").stat().st_mtime_ns > before[out / "ring" / "design.json"]
    assert (out / "ushape" / "design.json").stat().st_mtime_ns == before[out / "ushape" / "design.json"]
    assert {m: r["status"] for m, r in _rows(out).items()} == {"ring": "ok"}


def test_the_same_statuses_on_a_dask_cluster(local_batch, inputs, tmp_path):
    from dask.distributed import LocalCluster

    out, _ = local_batch
    stream = io.StringIO()
    with LocalCluster(n_workers=1, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
        res = runner.run(inputs, tmp_path / "d", FAST_PARAMS, scheduler=cluster.scheduler_address, stream=stream)
    local = _rows(out)
    dask_rows = {r["model"]: r for r in res["rows"]}
    assert list(dask_rows) == list(local)
    assert {m: r["status"] for m, r in dask_rows.items()} == {"broken": "failed", "ring": "ok", "ushape": "ok"}
    assert "broken.stl" in dask_rows["broken"]["error"]
    for m in ("ring", "ushape"):
        d = dask_rows[m]
        assert d["release_check"] == "both balls" and d["report"] == f"{m}/report.html"
        assert d["membrane_area_mm2"] == pytest.approx(float(local[m]["membrane_area_mm2"]), abs=0.06)
        assert d["peak_memory_mb"] > 50  # the child process that designed it
        a, b = (json.loads((o / m / "design.json").read_text())["metrics"] for o in (tmp_path / "d", out))
        assert a["parting_area"] == pytest.approx(b["parting_area"], rel=1e-6)
    log = stream.getvalue()
    assert all(re.search(rf"^  start +{m} ", log, re.M) for m in dask_rows), log
    assert _rows(tmp_path / "d") == {
        m: {k: ("" if v is None else str(v)) for k, v in r.items()} for m, r in dask_rows.items()
    }


def test_a_crashing_worker_process_fails_only_its_model(tmp_path):
    """A pool whose process dies breaks: the models that ran beside it are redone, each alone,
    and only the one that dies again is failed (with why); the rest get their own results."""
    import batch_tasks

    d = tmp_path / "in"
    d.mkdir()
    for m in ("crash", "a", "b"):
        (d / f"{m}.stl").write_text("no mesh\n")  # a and b fail fast, with load's own error
    stream = io.StringIO()
    res = runner.run(d, tmp_path / "out", FAST_PARAMS, workers=2, task=batch_tasks.crash_or_delay, stream=stream)
    rows = {r["model"]: r for r in res["rows"]}
    assert [rows[m]["status"] for m in ("a", "b", "crash")] == ["failed"] * 3
    assert "died" in rows["crash"]["error"] and "alone" in rows["crash"]["error"]
    for m in ("a", "b"):
        assert "is not a readable STL" in rows[m]["error"] and "died" not in rows[m]["error"]
    assert re.search(r"^  again +crash ", stream.getvalue(), re.M), stream.getvalue()


def test_a_model_past_the_timeout_is_stopped_and_leaves_nothing(tmp_path, monkeypatch, inputs):
    """--timeout: a model still designing is stopped (its half-written folder removed) and failed,
    with that said; the others are designed as usual."""
    import shutil

    import batch_tasks

    tests = str(Path(__file__).parent)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [tests, os.environ.get("PYTHONPATH")])))
    d = tmp_path / "in"
    d.mkdir()
    shutil.copy(inputs / "ring.stl", d / "ring.stl")
    shutil.copy(inputs / "ring.stl", d / "hang.stl")
    out = tmp_path / "out"
    res = runner.run(
        d, out, FAST_PARAMS, workers=2, timeout=20.0, task=batch_tasks.hang_or_design, stream=io.StringIO()
    )
    rows = {r["model"]: r for r in res["rows"]}
    assert rows["ring"]["status"] == "ok", rows["ring"]["error"]
    assert rows["hang"]["status"] == "failed" and "--timeout" in rows["hang"]["error"], rows["hang"]["error"]
    assert 20.0 <= float(rows["hang"]["seconds"]) < 20.0 + config.BATCH_STOP_GRACE_S + 10
    assert not (out / "hang").exists() and not list(out.glob(".hang.tmp-*"))
    with pytest.raises(InputError, match="--timeout"):
        runner.run(d, tmp_path / "out2", FAST_PARAMS, timeout=0)


def test_a_child_that_dies_is_reported(tmp_path, monkeypatch):
    """On Dask each model runs in a child process (run_isolated): its death is the model's failure."""
    tests = str(Path(__file__).parent)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [tests, os.environ.get("PYTHONPATH")])))
    job = {
        "model": "crash",
        "mesh": str(tmp_path / "x.stl"),
        "out": str(tmp_path / "x"),
        "params": FAST_PARAMS,
        "task": "batch_tasks:crash_or_delay",
    }
    res = run_isolated(job)
    assert res["status"] == "failed" and "died (exit status 7)" in res["error"]
    res = run_isolated(dict(job, model="x", task=None))  # the real run_model: a missing mesh
    assert res["status"] == "failed" and res["code"] == 2 and "x.stl" in res["error"]


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_bad_inputs_get_one_clear_line(tmp_path, capsys, monkeypatch, inputs):
    def err(*argv):
        code = main(["batch", *map(str, argv)])
        e = capsys.readouterr().err
        assert "Traceback" not in e and e.count("\n") == 1 and e.startswith("vdbmold: error: "), e
        return code, e.strip()

    out = tmp_path / "out"
    code, e = err(tmp_path / "nowhere", "-o", out)
    assert code == 2 and "nowhere does not exist" in e
    (tmp_path / "empty").mkdir()
    code, e = err(tmp_path / "empty", "-o", out)
    assert code == 2 and "holds no mesh file" in e
    (tmp_path / "list.txt").write_text("# nothing yet\n\n")
    code, e = err(tmp_path / "list.txt", "-o", out)
    assert code == 2 and "lists no mesh" in e
    code, e = err(inputs / "ring.stl", "-o", out)
    assert code == 2 and "is a mesh" in e and "vdbmold design" in e
    (tmp_path / "two.txt").write_text(f"{inputs / 'ring.stl'}\n{tmp_path / 'elsewhere' / 'ring.obj'}\n")
    code, e = err(tmp_path / "two.txt", "-o", out)
    assert code == 2 and "would both be designed into OUT/ring/" in e
    (tmp_path / "afile").write_text("x")
    code, e = err(inputs, "-o", tmp_path / "afile")
    assert code == 2 and "is not a folder" in e
    code, e = err(inputs, "-o", tmp_path / "afile" / "out")
    assert code == 2 and "choose another -o" in e
    code, e = err(inputs, "-o", tmp_path / "no" / "such" / "out")
    assert code == 2 and "does not exist" in e
    code, e = err(inputs, "-o", out, "--workers", "0")
    assert code == 2 and "--workers must be at least 1" in e
    code, e = err(inputs, "-o", out, "--resolution", "3")
    assert code == 2 and "resolution" in e
    code, e = err(inputs, "-o", out, "--scheduler", "not an address")
    assert code == 2 and "tcp://HOST:PORT" in e
    with pytest.raises(SystemExit) as exc:  # argparse: one or the other
        main(["batch", str(inputs), "-o", str(out), "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"])
    assert exc.value.code == 2 and "--scheduler: not allowed with argument --workers" in capsys.readouterr().err
    # a scheduler that is not there: a few seconds, then the address in one line
    monkeypatch.setattr(config, "BATCH_SCHEDULER_TIMEOUT_S", 1.0)
    addr = f"tcp://127.0.0.1:{_free_port()}"
    code, e = err(inputs, "-o", out, "--scheduler", addr, *FAST)
    assert code == 1 and f"cannot reach the Dask scheduler at {addr} within 1 s" in e
    assert not out.exists()  # nothing made for a batch that could not start


def test_summary_of_a_design_json_and_what_counts_as_done(tmp_path):
    """folder_summary reads the release check, membrane area and parts from design.json;
    done_earlier needs an ok record of the same input and parameters and the folder's report."""
    f = tmp_path / "m"
    f.mkdir()
    doc = {
        "parameters": {"resolution": 32},
        "metrics": {
            "membrane_area": 123.456,
            "pieces": [{"side": 1, "betti": [1, 0, 0]}, {"side": 2, "betti": [1, 1, 0]}],
        },
        "parts": {"silicone_1": {}, "silicone_2": {}, "shell_1": {}},
    }
    (f / "design.json").write_text(json.dumps(doc))
    s = folder_summary(f)
    assert s == {
        "release_check": "not balls: piece 2 Betti (1, 1, 0)",
        "membrane_area_mm2": 123.5,
        "parts": 3,
        "report": False,
    }
    doc["metrics"]["pieces"][1]["betti"] = [1, 0, 0]
    (f / "design.json").write_text(json.dumps(doc))
    assert folder_summary(f)["release_check"] == "both balls"
    assert folder_summary(tmp_path / "none") == {}
    mesh = tmp_path / "m.stl"
    mesh.write_text("x")
    fp = fingerprint(mesh)
    entry = {"status": "ok", "input": fp, "parameters": {"resolution": 32}}
    assert not done_earlier(tmp_path, "m", entry, fp, {"resolution": 32})  # no report.html yet
    (f / "report.html").write_text("<html></html>")
    assert done_earlier(tmp_path, "m", entry, fp, {"resolution": 32})
    assert not done_earlier(tmp_path, "m", entry, fp, {"resolution": 40})
    assert not done_earlier(tmp_path, "m", dict(entry, status="failed"), fp, {"resolution": 32})
    mesh.write_text("y")
    assert not done_earlier(tmp_path, "m", entry, fingerprint(mesh), {"resolution": 32})
