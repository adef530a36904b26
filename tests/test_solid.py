"""phi_M against analytic signed distances on primitives."""

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from vdbmold.analysis.solid import extend_distance, solidify
from vdbmold.errors import StageError
from vdbmold.grid import Grid, grid_for_bounds
from vdbmold.kernels.ray_winding import seeds_near_sign_change
from vdbmold.synthetic import shapes


def _errors(sdf, exact, h):
    err = np.abs(sdf - exact)
    near = np.abs(exact) < 1.0 * h
    return err.max() / h, err[near].max() / h


@pytest.mark.parametrize("h", [2.0, 1.25])
def test_sphere_sdf_is_accurate_through_the_whole_grid(h):
    m = trimesh.creation.icosphere(6, radius=30.0)
    g = grid_for_bounds(m.bounds, 20.0, voxel_size=h)
    sdf, rep = solidify(m.vertices, m.faces, g, clean=True)
    X, Y, Z = g.centers()
    exact = np.sqrt(X**2 + Y**2 + Z**2) - 30.0
    worst, near = _errors(sdf, exact, h)
    assert worst < 0.4, worst  # a fraction of a voxel everywhere, out to the grid border
    assert near < 0.02, near  # exact (faceting only) next to the surface
    assert np.all(((sdf < 0) == (exact < 0)) | (np.abs(exact) < 0.05 * h))
    assert abs(rep["volume_mm3"] / (4 / 3 * np.pi * 30**3) - 1) < 0.01


def test_torus_sdf_is_accurate():
    v, f = shapes.torus(35.0, 10.0, 192, 96)
    v = np.asfortranarray(v)  # layout must not matter (pyopenvdb reads raw buffers)
    g = grid_for_bounds(np.array([v.min(0), v.max(0)]), 18.0, voxel_size=1.5)
    sdf, _ = solidify(v, f, g, clean=True)
    X, Y, Z = g.centers()
    exact = np.sqrt((np.sqrt(X**2 + Y**2) - 35.0) ** 2 + Z**2) - 10.0
    worst, near = _errors(sdf, exact, 1.5)
    assert worst < 0.4, worst
    assert near < 0.03, near


def test_box_sdf_outside_is_exact_distance_to_box(box_mesh):
    v, f = box_mesh
    g = grid_for_bounds(np.array([v.min(0), v.max(0)]), 10.0, voxel_size=1.0)
    sdf, _ = solidify(v, f, g, clean=True)
    X, Y, Z = (np.broadcast_to(c, g.shape) for c in g.centers())
    q = np.stack([np.abs(X) - 20, np.abs(Y) - 15, np.abs(Z) - 10])
    exact = np.linalg.norm(np.maximum(q, 0), axis=0) + np.minimum(q.max(axis=0), 0)
    assert np.abs(sdf - exact).max() < 0.4


def test_extend_distance_needs_a_surface():
    g = Grid(1.0, (0.0, 0.0, 0.0), (8, 8, 8))
    band = np.full(g.shape, 3.0, np.float32)
    with pytest.raises(StageError):
        extend_distance(band, np.zeros(g.shape, bool), g)


def test_too_coarse_a_grid_is_refused_with_a_voxel_size():
    m = trimesh.creation.box(extents=(50.0, 50.0, 0.5))  # a 0.5 mm plate between voxel centres
    m.apply_translation((0.0, 0.0, 0.7))
    g = Grid(2.0, (-34.0, -34.0, -9.0), (35, 35, 10))  # centres at z = ..., -1, 1, ...
    with pytest.raises(StageError, match="--voxel-size"):
        solidify(m.vertices, m.faces, g, clean=True)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_extension_seeds_are_the_filters_of_the_sign(seed):
    """kernels.ray_winding.seeds_near_sign_change against scipy's 5^3 maximum and minimum filters of
    the sign (reflected at the grid's border) and the band threshold, on ragged random solids
    that touch the grid's border."""

    rng = np.random.default_rng(seed)
    inside = ndimage.gaussian_filter(rng.random((13, 11, 9)), 1.5) > 0.5
    inside[0, :, :4] = True
    mag = rng.random(inside.shape).astype(np.float32)
    u8 = inside.view(np.uint8)
    want = (ndimage.maximum_filter(u8, 5) != ndimage.minimum_filter(u8, 5)) & (mag < 0.6)
    got = seeds_near_sign_change(inside, mag, np.float32(0.6), 2)
    assert 0 < want.sum() < (mag < 0.6).sum()
    assert np.array_equal(got, want)
