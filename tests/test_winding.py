"""The ray-stab winding kernel against brute force and exact winding numbers."""

import numpy as np
import pytest
import trimesh
from naive import axis_winding, generalized_winding_number

from vdbmold.analysis.solid import winding_inside
from vdbmold.errors import InputError  # noqa: F401  (import check)
from vdbmold.grid import Grid
from vdbmold.kernels.ray_winding import RAY_JITTER, winding_along_axis


def _tiny_grid(bounds, n=9):
    lo, hi = np.asarray(bounds[0]) - 1.3, np.asarray(bounds[1]) + 1.1
    h = float((hi - lo).max()) / (n - 1)
    shape = tuple(int(np.ceil((hi[a] - lo[a]) / h)) + 1 for a in range(3))
    return Grid(h, tuple(lo), shape)


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("shape", ["box", "sphere", "torus"])
def test_kernel_matches_brute_force(axis, shape):
    if shape == "box":
        m = trimesh.creation.box(extents=(3.0, 2.0, 2.5))
    elif shape == "sphere":
        m = trimesh.creation.icosphere(1, radius=2.0)
    else:
        m = trimesh.creation.torus(2.0, 0.8, major_sections=12, minor_sections=8)
    g = _tiny_grid(m.bounds)
    tri = np.ascontiguousarray(g.world_to_index(m.vertices)[m.faces])
    fast = winding_along_axis(tri, axis, np.array(g.shape), *RAY_JITTER)
    ijk = np.argwhere(np.ones(g.shape, bool)).astype(np.float64)
    pts = ijk.copy()
    pts[:, (axis + 1) % 3] += RAY_JITTER[0]
    pts[:, (axis + 2) % 3] += RAY_JITTER[1]
    slow = axis_winding(pts, tri, axis)
    assert np.array_equal(fast.ravel(), slow)


def test_inside_equals_exact_winding_number():
    m = trimesh.creation.torus(20.0, 7.0, major_sections=24, minor_sections=12)
    g = Grid(2.5, (-30.0, -30.0, -10.0), (25, 25, 9))
    inside = winding_inside(m.vertices, m.faces, g)
    pts = g.index_to_world(np.argwhere(np.ones(g.shape, bool)))
    exact = generalized_winding_number(pts, m.vertices[m.faces]) > 0.5
    assert inside.sum() > 100
    assert np.array_equal(inside.ravel(), exact)


def test_overlapping_shells_give_their_union_and_a_flipped_shell_is_solid():
    a = trimesh.creation.box(extents=(10, 10, 10))
    b = trimesh.creation.box(extents=(10, 10, 10))
    b.apply_translation((5, 0, 0))
    c = trimesh.creation.box(extents=(4, 4, 4))
    c.apply_translation((20, 0, 0))
    c.invert()  # a separate part, inside out
    parts = [a, b, c]
    v = np.concatenate([p.vertices for p in parts])
    offs = np.cumsum([0] + [len(p.vertices) for p in parts])
    f = np.concatenate([p.faces + o for p, o in zip(parts, offs)])
    g = Grid(1.0, (-8.5, -8.5, -8.5), (33, 17, 17))
    inside = winding_inside(v, f, g)
    X, Y, Z = (np.broadcast_to(q, g.shape) for q in g.centers())
    union = (X > -5) & (X < 10) & (np.abs(Y) < 5) & (np.abs(Z) < 5)
    union |= (np.abs(X - 20) < 2) & (np.abs(Y) < 2) & (np.abs(Z) < 2)
    assert np.array_equal(inside, union)


def test_vote_survives_a_hole():
    m = trimesh.creation.icosphere(3, radius=10.0)
    keep = ~(m.triangles_center[:, 2] > 9.6)  # a cap removed at the top: a hole
    v, f = m.vertices, m.faces[keep]
    g = Grid(1.0, (-12.0, -12.0, -12.0), (25, 25, 25))
    inside = winding_inside(v, f, g)
    X, Y, Z = g.centers()
    exact = (X**2 + Y**2 + Z**2) < 100
    wrong = (inside != exact).sum()
    # rays along z through the hole are spoilt; x and y outvote them almost everywhere
    assert wrong <= 0.01 * exact.sum()
