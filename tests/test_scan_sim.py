"""The synthetic scanner (synthetic/scan_sim.py) delivers what a scanner would, deterministically."""

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from vdbmold.analysis.parting import sample_surface
from vdbmold.io import load
from vdbmold.kernels.fast_winding import WindingTree
from vdbmold.synthetic import scan_sim, shapes


def test_range_scans_are_open_overlapping_patches_seen_from_above():
    v, f = shapes.critter(h=2.0)
    sv, sf, patch = scan_sim.range_scans(v, f, scans=6, triangles=3000, stray=5, seed=3)
    again = scan_sim.range_scans(v, f, scans=6, triangles=3000, stray=5, seed=3)
    assert np.array_equal(sv, again[0]) and np.array_equal(sf, again[1])
    assert set(np.unique(patch)) == {-1, 0, 1, 2, 3, 4, 5}
    r = load.diagnose(sv, sf)
    assert not r.closed and r.boundary_loops >= 6 and r.components >= 6
    for p in range(6):
        assert 0.4 * 3000 < (patch == p).sum() < 3 * 3000
    # every scan sees the model from above the table: its triangles face up or sideways
    tri = sv[sf[patch >= 0]]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    assert np.mean(nrm[:, 2] < -0.98) < 0.005  # (nothing looks straight down: the base is never seen)
    assert np.all(scan_sim.scanner_directions(12)[:, 2] < 0)  # looking down, never up
    # the patches lie on the model, a fraction of a millimetre off (noise and misalignment)
    d, _ = cKDTree(sample_surface(v, f, 400000)[0]).query(tri.mean(axis=1)[::20])
    assert np.median(d) < 0.5 and np.percentile(d, 99) < 2.0
    # the stray triangles lie inside
    strays = sv[sf[patch == -1]].mean(axis=1)
    assert len(strays) >= 5 and np.all(WindingTree(v, f)(strays) > 0.5)


def test_remove_base_leaves_a_ragged_open_bottom():
    v, f = shapes.vessel(h=2.0)
    bv, bf = scan_sim.remove_base(v, f)
    r = load.diagnose(bv, bf)
    assert not r.closed and r.boundary_loops > 5
    assert abs(bv[:, 2].min() - v[:, 2].min()) < 1.0  # the rim is at the table
    assert r.extents[2] > 0.95 * np.ptp(v[:, 2])


def test_generated_models_are_closed():
    for v, f in (shapes.vessel(h=2.0), shapes.critter(h=2.0)):
        r = load.diagnose(v, f)
        assert r.closed and r.winding_consistent and r.genus == 0 and r.degenerate_faces == 0
        assert trimesh.Trimesh(v, f).volume > 0
