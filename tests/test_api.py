"""The Python API (vdbmold/api.py): the README's lines run as they stand, and each function
answers bad input with InputError, as its command does."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from vdbmold import api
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
