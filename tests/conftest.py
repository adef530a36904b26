import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VDBMOLD_SHARED", ROOT.parent / "shared"))
MESHES = SHARED / "data" / "meshes"
CATALOG = SHARED / "data" / "catalog.json"
DEFAULT_MODEL = ROOT / "data" / "trefoil_tube.stl"


def run_cli(*args):
    """`python -m vdbmold ARGS` as a user runs it (not a terminal): CompletedProcess, text."""
    return subprocess.run(
        [sys.executable, "-m", "vdbmold", *map(str, args)],
        capture_output=True,
        text=True,
        env=dict(os.environ),
        cwd=ROOT,
    )


@pytest.fixture(scope="session")
def default_design(tmp_path_factory):
    """`vdbmold design` of the default model at --resolution 64 (its report included):
    (folder, CompletedProcess). Tests that change the folder work on a copy."""
    out = tmp_path_factory.mktemp("d") / "trefoil"
    r = run_cli("design", DEFAULT_MODEL, "-o", out, "--resolution", "64")
    assert r.returncode == 0, r.stderr
    return out, r


def catalog():
    if not CATALOG.exists():
        return []
    return json.loads(CATALOG.read_text())


@pytest.fixture
def shared_meshes():
    if not MESHES.exists():
        pytest.skip(f"shared test meshes not found at {MESHES} (set VDBMOLD_SHARED)")
    return MESHES


@pytest.fixture
def box_mesh():
    """A 40 x 30 x 20 mm box centred at the origin, outward-oriented."""
    import trimesh

    m = trimesh.creation.box(extents=(40.0, 30.0, 20.0))
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
