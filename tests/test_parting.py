"""Parting directions: exact answers on primitives, the kernel against brute force."""

import numpy as np
import pytest
import trimesh

from vdbmold import config, geometry
from vdbmold.analysis import parting
from vdbmold.errors import InputError
from vdbmold.synthetic import shapes


def _hidden_brute_force(vertices, faces, points, normals, d, offset):
    """Ray casting (Moller-Trumbore) from each offset sample along d against every triangle."""
    tri = vertices[faces]
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    out = np.zeros(len(points), dtype=bool)
    for i, p in enumerate(points + offset * normals):
        pv = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, pv)
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1), 0)
        tv = p - tri[:, 0]
        u = np.einsum("ij,ij->i", tv, pv) * inv
        qv = np.cross(tv, e1)
        v = (qv @ d) * inv
        t = np.einsum("ij,ij->i", e2, qv) * inv
        out[i] = np.any(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9))
    return out


def test_visibility_kernel_agrees_with_ray_casting():
    v, f = shapes.torus_knot_tube(2, 3, size=100.0, samples=60, sides=10)
    pts, nrm, _ = parting.sample_surface(v, f, 600, seed=1)
    dirs = geometry.candidate_directions(12)
    pixel = 0.25
    fast = parting.visible_many(v, f, pts, nrm, dirs, pixel)
    agree = []
    for k, d in enumerate(dirs):
        facing = nrm @ d >= -np.sin(np.radians(config.DRAFT_TOLERANCE_DEG))
        slow = ~_hidden_brute_force(v, f, pts, nrm, d, 2 * pixel) & facing
        agree.append((fast[k] == slow).mean())
    assert min(agree) > 0.97, agree  # differences only at z-buffer pixel edges


@pytest.mark.parametrize("shape", ["box", "cylinder"])
def test_box_and_cylinder_part_along_an_axis(shape):
    if shape == "box":
        m = trimesh.creation.box(extents=(40.0, 30.0, 20.0))
    else:
        m = trimesh.creation.cylinder(radius=15.0, height=60.0, sections=48)
    p = parting.parting_directions(m.vertices, m.faces, k=64, samples=3000)
    assert p.hidden_fraction < 0.002
    assert np.isclose(p.d1 @ p.d2, -1.0)  # opposite
    assert np.isclose(np.abs(p.d1).max(), 1.0)  # along an axis


def test_sphere_hides_nothing_for_opposite_pairs():
    m = trimesh.creation.icosphere(4, radius=30.0)
    pts, nrm, _ = parting.sample_surface(m.vertices, m.faces, 4000)
    dirs = geometry.candidate_directions(40)
    vis = parting.visible_many(m.vertices, m.faces, pts, nrm, dirs, 0.2)
    for i in range(0, 6, 2):  # +-x, +-y, +-z
        assert (~(vis[i] | vis[i + 1])).mean() < 0.002
    # a single direction sees a hemisphere and the draft tolerance past it
    assert abs(vis[4].mean() - (0.5 + np.sin(np.radians(config.DRAFT_TOLERANCE_DEG)) / 2)) < 0.01


def test_torus_parts_along_its_axis():
    v, f = shapes.torus(40.0, 12.0, 64, 32, axis=1)
    p = parting.parting_directions(v, f, k=64, samples=4000)
    assert p.hidden_fraction < 0.002
    assert np.allclose(np.abs(p.d1), [0, 1, 0]) and np.allclose(p.d1, -p.d2)


def test_pair_search_equals_brute_force():
    rng = np.random.default_rng(3)
    vis = rng.random((20, 333)) < 0.6
    cands = geometry.candidate_directions(20)
    (i, j), hidden = parting.best_pair(vis, cands)
    brute = np.array([[(~(vis[a] | vis[b])).sum() for b in range(20)] for a in range(20)])
    assert np.array_equal(hidden, brute)
    off = brute + np.eye(20, dtype=int) * 10**6
    assert hidden[i, j] == off.min()


def test_bad_arguments():
    with pytest.raises(InputError):
        geometry.candidate_directions(1)
    m = trimesh.creation.box()
    with pytest.raises(InputError):
        parting.parting_directions(m.vertices, m.faces, samples=10)
