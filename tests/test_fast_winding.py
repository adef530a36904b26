"""Fast generalized winding numbers (analysis/winding.py, kernels/fast_winding.py) against naive code and
against what they must be on closed, open and overlapping surfaces."""

import numpy as np
import pytest
import trimesh
from naive import bbox_voxels, generalized_winding_number, splat

from vdbmold.analysis import winding
from vdbmold.grid import Grid, grid_for_bounds
from vdbmold.io.repair import outward_flips
from vdbmold.kernels.fast_winding import WindingTree, mark_near, splat_area_vectors


def _soup(seed=0, n=60):
    rng = np.random.default_rng(seed)
    m = trimesh.creation.icosphere(2, radius=10.0)
    keep = rng.random(len(m.faces)) < 0.8  # an open, holey sphere
    extra = rng.normal(0, 6, (n, 3, 3))  # and a loose soup of random triangles
    v = np.concatenate([m.vertices, extra.reshape(-1, 3)])
    f = np.concatenate([m.faces[keep], len(m.vertices) + np.arange(3 * n).reshape(-1, 3)])
    return v, f, rng.uniform(0.2, 1.5, len(f))


def test_exact_sum_and_tree_match_the_naive_winding_number():
    v, f, w = _soup()
    pts = np.random.default_rng(1).normal(0, 12, (200, 3))
    naive = np.array(
        [
            np.sum(w * np.array([generalized_winding_number(p[None], v[f][i : i + 1])[0] for i in range(len(f))]))
            for p in pts[:20]
        ]
    )
    tree = WindingTree(v, f, w)
    assert np.allclose(tree.exact(pts[:20]), naive, atol=1e-9)
    # the Barnes-Hut sum: exact when no cluster is expanded, close with the default expansion
    exact = tree.exact(pts)
    far = WindingTree(v, f, w, beta=1e6)
    assert np.allclose(far(pts), exact, atol=1e-9)
    assert np.abs(tree(pts) - exact).max() < 0.02


def test_tree_is_exact_on_a_closed_mesh_far_and_near():
    m = trimesh.creation.icosphere(4, radius=20.0)
    tree = WindingTree(m.vertices, m.faces)
    rng = np.random.default_rng(0)
    d = rng.normal(size=(400, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    r = rng.uniform(0.0, 60.0, 400)
    r = r[np.abs(r - 20.0) > 0.5]
    err = np.abs(tree(d[: len(r)] * r[:, None]) - (r < 20.0))
    assert err.max() < 0.06 and np.median(err) < 0.005  # the default expansion (Barill et al.: beta 2)
    err = np.abs(WindingTree(m.vertices, m.faces, beta=4.0)(d[: len(r)] * r[:, None]) - (r < 20.0))
    assert err.max() < 0.015 and np.median(err) < 0.001


def test_tree_nodes_hold_their_triangles():
    v, f, w = _soup(2)
    tree = WindingTree(v, f, w)
    start, end, left, right, centre, normal, moment, radius = tree.nodes
    av = 0.5 * np.cross(tree.tri[:, 1] - tree.tri[:, 0], tree.tri[:, 2] - tree.tri[:, 0]) * tree.weight[:, None]
    for i in range(0, len(start), 7):
        s, e = start[i], end[i]
        assert np.allclose(normal[i], av[s:e].sum(axis=0))
        assert np.linalg.norm(tree.tri[s:e] - centre[i], axis=2).max() <= radius[i] * (1 + 1e-9)
        if left[i] >= 0:
            assert start[left[i]] == s and end[right[i]] == e and end[left[i]] == start[right[i]]


def test_splat_and_near_marks_match_naive_code():
    v, f, w = _soup(3, n=10)
    g = Grid(1.7, (-14.0, -13.0, -12.5), (17, 16, 16))
    tri = np.ascontiguousarray(v[f])
    fast = splat_area_vectors(tri, w, np.asarray(g.origin), g.voxel_size, np.asarray(g.shape))
    av = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]) * w[:, None] / g.voxel_size**2
    slow = splat(tri.mean(axis=1), av, np.asarray(g.origin), g.voxel_size, g.shape)
    assert np.allclose(fast, slow, atol=1e-5)
    near = mark_near(tri, np.asarray(g.origin), g.voxel_size, np.asarray(g.shape))
    assert np.array_equal(near, bbox_voxels(tri, np.asarray(g.origin), g.voxel_size, g.shape))


@pytest.mark.parametrize("h", [2.0, 1.0])
def test_poisson_field_is_the_winding_number_off_the_surface(h):
    m = trimesh.creation.icosphere(5, radius=25.0)
    keep = m.triangles_center[:, 2] < 15.0  # a cap missing: w is neither 0 nor 1 near it
    tree = WindingTree(m.vertices, m.faces[keep])
    g = grid_for_bounds(m.bounds, 10.0, voxel_size=h)
    w = winding.poisson_winding(tree, g)
    X, Y, Z = (np.broadcast_to(c, g.shape) for c in g.centers())
    r = np.sqrt(X**2 + Y**2 + Z**2)
    far = np.abs(r - 25.0) > 2.5 * h
    idx = np.argwhere(far)[::37]
    exact = tree.exact(g.index_to_world(idx))
    assert np.abs(w[tuple(idx.T)] - exact).max() < 0.02
    # across the missing cap, the field passes 1/2 near the plane of its rim (z = 15)
    top = (X**2 + Y**2 < 10.0**2) & (np.abs(Z - 15.0) < h)
    assert np.abs(w[top] - 0.5).max() < 0.05


def test_layer_counts_see_overlapping_copies_and_their_rims():
    m = trimesh.creation.icosphere(5, radius=25.0)
    v, f = m.vertices, m.faces
    assert np.all(winding.layer_counts(v, f) == 1)
    front = f[m.triangles_center[:, 0] > 0]  # a second scan of the front half, 0.3 mm off
    v2 = np.concatenate([v, v + 0.3])
    f2 = np.concatenate([f, front + len(v)])
    c = winding.layer_counts(v2, f2)
    x = v2[f2].mean(axis=1)[:, 0]
    assert np.mean(c[x > 3.0] == 2) > 0.97 and np.mean(c[x < -3.0] == 1) > 0.97
    # the weights are a partition of unity: the weighted area is the area of one layer
    tri = v2[f2]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) / 2
    assert abs((area / c).sum() / m.area - 1) < 0.01


def test_a_patch_facing_the_wrong_way_is_found():
    m = trimesh.creation.icosphere(4, radius=25.0)
    c = m.triangles_center
    labels = np.where(c[:, 2] > 10, 0, np.where(c[:, 0] > 0, 1, 2))  # three patches
    f = m.faces.copy()
    f[labels == 1] = f[labels == 1][:, ::-1]
    assert outward_flips(m.vertices, f, labels, np.array([0, 1, 2])).tolist() == [False, True, False]
    # all of them inward: the first test turns them all
    assert outward_flips(m.vertices, m.faces[:, ::-1], labels, np.array([0, 1, 2])).tolist() == [True] * 3
