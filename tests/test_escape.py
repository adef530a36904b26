"""Outer boundary, hull split, escape distances and the parting cut."""

import tempfile
from pathlib import Path

import naive
import numpy as np
import pytest
import trimesh
from naive import membrane_candidates as naive_candidates
from scipy import ndimage
from scipy.spatial import cKDTree

from vdbmold import pipeline
from vdbmold.analysis import escape, hull, loop_test
from vdbmold.errors import InputError, StageError
from vdbmold.grid import Grid, grid_for_bounds
from vdbmold.kernels.shortest_paths import fast_marching, node_components26
from vdbmold.synthetic import shapes


def _ball(h, radius=30.0):
    n = int(round(2 * (radius + 5) / h))
    g = Grid(h, (-(radius + 5),) * 3, (n + 1,) * 3)
    X, Y, Z = g.centers()
    r = np.sqrt(X**2 + Y**2 + Z**2)
    omega = np.broadcast_to(r < radius, g.shape).copy()
    outside = ~omega
    touch = np.zeros_like(omega)
    for a in range(3):
        for s in (1, -1):
            touch |= np.roll(outside, s, axis=a)
    src = np.argwhere(omega & touch)
    return g, np.broadcast_to(r, g.shape), omega, src


@pytest.mark.parametrize("solver", ["fmm", "dijkstra"])
def test_constant_cost_escape_distance_is_the_distance_to_the_sphere(solver):
    g, r, omega, src = _ball(1.0)
    phi = np.zeros(g.shape, np.float32)  # cost 1 / (0 + 1) = 1 everywhere
    e = escape.escape_distances(omega, phi, src, np.ones(len(src), np.int8), np.zeros(len(src)), g, 1.0, solver)
    inner = omega & (r < 20)
    exact = (30 - r)[inner] - 0.5  # sources sit about half a voxel inside the sphere
    rel = np.abs(e.distance[inner] - exact) / exact
    # first-order fast marching and the 26-neighbour metric are both within a few percent
    assert rel.max() < 0.08, rel.max()
    assert np.median(rel) < 0.03
    assert e.unreached == 0


def test_labels_follow_the_paths_and_solvers_agree():
    g, r, omega, src = _ball(1.5)
    side = np.where(g.index_to_world(src)[:, 2] > 0, 1, 2).astype(np.int8)
    X, Y, Z = g.centers()
    phi = np.broadcast_to(np.float32(1) + np.abs(Z).astype(np.float32), g.shape).copy()
    res = {
        s: escape.escape_distances(omega, phi, src, side, np.zeros(len(src)), g, 0.25, s) for s in ("fmm", "dijkstra")
    }
    for e in res.values():
        # every voxel's path ends at the exit it is labelled with
        for ijk in np.argwhere(omega)[::997]:
            path = escape.path_to_exit(e.parent, ijk)
            end = tuple(path[-1])
            assert e.exit[tuple(ijk)] == e.exit[end]
            assert np.array_equal(src[e.exit[end]], np.array(end))
            assert e.side[tuple(ijk)] == side[e.exit[end]]
        zz = np.broadcast_to(Z, g.shape)[omega]
        assert np.all(e.side[omega][zz > 2 * g.voxel_size] == 1)
        assert np.all(e.side[omega][zz < -2 * g.voxel_size] == 2)
    agree = (res["fmm"].side == res["dijkstra"].side)[omega].mean()
    assert agree > 0.98


def test_parting_cut_flags_edges_between_sides():
    side = np.zeros((4, 3, 2), np.int8)
    side[:2] = 1
    side[2:] = 2
    side[:, 0, 0] = 0  # not in Omega
    cx, cy, cz = escape.parting_cut(side)
    assert cx.shape == (3, 3, 2) and cx.sum() == 5 and cx[1].sum() == 5
    assert cy.sum() == 0 and cz.sum() == 0


def test_bad_escape_arguments():
    g, r, omega, src = _ball(3.0)
    phi = np.zeros(g.shape, np.float32)
    with pytest.raises(InputError, match="escape-solver"):
        escape.escape_distances(omega, phi, src, np.ones(len(src)), np.zeros(len(src)), g, 1.0, "astar")
    with pytest.raises(InputError, match="epsilon"):
        escape.escape_distances(omega, phi, src, np.ones(len(src)), np.zeros(len(src)), g, 0.0)
    with pytest.raises(StageError, match="seam-zone"):
        escape.escape_distances(omega, phi, src[:0], np.ones(0), np.zeros(0), g, 1.0)


def test_hull_of_a_sphere_is_the_sphere_offset_by_r():
    m = trimesh.creation.icosphere(5, radius=25.0)
    g = grid_for_bounds(m.bounds, 20.0, voxel_size=1.5)
    phi_h = hull.hull_field(m.vertices, g, 10.0)
    X, Y, Z = g.centers()
    exact = np.sqrt(X**2 + Y**2 + Z**2) - 35.0
    assert np.abs(phi_h - exact).max() < 0.4 * 1.5


def test_hull_of_a_box_has_rounded_corners():
    m = trimesh.creation.box(extents=(40.0, 30.0, 20.0))
    g = grid_for_bounds(m.bounds, 12.0, voxel_size=1.0)
    phi_h = hull.hull_field(m.vertices, g, 8.0)
    X, Y, Z = (np.broadcast_to(c, g.shape) for c in g.centers())
    q = np.stack([np.abs(X) - 20, np.abs(Y) - 15, np.abs(Z) - 10])
    exact = np.linalg.norm(np.maximum(q, 0), axis=0) + np.minimum(q.max(axis=0), 0) - 8.0
    assert np.abs(phi_h - exact).max() < 0.4


def test_offset_bias():
    d = np.array([0.0, 1.0, 5.0, 20.0])
    lam = hull.offset_bias(d, 20.0, 0.25)
    assert lam[-1] == pytest.approx(0.0) and np.all(np.diff(lam) < 0)
    s = np.linspace(5.0, 20.0, 20001)
    assert lam[2] == pytest.approx(np.trapz(1 / (s**2 + 0.25), s), rel=1e-6)


@pytest.fixture(scope="module")
def torus_design():
    v, f = shapes.torus(40.0, 12.0, 64, 32, axis=1)

    p = Path(tempfile.mkdtemp()) / "torus.stl"
    shapes.write_stl(p, v, f)
    return {
        s: pipeline.run(p, {"voxel_size": 2.5, "directions": 64, "samples": 4000, "hull_split": s, "parts": False})
        for s in hull.SPLITS
    }


@pytest.mark.parametrize("split", list(hull.SPLITS))
def test_torus_parted_along_its_axis_splits_at_its_mid_plane(torus_design, split):
    d = torus_design[split]
    assert np.allclose(np.abs(d.parting.d1), [0, 1, 0])
    side = d.escape.side
    g = d.grid
    y = np.broadcast_to(g.centers()[1], g.shape)
    up = 1 if d.parting.d1[1] > 0 else 2
    om = d.omega
    far = np.abs(y) > 3 * g.voxel_size
    wrong = ((side == up) != (y > 0))[om & far].mean()
    assert wrong < 0.01, wrong
    # the parting cut lies on the mid-plane y = 0
    ys = []
    for axis, cut in enumerate(d.parting_cuts):
        ijk = np.argwhere(cut).astype(np.float64)
        ijk[:, axis] += 0.5  # edge midpoints
        ys.append(g.index_to_world(ijk)[:, 1])
    ys = np.concatenate(ys)
    assert np.mean(np.abs(ys) < 2 * g.voxel_size) > 0.9, np.mean(np.abs(ys) < 2 * g.voxel_size)


def test_seam_zone_excludes_targets_near_the_seam(torus_design):
    d = torus_design["greedy"]
    zone = d.hull_report["seam_zone_mm"]
    assert np.all(d.seam_distance[d.escape_targets] >= zone)
    assert np.all(d.seam_distance[~d.escape_targets] < zone)
    assert 0 < d.escape_targets.sum() < len(d.escape_targets)


@pytest.mark.parametrize("upper", [2.0, 4.0, 7.5, np.inf])
def test_seam_distance_is_the_nearest_other_side_voxel_within_the_bound(upper):
    """hull.seam_distance (voxels surely beyond the bound told on coarse cells first) against a
    k-d tree query of every voxel, on a sphere's shell of voxels split by a wavy seam."""

    g = Grid(0.5, (-12.0, -12.0, -12.0), (49, 47, 45))
    X, Y, Z = (g.origin[a] + g.voxel_size * np.arange(g.shape[a]) for a in range(3))
    r = np.sqrt(X[:, None, None] ** 2 + Y[None, :, None] ** 2 + Z[None, None, :] ** 2)
    ijk = np.argwhere(np.abs(r - 10.0) < 0.5)
    x = g.index_to_world(ijk)
    side = np.where(x[:, 2] + 2.0 * np.sin(0.4 * x[:, 0]) > 1.0, 1, 2).astype(np.int8)
    b = hull.Boundary(ijk=ijk, normal=np.zeros_like(x), point=x, object_distance=np.zeros(len(x)))
    got = hull.seam_distance(b, side, g, upper=upper)
    want = np.empty(len(x))
    for s in (1, 2):
        m = side == s
        want[m] = cKDTree(x[~m]).query(x[m], distance_upper_bound=upper)[0]
    assert 0 < np.isfinite(want).sum() <= len(x)
    if np.isfinite(upper):
        assert np.isinf(want).any()
    assert np.array_equal(got, want)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_node_components_are_ndimage_labels(seed):
    rng = np.random.default_rng(seed)
    vol = rng.random((14, 12, 10)) < 0.12
    vol[0, :, 0] = vol[-1, -1, :] = True  # nodes on the grid's border
    ijk = np.argwhere(vol)
    member = rng.random(len(ijk)) < 0.8
    gid = np.full(vol.shape, -1, np.int32)
    gid[tuple(ijk.T)] = np.arange(len(ijk), dtype=np.int32)
    got, n = node_components26(gid, ijk, member)
    sub = np.zeros(vol.shape, bool)
    sub[tuple(ijk[member].T)] = True
    lab, m = ndimage.label(sub, structure=np.ones((3, 3, 3), bool))
    assert n == m > 3
    assert np.array_equal(got, np.where(member, lab[tuple(ijk.T)], 0))


def test_silicone_too_thin_for_the_voxels_names_a_voxel_size(tmp_path):
    m = trimesh.creation.icosphere(3, radius=20.0)
    p = tmp_path / "s.stl"
    m.export(p)
    with pytest.raises(StageError, match=r"--voxel-size 0\.\d+"):
        pipeline.run(
            p, {"voxel_size": 4.0, "silicone_thickness": 0.5, "directions": 16, "samples": 500, "parts": False}
        )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_membrane_candidates_match_the_numpy_slices(seed):
    rng = np.random.default_rng(seed)
    shape = (7, 8, 9)
    g = Grid(0.5, (0.0, 0.0, 0.0), shape)
    side = rng.integers(0, 3, size=shape).astype(np.int8)
    pts = rng.uniform(0, 5, size=(40, 3))
    exit_ = np.where(side > 0, rng.integers(-1, len(pts), size=shape), -1).astype(np.int32)
    pcuts = escape.parting_cut(side)
    pcuts = tuple(c | (rng.random(c.shape) < 0.1) for c in pcuts)  # some same-side edges cut too
    got = loop_test.membrane_candidates(side, exit_, pts, pcuts, g, prefilter=3.0)
    want = naive_candidates(side, exit_, pts, pcuts, shape, 3.0 * 0.5)
    assert sum(len(w[0]) for w in want) > 20
    for (ijk, u, v, eu, ev), (wu, wv, weu, wev) in zip(got, want):
        for a, b in ((u, wu), (v, wv), (eu, weu), (ev, wev)):
            assert np.array_equal(a, b)
        assert np.array_equal(np.ravel_multi_index(ijk, shape), u)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_marching_is_the_plain_python_version(seed):
    """The kernel against tests/naive.py on a tiny ragged domain (with a pocket no source reaches),
    random costs and random starting times: the same times (to rounding: the two solve the
    quadratic in different but equivalent forms), labels and parents."""

    rng = np.random.default_rng(seed)
    shape = (11, 13, 12)
    domain = rng.random(shape) < 0.75
    domain[[0, -1]] = False
    domain[:, [0, -1]] = False
    domain[:, :, [0, -1]] = False
    pocket = np.zeros(shape, bool)
    pocket[2:6, 2:6, 2:6] = True  # walled off: no source reaches it
    wall = np.zeros(shape, bool)
    wall[1:7, 1:7, 1:7] = True
    domain &= ~(wall & ~pocket)
    phi = rng.uniform(-2.0, 2.0, shape).astype(np.float32).ravel()
    cand = np.flatnonzero((domain & ~pocket).ravel())
    src = rng.choice(cand, size=12, replace=False).astype(np.int64)
    src = np.concatenate([src, src[:2]])  # a source given twice keeps its smaller start
    bias = rng.uniform(0.0, 3.0, len(src))
    T, lab, par = fast_marching(
        domain.ravel(), np.asarray(shape, np.int64), phi, 0.3, 0.7, src, bias, np.arange(len(src), dtype=np.int32)
    )
    nT, nlab, npar = naive.fast_marching(domain, phi, 0.3, 0.7, src, bias)
    reached = np.isfinite(nT)
    assert not reached.reshape(shape)[pocket].any() and reached.sum() > 0.8 * (domain & ~pocket).sum()
    assert np.array_equal(np.isfinite(T), reached)
    np.testing.assert_allclose(T[reached], nT[reached], rtol=1e-12)
    assert np.array_equal(lab, nlab) and np.array_equal(par, npar)
