"""kernels/edt.py against scipy's exact transform, on tiny grids and edge cases."""

import numpy as np
import pytest
from scipy import ndimage

from vdbmold.kernels import edt


@pytest.mark.parametrize("shape", [(1, 1, 1), (3, 1, 5), (7, 6, 8), (20, 17, 13)])
@pytest.mark.parametrize("p", [0.02, 0.3, 0.9])
def test_distance_and_nearest_match_scipy(shape, p):
    rng = np.random.default_rng(sum(shape) + int(100 * p))
    m = rng.random(shape) > p  # the distance of each True voxel to the nearest False one
    m.flat[rng.integers(m.size)] = False  # at least one
    ref = ndimage.distance_transform_edt(m, sampling=0.5)
    d = edt.distance(m, 0.5)
    assert d.dtype == np.float32
    np.testing.assert_allclose(d, ref, rtol=1e-6, atol=1e-6)
    dn, near = edt.nearest(~m, 0.5)
    np.testing.assert_allclose(dn, ref, rtol=1e-6, atol=1e-6)
    # each voxel's feature is a seed, at that distance (ties: any of them)
    assert (~m).reshape(-1)[near.reshape(-1)].all()
    at = np.stack(np.unravel_index(near.reshape(-1), shape), axis=1)
    here = np.stack(np.unravel_index(np.arange(m.size), shape), axis=1)
    np.testing.assert_allclose(0.5 * np.linalg.norm(at - here, axis=1), ref.reshape(-1), rtol=1e-6, atol=1e-6)
    assert edt.nearest(~m, distances=False)[0] is None


def test_exact_distances_to_a_single_seed():
    m = np.ones((9, 10, 11), bool)
    m[2, 3, 4] = False
    i, j, k = np.indices(m.shape)
    np.testing.assert_allclose(edt.distance(m), np.sqrt((i - 2) ** 2 + (j - 3) ** 2 + (k - 4) ** 2), rtol=1e-7)
    assert (edt.nearest(~m)[1] == np.ravel_multi_index((2, 3, 4), m.shape)).all()


def test_no_seed_and_bad_input():
    assert np.isinf(edt.distance(np.ones((3, 4, 5), bool))).all()
    assert not edt.distance(np.zeros((3, 4, 5), bool)).any()
    with pytest.raises(ValueError, match="no seed"):
        edt.nearest(np.zeros((3, 4, 5), bool))
    with pytest.raises(ValueError, match="3-D"):
        edt.distance(np.ones((4, 5), bool))
