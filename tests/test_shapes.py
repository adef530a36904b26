import hashlib
from pathlib import Path

import numpy as np
import trimesh

from vdbmold import load, shapes

ROOT = Path(__file__).resolve().parents[1]


def test_shipped_default_model_is_what_the_generator_makes(tmp_path):
    v, f = shapes.torus_knot_tube(2, 3, size=150.0)
    shapes.write_stl(tmp_path / "k.stl", v, f)
    shipped = ROOT / "data" / "trefoil_tube.stl"
    assert hashlib.sha256(shipped.read_bytes()).digest() == hashlib.sha256((tmp_path / "k.stl").read_bytes()).digest()


def test_default_model_is_a_closed_knotted_tube():
    v, f = shapes.torus_knot_tube(2, 3, size=150.0)
    r = load.diagnose(v, f)
    assert r.closed and r.genus == 1 and r.components == 1 and r.winding_consistent
    assert np.isclose(max(r.extents), 150.0)
    assert trimesh.Trimesh(v, f).volume > 0
