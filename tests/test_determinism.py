"""Same input, same parameters, same seed: the same files, whatever the number of threads.

The default model is designed twice, in separate processes: once with every thread pool at one
thread (numba's, OpenBLAS's, OpenMP's, and the process pinned to one processor, which is what
sizes OpenVDB's TBB pool) and once at two. Every file of the two design folders is compared,
byte for byte, except
- design.json, compared as JSON without the keys that measure the run rather than the design
  (VOLATILE_KEYS, nothing else);
- zip containers (.3mf, .zip), whose members carry the time they were written: compared member
  by member, by name and content.
A new output file is covered as soon as the design folder holds it.
"""

import json
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = ROOT / "data" / "trefoil_tube.stl"
RESOLUTION = 72

#: design.json keys (top level) that legitimately differ between two runs of one design
VOLATILE_KEYS = ("timings", "parts_timings", "peak_memory_mb")
#: report.html marks the figures of the run (seconds, memory) so; they are left out of the comparison
RUN_FIGURE = re.compile(rb'<span class="run">.*?</span>')
ZIP_SUFFIXES = (".3mf", ".zip")


def _design(out, threads):
    env = dict(os.environ)
    for var in ("NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = str(threads)
    pin = None
    if threads == 1 and hasattr(os, "sched_setaffinity"):
        cpu = min(os.sched_getaffinity(0))

        def pin():
            os.sched_setaffinity(0, {cpu})

    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "vdbmold",
            "design",
            str(DEFAULT_MODEL),
            "-o",
            str(out),
            "--resolution",
            str(RESOLUTION),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        preexec_fn=pin,
    )
    assert r.returncode == 0, r.stderr
    return out


def _files(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def _design_json(path):
    doc = json.loads(path.read_text())
    for key in VOLATILE_KEYS:
        doc.pop(key, None)
    return doc


def _zip_content(path):
    with zipfile.ZipFile(path) as z:
        return [(info.filename, z.read(info)) for info in z.infolist()]


def _same(a, b, rel):
    if rel == "design.json":
        return _design_json(a) == _design_json(b)
    if a.suffix.lower() in ZIP_SUFFIXES:
        return _zip_content(a) == _zip_content(b)
    if rel == "report.html":
        return RUN_FIGURE.sub(b"", a.read_bytes()) == RUN_FIGURE.sub(b"", b.read_bytes())
    return a.read_bytes() == b.read_bytes()


def test_the_same_design_gives_the_same_files_with_one_or_two_threads(tmp_path):
    one = _design(tmp_path / "one_thread", 1)
    two = _design(tmp_path / "two_threads", 2)
    names = _files(one)
    assert names == _files(two)
    assert {"design.json", "sides.vdb", "object_sdf.vdb", "membranes.ply", "sides.png"} <= set(names)
    assert [rel for rel in names if not _same(one / rel, two / rel, rel)] == []
    # the keys left out are really the only ones of the run: the design's own are all there
    doc = json.loads((one / "design.json").read_text())
    assert set(VOLATILE_KEYS) <= set(doc) and {"metrics", "directions", "versions", "release"} <= set(doc)
