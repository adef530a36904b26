import json
import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VDBMOLD_SHARED", ROOT.parent / "shared"))
MESHES = SHARED / "data" / "meshes"
CATALOG = SHARED / "data" / "catalog.json"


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
