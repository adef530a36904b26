"""Pouring: air traps by persistent homology, with known answers."""

import numpy as np
import pytest
import trimesh
from scipy import ndimage
from skimage import measure

from vdbmold import geometry
from vdbmold.analysis import pouring
from vdbmold.errors import InputError
from vdbmold.grid import Grid
from vdbmold.kernels.persistence import sweep_pairs
from vdbmold.synthetic import shapes


def _n_pockets(v, f, up, tilt=10.0):
    p, _ = pouring.pockets(pouring.surface(v, f), up, tilt)
    return len(p)


@pytest.mark.parametrize("k", [3, 5])
def test_crown_prongs_up_trap_air_in_all_but_one(k):
    v, f = shapes.crown(prongs=k)
    assert _n_pockets(v, f, [0, 0, 1]) == k - 1
    assert _n_pockets(v, f, [0, 0, -1]) == 0  # prongs down: nothing traps air


def test_u_shape_upright_traps_one_pocket_lying_none():
    v, f = shapes.u_shape()
    assert _n_pockets(v, f, [0, 0, 1]) == 1
    assert _n_pockets(v, f, [0, 1, 0]) == 0  # on its side
    assert _n_pockets(v, f, [0, 0, -1]) == 0


def test_sphere_traps_nothing_in_any_direction():
    m = trimesh.creation.icosphere(4, radius=30.0)
    s = pouring.surface(m.vertices, m.faces)
    sc, cnt = pouring.scores(s, geometry.candidate_directions(60), 10.0)
    assert sc.max() == 0 and cnt.max() == 0


def test_tilting_drains_shallow_pockets():
    # a slab whose top is a gentle wave: crests 2 mm above the troughs, 20 mm away from them
    # (tan(10 deg) x 20 mm = 3.5 mm > 2 mm): a tilt of 10 degrees drains them, 1 degree does not
    def sdf(X, Y, Z):
        top = 20.0 + 1.0 * np.cos(2 * np.pi * X / 40.0)
        return np.maximum(np.maximum(np.abs(X) - 59.0, np.abs(Y) - 15.0), np.maximum(-Z, Z - top))

    v, f = shapes.implicit_mesh(sdf, (-60, -16, 0), (60, 16, 22), 0.5)
    assert _n_pockets(v, f, [0, 0, 1], tilt=1.0) == 2  # three crests: two trap air
    assert _n_pockets(v, f, [0, 0, 1], tilt=10.0) == 0
    # the prongs of a crown are deep, narrow pockets: no tilt of 10 degrees drains them
    v, f = shapes.crown(prongs=3, prong_height=3.0)
    assert _n_pockets(v, f, [0, 0, 1], tilt=10.0) == 2


def test_union_find_pairs_equal_gudhi_pairs():
    rng = np.random.default_rng(4)
    m = trimesh.creation.icosphere(3, radius=20.0)
    v = m.vertices * (1 + 0.05 * rng.standard_normal((len(m.vertices), 1)))  # many maxima
    s = pouring.surface(v, m.faces)
    for g in geometry.candidate_directions(8):
        ours, _, _ = sweep_pairs(s.points @ g, s.area, s.indptr, s.indices)
        theirs = pouring.gudhi_pairs(s, g)
        assert len(ours) >= 5
        assert {tuple(p) for p in ours.tolist()} == {tuple(p) for p in theirs.tolist()}


def test_score_does_not_depend_much_on_the_triangle_count():
    v, f = shapes.crown(prongs=5, h=0.5)
    fine = pouring.surface(v, f)
    coarse = pouring.surface(*pouring.decimate(v, f, 3000))
    a, _ = pouring.scores(fine, np.array([[0.0, 0.0, 1.0]]), 10.0)
    b, _ = pouring.scores(coarse, np.array([[0.0, 0.0, 1.0]]), 10.0)
    assert len(coarse.points) < 0.5 * len(fine.points)
    assert a[0] > 0 and abs(b[0] / a[0] - 1) < 0.05


@pytest.mark.parametrize("high", [50, 2**40])
def test_unique_rows_is_numpys_unique_over_rows(high):
    rng = np.random.default_rng(int(np.log2(high)))
    rows = rng.integers(0, high, size=(3000, 3))
    rows[1000:2000] = rows[:1000]  # repeated rows
    for kw in ({"return_inverse": True, "return_counts": True}, {"return_index": True}):
        got = geometry.unique_rows(rows, **kw)
        want = np.unique(rows, axis=0, **kw)[1:]
        assert all(np.array_equal(np.ravel(a), np.ravel(b)) for a, b in zip(got[1:], want))
        # the first output is np.unique's own (keys here): one per unique row, in their order
        assert len(got[0]) == len(np.unique(rows, axis=0))


def test_best_directions_for_the_crown_put_the_prongs_down():
    v, f = shapes.crown(prongs=5)
    surf = pouring.surface(v, f)
    res = pouring.best_directions(surf, [], 10.0, 64)
    assert res["resin_unconstrained"]["score"] == 0 and res["resin"]["score"] == 0
    up = pouring.scores(surf, np.array([[0.0, 0.0, 1.0]]), 10.0)[0][0]
    assert up > 0  # prongs up would trap air


def test_bad_input():
    with pytest.raises(InputError):
        pouring.surface(np.zeros((3, 2)), np.zeros((1, 3), int))


@pytest.mark.parametrize("k", [3, 5])
def test_gudhi_pockets_equal_the_sweep_pockets(k):
    v, f = shapes.crown(prongs=k)
    s = pouring.surface(v, f)
    a, top_a = pouring.pockets(s, [0, 0, 1], 10.0)
    b, top_b = pouring.gudhi_pockets(s, [0, 0, 1], 10.0)
    assert len(a) == len(b) == k - 1
    # flat prong tops: which of the equally high vertices is "the" maximum is a tie-break
    assert np.allclose(sorted(p["position"][2] for p in a), sorted(p["position"][2] for p in b))
    assert np.allclose(sorted(p["area"] for p in a), sorted(p["area"] for p in b), rtol=0.05)


def test_piece_surface_over_its_box_is_the_whole_grids_surface():
    f = ndimage.gaussian_filter(np.random.default_rng(1).normal(size=(40, 36, 44)), 3)
    side = np.where(f > 0.02, 1, np.where(f < -0.02, 2, 0)).astype(np.int8)
    side[:, :, :3] = 0
    side[5:20, 5:20, :2] = 1  # piece 1 touches the grid's border, piece 2 does not
    g = Grid(0.5, (1.0, 2.0, 3.0), side.shape)
    for s in (1, 2):
        mask = ndimage.gaussian_filter((side == s).astype(np.float32), 0.7)
        v, faces, _, _ = measure.marching_cubes(mask, 0.5, spacing=(0.5,) * 3)
        pv, pf = pouring.piece_surface(side, s, g)
        np.testing.assert_allclose(pv, v + np.asarray(g.origin), atol=1e-5)
        np.testing.assert_array_equal(pf, faces)
    with pytest.raises(ValueError, match="no voxel"):
        pouring.piece_surface(side, 3, g)
