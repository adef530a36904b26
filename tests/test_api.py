"""The Python API (vdbmold/api.py): the README's lines run as they stand, and each function
answers bad input with InputError, as its command does."""

import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from vdbmold import api, params
from vdbmold.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


def _readme_python():
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert len(blocks) == 1, "the README shows the API in one python block"
    return blocks[0]


def test_the_readme_api_lines_run_and_print_what_their_comments_say(tmp_path):
    code = _readme_python()
    (tmp_path / "data").symlink_to(ROOT / "data")  # the lines use the repository's relative paths
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=dict(os.environ))
    assert r.returncode == 0, r.stderr
    said = [line.partition("#")[2].strip() for line in code.splitlines() if line.startswith("print(")]
    assert r.stdout.split("\n")[: len(said)] == said
    assert (tmp_path / "trefoil_mold" / "design.json").is_file()


def test_bad_input_is_an_input_error(tmp_path):
    missing = tmp_path / "none.stl"
    with pytest.raises(InputError):
        api.info(missing)
    with pytest.raises(InputError):
        api.design(missing, tmp_path / "out", {"resolution": 3})
    with pytest.raises(InputError, match="not a design folder"):
        api.report(tmp_path)
    with pytest.raises(InputError, match=r"sides\.vdb is missing"):
        api.check(tmp_path)
    with pytest.raises(InputError, match="--samples must be at least 1000"):
        api.compare(ROOT / "data" / "trefoil_tube.stl", tmp_path / "c", samples=10)
    with pytest.raises(InputError, match="unknown parameter"):
        api.info(ROOT / "data" / "trefoil_tube.stl", {"silicon_thickness": 3})
    assert not (tmp_path / "out").exists()


def test_info_says_what_design_would_do():
    i = api.info(ROOT / "data" / "trefoil_tube.stl", {"resolution": 48})
    assert i.closed and i.verdict == "go ahead" and i.solid["volume_mm3"] > 0
    assert i.memory["peak_mb"] > 0 and i.grid.shape[0] > 8


@pytest.mark.slow
def test_selftest_designs_every_model_and_leaves_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # the selftest's temporary folder goes here
    seen = []
    steps = api.selftest(progress=seen.append)
    assert [st.what for st in steps] == [what for what, _, _ in api.SELFTEST] and seen == steps
    assert all(st.ok for st in steps), [st.detail for st in steps if not st.ok]
    assert list(tmp_path.iterdir()) == []


def test_the_selftest_covers_what_setup_promises():
    """The selftest designs (tools/setup.sh compiles the kernels with them): the exact and the voxel
    path with every part, and --refine; their parameters are valid ones."""
    kinds = {kind for _, kind, _ in api.SELFTEST}
    assert kinds == {"knot", "scan"}
    for _, _, p in api.SELFTEST:
        params.validate(p)
    assert any(p.get("refine", 1) > 1 for _, _, p in api.SELFTEST)
    assert any(p.get("parts", True) for _, kind, p in api.SELFTEST if kind == "scan")
    assert 'vdbmold" selftest' in (ROOT / "tools" / "setup.sh").read_text()
