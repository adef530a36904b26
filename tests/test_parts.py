"""Stage 9, the parts (vdbmold/parts): exact answers on primitives, the kernels against naive
versions, the fields' topology on synthetic voxel sets, the file formats, and whole designs of a
sphere, a torus and two linked rings at a coarse grid with every check of the parts."""

import io
import json
import shutil
import struct
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
import trimesh
from conftest import run_cli
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from vdbmold import config, pipeline
from vdbmold.analysis import release
from vdbmold.errors import InputError, StageError
from vdbmold.grid import Grid
from vdbmold.parts import channels, checks, export, fields, metamold, prism, silicone, verify
from vdbmold.parts.meshes import (
    NotManifold,
    TriMesh,
    counts,
    drop_small_bodies,
    face_components,
    field_manifold,
    field_surface,
    from_manifold,
    split_pinches,
    surface_manifold,
    to_manifold,
    weld,
)
from vdbmold.synthetic import shapes

FAST = {"voxel_size": 2.5, "directions": 64, "samples": 4000}
R_SPHERE = 20.0


def _tm(m):
    return TriMesh(np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64))


# --- naive versions of the kernels -----------------------------------------------------------


def naive_counts(faces, n_vertices):
    """(closed, manifold, bodies, euler) of an indexed mesh, the slow obvious way."""
    f = np.asarray(faces)
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    und = np.sort(directed, axis=1)
    edges, edge_of, per_edge = np.unique(und, axis=0, return_inverse=True, return_counts=True)
    _, per_directed = np.unique(directed, axis=0, return_counts=True)
    closed = bool(np.all(per_edge == 2) and np.all(per_directed == 1))
    used = np.unique(f)
    euler = len(used) - len(edges) + len(f)
    # faces sharing an edge
    face_of = np.tile(np.arange(len(f)), 3)
    order = np.argsort(edge_of.ravel(), kind="stable")
    e_sorted, f_sorted = edge_of.ravel()[order], face_of[order]
    same = e_sorted[1:] == e_sorted[:-1]
    a, b = f_sorted[:-1][same], f_sorted[1:][same]
    adj = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(f), len(f)))
    bodies = connected_components(adj, directed=False)[0]
    # one fan per vertex: its faces connected through edges at the vertex
    manifold = closed
    for v in used:
        fs = np.nonzero((f == v).any(axis=1))[0]
        idx = {x: i for i, x in enumerate(fs)}
        parent = list(range(len(fs)))

        def find(x, parent=parent):
            while parent[x] != x:
                x = parent[x]
            return x

        for i, fi in enumerate(fs):
            for j, fj in enumerate(fs[i + 1 :], start=i + 1):
                if len(set(f[fi]) & set(f[fj])) >= 2:
                    parent[find(i)] = find(j)
        if len({find(i) for i in range(len(fs))}) > 1:
            manifold = False
        del idx
    return closed, manifold, int(bodies), int(euler)


def _box(lo, size):
    m = trimesh.creation.box(extents=size)
    m.apply_translation(np.asarray(lo, float) + np.asarray(size, float) / 2)
    return _tm(m)


def _join(*ms):
    off, vs, fs = 0, [], []
    for m in ms:
        vs.append(m.vertices)
        fs.append(m.faces + off)
        off += len(m.vertices)
    return TriMesh(np.concatenate(vs), np.concatenate(fs))


def _bowtie():
    """Two cubes touching at one corner (a vertex with two fans)."""
    return weld(_join(_box((0, 0, 0), (1, 1, 1)), _box((1, 1, 1), (1, 1, 1))))


MESHES = {
    "box": lambda: _box((0, 0, 0), (2, 3, 4)),
    "torus": lambda: _tm(trimesh.creation.torus(10.0, 3.0, major_sections=24, minor_sections=12)),
    "two boxes": lambda: _join(_box((0, 0, 0), (1, 1, 1)), _box((3, 0, 0), (1, 1, 1))),
    "open box": lambda: TriMesh(_box((0, 0, 0), (1, 1, 1)).vertices, _box((0, 0, 0), (1, 1, 1)).faces[2:]),
    "bowtie": _bowtie,
    "flipped box": lambda: TriMesh(_box((0, 0, 0), (1, 1, 1)).vertices, _box((0, 0, 0), (1, 1, 1)).faces[:, ::-1]),
}


@pytest.mark.parametrize("name", sorted(MESHES))
def test_counts_match_a_naive_count(name):
    m = MESHES[name]()
    c = counts(m, welded=True)
    closed, manifold, bodies, euler = naive_counts(m.faces, len(m.vertices))
    assert (c.closed, c.manifold, c.bodies, c.euler) == (closed, manifold, bodies, euler)
    assert c.oriented == (closed and m.volume() > 0)
    n, lab = face_components(m.faces)
    assert n == bodies and len(np.unique(lab)) == n


def test_exact_counts_of_primitives():
    assert (counts(MESHES["box"]()).euler, counts(MESHES["box"]()).volume) == (2, pytest.approx(24.0))
    t = counts(MESHES["torus"]())
    assert (t.closed, t.manifold, t.bodies, t.euler) == (True, True, 1, 0)
    b = counts(_bowtie(), welded=True)
    assert (b.closed, b.manifold, b.bodies) == (True, False, 2)
    assert not counts(MESHES["flipped box"]()).oriented


def test_split_pinches_makes_touching_bodies_a_slicers_manifold():
    m = split_pinches(_bowtie())
    c = counts(m, welded=True)
    assert (c.closed, c.manifold, c.bodies, c.euler) == (True, True, 2, 4)
    assert c.volume == pytest.approx(2.0, abs=1e-3)  # one corner moved 1e-4 mm in
    assert len(m.vertices) == len(_bowtie().vertices) + 1


def test_split_pinches_splits_every_pinch_of_a_chain_once():
    # a diagonal chain of cubes, each touching the next at one corner: one new vertex per pinch,
    # each moved into its own fan
    chain = weld(_join(*[_box((i, i, i), (1, 1, 1)) for i in range(6)]))
    m = split_pinches(chain)
    c = counts(m, welded=True)
    assert (c.closed, c.manifold, c.bodies, c.euler) == (True, True, 6, 12)
    assert len(m.vertices) == len(chain.vertices) + 5
    moved = m.vertices[len(chain.vertices) :]
    assert np.allclose(np.linalg.norm(moved - np.rint(moved), axis=1), 1e-4, rtol=1e-6)
    assert np.all(moved > np.rint(moved))  # into the upper cube, whose corner it is


def test_drop_small_bodies_reports_what_it_drops():
    m = _join(_box((0, 0, 0), (10, 10, 10)), _box((20, 0, 0), (1, 1, 1)))
    out, n, vol = drop_small_bodies(m, 2.0)
    assert (n, vol) == (1, pytest.approx(1.0))
    assert counts(out).bodies == 1 and out.volume() == pytest.approx(1000.0)
    same, n, _ = drop_small_bodies(m, 0.5)
    assert n == 0 and len(same.faces) == len(m.faces)


def _naive_point_triangle(p, a, b, c):
    """Distance from p to triangle abc: to the plane where p projects inside, else to the edges."""
    n = np.cross(b - a, c - a)
    n = n / np.linalg.norm(n)
    q = p - np.dot(p - a, n) * n
    inside = all(np.dot(np.cross(y - x, q - x), n) >= 0 for x, y in ((a, b), (b, c), (c, a)))
    if inside:
        return abs(np.dot(p - a, n))

    def seg(x, y):
        t = np.clip(np.dot(p - x, y - x) / np.dot(y - x, y - x), 0, 1)
        return np.linalg.norm(p - (x + t * (y - x)))

    return min(seg(a, b), seg(b, c), seg(c, a))


def test_closest_distance_matches_brute_force():
    # a fine sphere beside a cylinder whose triangles run its whole length (as an exact object
    # mesh's do): nearest centroids would miss the long triangles next to a point at mid-height
    fine = trimesh.creation.icosphere(3, 10.0)
    long = trimesh.creation.cylinder(radius=4.0, height=80.0, sections=12)
    long.apply_translation([20.0, 0.0, 0.0])
    m = _tm(trimesh.util.concatenate([fine, long]))
    rng = np.random.default_rng(3)
    pts = np.concatenate(
        [rng.normal(size=(120, 3)) * 9, [20.0, 0.0, 0.0] + rng.normal(size=(80, 3)) * [6.0, 6.0, 30.0]]
    )
    got = verify.closest_distance(pts, m)
    want = [min(_naive_point_triangle(p, *m.vertices[f]) for f in m.faces) for p in pts]
    np.testing.assert_allclose(got, want, atol=1e-9)
    capped = verify.closest_distance(pts, m, cap=3.0)  # exact below the cap, at least the cap above it
    np.testing.assert_allclose(np.minimum(capped, 3.0), np.minimum(want, 3.0), atol=1e-9)
    assert (
        np.all(verify.closest_distance(np.zeros((0, 3)), m) == 0)
        and len(verify.closest_distance(np.zeros((0, 3)), m)) == 0
    )
    # a mesh of fewer samples than the first search asks for: a 12-triangle box, exact
    box = _tm(trimesh.creation.box(extents=(2.0, 4.0, 6.0)))
    q = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [2.0, 3.0, 4.0], [0.5, 0.5, 0.5]])
    np.testing.assert_allclose(verify.closest_distance(q, box), [1.0, 2.0, np.sqrt(3.0)] + [0.5], atol=1e-9)


@pytest.mark.parametrize("method", ["mc", "dual0", "dual"])
def test_field_surface_in_place_is_the_padded_surface(method):
    # overwrite: a field whose border is outside is meshed as it is (no padded copy), the same
    # surface, outward; where the border is inside it is padded as before and the surface closes
    from vdbmold.parts.meshes import field_surface

    g = Grid(0.5, (1.0, -2.0, 0.5), (30, 28, 26))
    x = g.index_to_world(np.argwhere(np.ones(g.shape, bool))).reshape(*g.shape, 3)
    ball = (np.linalg.norm(x - np.array([8.0, 5.0, 7.0]), axis=-1) - 5.0).astype(np.float32)
    want = field_surface(ball, g, method=method)
    got = field_surface(ball.copy(), g, method=method, overwrite=True)
    assert counts(got).closed and got.volume() > 0
    if method == "dual":  # OpenVDB's adaptive merging follows its blocks, which the padding moves
        assert abs(got.volume() - want.volume()) < 0.02 * want.volume()
    else:  # the meshers place vertices in float32: the same positions within its rounding
        assert len(got.faces) == len(want.faces)
        np.testing.assert_allclose(np.sort(got.vertices, axis=0), np.sort(want.vertices, axis=0), atol=1e-5)
        assert abs(got.volume() - want.volume()) < 1e-5 * want.volume()
    cut = (ball - 1.0).astype(np.float32)  # its negative part reaches the border: padded, closed
    cut[:3] = -1.0
    c = field_surface(cut.copy(), g, method=method, overwrite=True)
    assert counts(c).closed and c.volume() > 0
    np.testing.assert_allclose(c.volume(), field_surface(cut, g, method=method).volume(), rtol=1e-6)


def test_gradient_at_is_np_gradient_at_those_voxels():
    rng = np.random.default_rng(6)
    f = rng.normal(size=(7, 6, 5)).astype(np.float32)
    idx = np.argwhere(np.ones(f.shape, bool))  # borders included
    want = np.stack(np.gradient(f.astype(np.float64), 0.4), axis=-1)[tuple(idx.T)]
    np.testing.assert_allclose(fields.gradient_at(f, idx, 0.4), want, rtol=1e-6, atol=1e-6)


def test_gradient_norm_and_flange_kernels_match_numpy():
    from vdbmold.kernels.part_fields import flange_field, gradient_norm

    rng = np.random.default_rng(4)
    G = rng.normal(size=(9, 7, 8)).astype(np.float32)
    sdf = rng.uniform(-5, 20, size=G.shape).astype(np.float32)
    gr = np.gradient(G.astype(np.float64), 0.7)
    want = np.sqrt(sum(c * c for c in gr))
    got = gradient_norm(G, 0.7)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    fl = flange_field(sdf, G, got, 12.0, 3.0, 1.4)
    want = np.maximum(np.maximum(-sdf - 1.4, sdf - 12.0), np.abs(G) / np.maximum(got, 1e-3) - 3.0)
    np.testing.assert_allclose(fl, want, rtol=1e-6, atol=1e-6)


def test_blend_upsampled_matches_numpy():
    # the split field's blend beyond H against the same formula in numpy (scipy's trilinear
    # interpolation of the coarse field at i / factor)
    from vdbmold.kernels.resampling import blend_upsampled

    rng = np.random.default_rng(2)
    G = rng.normal(size=(13, 10, 10)).astype(np.float32)  # the coarse grid is every third voxel
    coarse = rng.normal(size=(5, 4, 4)).astype(np.float32)
    inside = rng.random(G.shape) < 0.3
    ph = rng.uniform(-1.0, 5.0, size=G.shape).astype(np.float32)
    keep = 1.5
    idx = np.stack(np.meshgrid(*[np.arange(n) / 3.0 for n in G.shape], indexing="ij"))
    s = ndimage.map_coordinates(coarse.astype(np.float64), idx.reshape(3, -1), order=1, mode="nearest").reshape(G.shape)
    t = np.clip((ph - keep) / keep, 0, 1)
    a = t * t * (3 - 2 * t)
    want = np.where(inside, G, (1 - a) * G + a * s)
    got = blend_upsampled(G.copy(), coarse, 3.0, inside, ph, keep)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
    assert np.all(got[inside] == G[inside]) and np.all(got[(ph <= keep) & ~inside] == G[(ph <= keep) & ~inside])


def test_enclosed_matches_labelling_the_complement():
    # the flood fill against the reference: label the complement, drop the components that touch
    # the border; with seeds, only the components that hold one, each with its size
    rng = np.random.default_rng(5)
    for trial in range(6):
        solid = rng.random((9, 11, 7)) < (0.3 + 0.1 * trial)
        lab, _ = ndimage.label(~solid)
        border = np.unique(np.concatenate([lab[[0, -1]].ravel(), lab[:, [0, -1]].ravel(), lab[:, :, [0, -1]].ravel()]))
        want = (lab > 0) & ~np.isin(lab, border)
        np.testing.assert_array_equal(checks.enclosed(solid)[0], want)
        seeds = rng.random(solid.shape) < 0.05
        held = np.unique(lab[seeds & ~solid])
        got, sizes = checks.enclosed(solid, seeds)
        np.testing.assert_array_equal(got, want & np.isin(lab, held))
        inner = [c for c in held if c not in border]
        assert sorted(sizes.tolist()) == sorted(int((lab == c).sum()) for c in inner)
        # with a least size: those regions of at least that many voxels, the sizes of all of them
        for least in (2, 5):
            mask, msizes = checks.enclosed(solid, seeds, least)
            np.testing.assert_array_equal(msizes, sizes)
            np.testing.assert_array_equal(mask, np.isin(lab, [c for c in inner if (lab == c).sum() >= least]))
    shell = np.ones((7, 7, 7), bool)
    shell[2:5, 2:5, 2:5] = False  # a closed box's cavity: enclosed; opened to the border: not
    assert checks.enclosed(shell)[0].sum() == 27
    inside = np.zeros_like(shell)
    inside[3, 3, 3] = True
    assert checks.enclosed(shell, inside)[0].sum() == 27 and checks.enclosed(shell, ~inside)[0].sum() == 27
    shell[3, 3, 0:3] = False
    assert checks.enclosed(shell)[0].sum() == 0 and checks.enclosed(shell, inside)[0].sum() == 0


def test_enclosed_with_seeds_over_a_box_is_enclosed_with_them_over_the_grid():
    rng = np.random.default_rng(11)
    found = 0  # (trial, least) with a seeded enclosed region: without any the test holds vacuously
    for trial in range(12):
        solid = rng.random((12, 10, 9)) < (0.45 + 0.025 * trial)
        lo = rng.integers(0, 4, size=3)
        hi = lo + rng.integers(2, 6, size=3)
        box = rng.random(tuple(hi - lo)) < 0.6
        whole = np.zeros_like(solid)
        whole[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = box
        for least in (0, 3):
            got, gs = checks.enclosed(solid, box, least, lo)
            want, ws = checks.enclosed(solid, whole, least)
            np.testing.assert_array_equal(got, want)
            np.testing.assert_array_equal(gs, ws)
            found += bool(want.any())
    assert found >= 4
    with pytest.raises(ValueError, match="does not lie in the grid"):
        checks.enclosed(solid, np.ones((3, 3, 3), bool), 0, (10, 0, 0))


def test_count_and_and_the_packed_bits_are_numpys():
    rng = np.random.default_rng(3)
    for shape in [(0, 4, 4), (1, 3, 5), (17, 3, 5), (40, 9, 11)]:
        a, b = rng.random(shape) < 0.5, rng.random(shape) < 0.3
        assert checks.count_and(a, b) == int(np.count_nonzero(a & b))
        assert checks.count_and(a, b, b_not=True) == int(np.count_nonzero(a & ~b))
        w = rng.integers(-2, 3, size=shape).astype(np.int16)
        bits, n = checks._packed_nonzero(w)
        assert np.array_equal(bits, np.packbits(w != 0, axis=None)) and n == int(np.count_nonzero(w))


def test_voxelize_on_one_axis_matches_the_three_axis_vote():
    from vdbmold.analysis.solid import winding_inside

    m = _tm(trimesh.creation.icosphere(3, 10.0))
    g = Grid(0.7, (-13.1, -12.4, -11.9), (40, 38, 36))
    got = checks.voxelize(m, g)
    # the same voxels but where a centre lies on the surface within rounding (none here; allow two)
    assert int((got != winding_inside(m.vertices, m.faces, g)).sum()) <= 2
    assert abs(got.sum() * 0.7**3 - m.volume()) < 0.02 * m.volume()
    small = Grid(0.7, (20.0, 20.0, 20.0), (5, 5, 5))  # a grid the mesh does not reach
    assert not checks.voxelize(m, small).any()


def test_the_checks_voxels_kept_as_bits_over_boxes_give_what_whole_grids_give():
    g = Grid(0.5, (-12.0, -12.0, -12.0), (49, 47, 45))
    box = trimesh.creation.box([6.0, 5.0, 4.0])
    box.apply_translation([7.0, 1.0, 0.5])
    far = trimesh.creation.box([2.0, 2.0, 2.0])
    far.apply_translation([-10.0, -10.0, -10.0])
    meshes = {
        "ball": _tm(trimesh.creation.icosphere(3, 8.0)),
        "box": _tm(box),
        "far": _tm(far),
        "empty": TriMesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64)),
    }
    vox = checks.Voxels(g, meshes)
    whole = {k: checks.voxelize(m, g) for k, m in meshes.items()}
    for k in meshes:
        assert np.array_equal(vox.full(k), whole[k]) and vox.count(k) == int(whole[k].sum())
    for a in meshes:
        for b in meshes:
            assert vox.both(a, b) == int((whole[a] & whole[b]).sum())
    assert vox.both("ball", "box") > 0 and vox.both("ball", "far") == 0
    t = whole["ball"].copy()
    vox.add_to(t, "box")
    assert np.array_equal(t, whole["ball"] | whole["box"])
    vox.remove_from(t, "ball")
    assert np.array_equal(t, whole["box"] & ~whole["ball"])


def test_voxels_prepared_on_threads_are_those_voxelised_one_by_one():
    g = Grid(0.5, (-12.0, -12.0, -12.0), (49, 47, 45))
    meshes = {f"ball {r}": _tm(trimesh.creation.icosphere(3, r)) for r in (3.0, 5.5, 8.0, 10.0)}
    alone, prepared = checks.Voxels(g, meshes), checks.Voxels(g, meshes)
    prepared.prepare(list(meshes))
    assert set(prepared._store) == set(meshes)
    for k in meshes:
        assert np.array_equal(prepared.full(k), alone.full(k)) and prepared.count(k) == alone.count(k)


def test_jobs_in_threads_come_back_in_their_order_and_raise_their_errors():
    import time

    def job(i):
        def run():
            time.sleep(0.05 * (4 - i))  # the first job finishes last
            return i * i

        return run

    assert checks.in_threads([job(i) for i in range(4)]) == [0, 1, 4, 9]
    assert checks.in_threads([job(2)]) == [4] and checks.in_threads([]) == []

    def bad():
        raise ValueError("a broken check")

    with pytest.raises(ValueError, match="a broken check"):
        checks.in_threads([job(1), bad])


def test_walls_at_the_hull_go_to_the_shell_and_slivers_and_crumbs_are_dropped():
    import manifold3d as mf

    g = Grid(1.0, (-20.0, -20.0, -20.0), (41, 41, 41))
    x, y, z = g.centers()
    phi_h = (np.sqrt(x**2 + y**2 + z**2) - 15.0).astype(np.float32)  # H: a ball of 15 mm
    block = mf.Manifold.cube([10, 10, 10], True)
    wall = mf.Manifold.cube([1, 4, 4], True).translate([14.0, 0, 0])  # a membrane wall standing on dH
    sliver = mf.Manifold.cube([4, 4, 0.01], True).translate([0, 12, 0])  # far thinner than a tenth of a voxel
    crumb = mf.Manifold.cube([0.8, 0.8, 0.8], True).translate([0, -9, 0])  # 0.51 mm^3, inside H, away from dH
    parts = mf.Manifold.compose([block, wall, sliver, crumb])
    out, walls, slivers, crumbs = metamold.walls_at_the_hull(parts, phi_h, g, 1.0, crumb=1.0)
    assert out.volume() == pytest.approx(1000.0) and slivers == 1 and len(crumbs) == 1
    assert np.allclose(crumbs[0][0], [0, -9, 0]) and crumbs[0][1] == pytest.approx(0.512)
    # the wall, grown along H's normal (+x here) by PIECE_OVERLAP + 0.3 voxels into the shell
    assert walls.volume() == pytest.approx(16.0 * (1.0 + config.PIECE_OVERLAP + 0.3), rel=1e-6)
    # a crumb at least `crumb` mm^3 is kept (and so is any without the argument)
    for kept in (
        metamold.walls_at_the_hull(parts, phi_h, g, 1.0, crumb=0.5),
        metamold.walls_at_the_hull(parts, phi_h, g, 1.0),
    ):
        assert kept[0].volume() == pytest.approx(1000.0 + 0.512) and kept[2:] == (1, [])
    assert metamold.walls_at_the_hull(block, phi_h, g, 1.0, crumb=1.0) == (block, None, 0, [])


# --- the fields on the voxel lattice --------------------------------------------------------


def test_side_field_of_a_plane_split_is_the_signed_distance_to_the_plane():
    g = Grid(0.5, (0.0, 0.0, 0.0), (24, 6, 7))
    side = np.where(np.arange(24)[:, None, None] < 12, 1, 2).astype(np.int8) * np.ones(g.shape, np.int8)
    side[:, 0, 0] = 0  # unlabelled voxels take their nearest label
    f = fields.side_distance(side, g)
    assert f.dtype == np.float32 and f.shape == g.shape
    x = (np.arange(24) - 11.5) * 0.5  # mm from the interface, halfway between voxels 11 and 12
    inner = slice(6, 18)  # beyond the smoothing's reach of the grid's two ends along x
    assert np.allclose(f[inner], x[inner, None, None], atol=1e-5)
    assert np.all((f < 0) == (np.arange(24)[:, None, None] < 12))
    with pytest.raises(ValueError, match="no labelled voxel"):
        fields.side_distance(np.zeros((3, 3, 3), np.int8), Grid(1.0, (0.0, 0.0, 0.0), (3, 3, 3)))


def _registration_case():
    g = Grid(0.5, (-8.0, -8.0, -8.0), (33, 33, 33))
    x, y, z = g.centers()
    r = np.sqrt(x**2 + y**2 + z**2)
    phi_m = (r - 3.0).astype(np.float32) * np.ones(g.shape, np.float32)
    phi_h = (r - 7.5).astype(np.float32) * np.ones(g.shape, np.float32)
    g0 = (x + 0.3 * y + 0.1 + 0 * z).astype(np.float32)
    g0 = np.where(g0 < 0, np.minimum(g0, -0.01), np.maximum(g0, 0.01)).astype(np.float32)
    return g, phi_m, phi_h, g0, np.array([1.0, 0.2, 0.1])


def test_registration_keeps_every_side():
    g, phi_m, phi_h, g0, sep = _registration_case()
    moved, rep = fields.registration(g0, phi_m, phi_h, g, sep, 0.4, 2.0, 7)
    assert rep["displaced_voxels"] > 5000 and rep["max_displacement_mm"] > 0.05
    assert np.array_equal(moved < 0, g0 < 0)  # the noise never moves the surface across a voxel
    assert not np.array_equal(moved, g0)
    still = fields.registration(g0, phi_m, phi_h, g, sep, 0.0, 2.0, 7)
    assert np.array_equal(still[0], g0) and still[1]["displaced_voxels"] == 0


def test_displace_is_the_numpy_version():
    """The registration kernel against its numpy version (tests/naive.py) on a ball's zone, with
    a steep and a shallow noise (the draft margin cuts the steep one's amplitude), a tight sign
    margin (some voxels clamped), and the grid's border in the zone (one-sided differences)."""
    import naive

    from vdbmold.kernels.noise import _GRAD, displace, permutation

    g, phi_m, phi_h, g0, sep = _registration_case()
    sep = sep / np.linalg.norm(sep)
    rng = np.random.default_rng(3)
    w = rng.random(g.shape).astype(np.float32)
    zone = np.flatnonzero((w > 0.3) & (phi_h < 0.0))
    zone = np.concatenate([zone, [0, g0.size - 1]])  # two corners of the grid too
    origin = np.asarray(g.origin)
    for feature, slope in ((2.0, 100.0), (6.0, 0.05)):
        want, big, clamped, steep = naive.displace(
            g0, w, zone, origin, 0.5, 7, feature, sep, 0.4, 0.8, slope, np.float32(0.05)
        )
        out = g0.copy()
        got = displace(
            g0, w, zone, origin, 0.5, permutation(7), _GRAD, feature, sep, 0.4, 0.8, slope, np.float32(0.05), out
        )
        np.testing.assert_allclose(out, want, rtol=0, atol=1e-6)
        assert got[0] == pytest.approx(big, rel=1e-12)
        assert abs(got[1] - clamped) <= 2 and abs(got[2] - steep) <= 2  # (a margin's last bit may differ)
        assert clamped > 0 and (steep > 0) == (slope > 1)


def test_doubled_keeps_the_values_and_interpolates_linear_fields_exactly():
    rng = np.random.default_rng(0)
    F = rng.normal(size=(5, 6, 7)).astype(np.float32)
    D = fields.doubled(F)
    assert D.shape == (9, 11, 13)
    np.testing.assert_array_equal(D[::2, ::2, ::2], F)
    np.testing.assert_allclose(D[1::2, ::2, ::2], 0.5 * (F[:-1] + F[1:]), rtol=1e-6)
    i, j, k = np.meshgrid(*(np.arange(n, dtype=np.float32) for n in (5, 6, 7)), indexing="ij")
    L = fields.doubled(1.5 * i - 2 * j + 0.25 * k)
    ii, jj, kk = np.meshgrid(*(np.arange(n, dtype=np.float32) / 2 for n in D.shape), indexing="ij")
    np.testing.assert_allclose(L, 1.5 * ii - 2 * jj + 0.25 * kk, atol=1e-5)


@pytest.mark.parametrize("seed", range(4))
def test_complex_counts_agree_with_the_release_proofs_betti_numbers(seed):
    rng = np.random.default_rng(seed)
    s = ndimage.gaussian_filter(rng.random((14, 13, 12)), 1.2) > 0.5
    b0, b1, b2 = release.betti_numbers(
        s, tuple(np.zeros(tuple(n - (a == x) for x, n in enumerate(s.shape)), bool) for a in range(3))
    )
    assert fields.complex_counts(s) == (b0, b0 - b1 + b2)


def _complex_members(D, N):
    from vdbmold.kernels.cubical import _member

    return np.array([_member(N, *p) for p in np.ndindex(D.shape)]).reshape(D.shape)


@pytest.mark.parametrize("seed", range(3))
def test_euler_excess_is_the_smooth_fields_euler_characteristic_over_the_complexs(seed):
    from vdbmold.kernels.cubical import euler_excess

    rng = np.random.default_rng(seed)
    F = (ndimage.gaussian_filter(rng.normal(size=(10, 9, 11)), 0.8) * 3 + 0.1).astype(np.float32)
    D = fields.doubled(F)
    N = F < 0
    ex = euler_excess(D, N)
    assert ex.shape == F.shape and ex.any()
    # the complex's doubled set: D < 0 at the points whose cell is all in N ...
    own = (D < 0) & _complex_members(D, N)
    assert fields.complex_counts(own)[1] == fields.complex_counts(N)[1]
    # ... and the excess counts what the smooth field adds
    assert int(ex.sum()) == fields.complex_counts(D < 0)[1] - fields.complex_counts(own)[1]
    assert not euler_excess(np.where(own, -1.0, 1.0).astype(np.float32), N).any()


def test_topology_places_find_a_handle_the_smooth_field_makes():
    F = np.full((14, 14, 12), 1.0, np.float32)
    F[2:12, 2:4, 3:9] = -1.0  # a C of voxels: bottom arm ...
    F[2:4, 2:12, 3:9] = -1.0  # ... left arm ...
    F[2:12, 10:12, 3:9] = -1.0  # ... top arm ...
    F[10:12, 7:10, 3:9] = -1.0  # ... right arm down to y = 9 ...
    F[8:10, 4:6, 3:9] = -1.0  # ... and a stub up from the bottom arm to y = 5
    F[9, 6, 3:9] = -1.0  # the stub reaches (9, 6); the arm starts at (10, 7): one grid line apart
    F[10, 6, 3:9] = 0.02
    F[9, 7, 3:9] = 0.02  # the square's other two voxels barely outside
    N = F < 0
    assert fields.complex_counts(N) == (1, 1)  # a ball
    D = fields.doubled(F)
    assert fields.complex_counts(D < 0) == (1, 0)  # the smooth field's ring
    places, n, excess = fields.topology_places(D, F)
    assert (n, excess) == (1, -1)
    assert places[9:11, 6:8].any() and not places[2:4, 2:12].any()  # at the line, not elsewhere
    pf = silicone.PieceFields(
        k=1,
        box=(slice(None),) * 3,
        grid=Grid(0.5, (0.0, 0.0, 0.0), D.shape),
        edges=[np.zeros((0, 3), np.int64)] * 3,
        g=F,
        phi_m=np.full(F.shape, 100.0, np.float32),
        phi_h=np.full(F.shape, -100.0, np.float32),
        unreached=np.zeros(F.shape, bool),
        h=1.0,
        wall=0.5,
    )
    D2, left = silicone.find_reach(pf)
    assert left == 0 and pf.places >= 1
    assert fields.complex_counts(D2 < 0) == (1, 1)
    assert np.array_equal(D2[::2, ::2, ::2] < 0, N)  # every voxel keeps its sign
    # a field without such a place: none found, nothing changed
    assert fields.topology_places(fields.doubled(np.where(N, -1.0, 1.0).astype(np.float32)), F)[1] == 0


def test_count_components_matches_scipy_labels():
    from vdbmold.kernels.components import count_components

    rng = np.random.default_rng(8)
    for p in (0.2, 0.35, 0.5, 0.7):
        m = rng.random((15, 9, 11)) < p
        assert count_components(m) == ndimage.label(m)[1]
    m = np.zeros((6, 5, 7), bool)
    m[1, 1, 1:3] = m[1, 2, 2:5] = True  # runs overlapping in one row apart: one component
    m[3, 1, 1] = m[3, 1, 3] = True  # two runs in one row with a gap: two more
    m[:, :, 6] = True  # a whole plane at the end of every row
    assert count_components(m) == ndimage.label(m)[1] == 4
    assert count_components(np.zeros((3, 4, 5), bool)) == 0


def _square_ring(n=24):
    x = np.arange(n)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    ring = (
        (X >= 4)
        & (X <= 19)
        & (Y >= 4)
        & (Y <= 19)
        & (Z >= 8)
        & (Z <= 15)
        & ~((X >= 9) & (X <= 14) & (Y >= 9) & (Y <= 14))
    )
    F = np.where(ring, -(ndimage.distance_transform_edt(ring) - 0.5), ndimage.distance_transform_edt(~ring) - 0.5)
    return ring, F.astype(np.float32)


def _genus_counts(m):
    c = counts(from_manifold(m))
    return c.bodies, c.euler


def test_a_membrane_slit_makes_a_ring_a_ball():
    ring, F = _square_ring()
    g = Grid(1.0, (0.0, 0.0, 0.0), F.shape)
    assert _genus_counts(field_manifold(F, g, method="mc")) == (1, 0)
    # cut the y-edges across the ring's left arm: the voxel complex becomes a ball ...
    cy = np.zeros((24, 23, 24), bool)
    cy[4:9, 11, 8:16] = True
    cuts = (np.zeros((23, 24, 24), bool), cy, np.zeros((24, 24, 23), bool))
    assert release.betti_numbers(ring, cuts) == (1, 0, 0)
    # ... and so does the piece's surface on the doubled lattice, slit and all
    D = fields.doubled(F)
    edges = [np.zeros((0, 3), np.int64), np.argwhere(cy), np.zeros((0, 3), np.int64)]
    assert fields.cut_membranes(D, F, edges, 1.0, 0.5) > 0
    m = field_manifold(D, Grid(0.5, g.origin, D.shape), method="mc")
    assert _genus_counts(m) == (1, 2)
    assert m.volume() < ring.sum() and m.volume() > 0.9 * ring.sum() - 0.5 * 40 * 1.0


def test_a_staircase_membrane_cuts_the_ring_too():
    ring, F = _square_ring()
    cx, cy = np.zeros((23, 24, 24), bool), np.zeros((24, 23, 24), bool)
    for x in range(4, 9):
        y = 10 + (x - 4) // 2
        cy[x, y, 8:16] = True
        if x < 8 and 10 + (x + 1 - 4) // 2 != y:
            cx[x, y + 1, 8:16] = True
    assert release.betti_numbers(ring, (cx, cy, np.zeros((24, 24, 23), bool))) == (1, 0, 0)
    D = fields.doubled(F)
    fields.cut_membranes(D, F, [np.argwhere(cx), np.argwhere(cy), np.zeros((0, 3), np.int64)], 1.0, 0.5)
    assert _genus_counts(field_manifold(D, Grid(0.5, (0.0, 0.0, 0.0), D.shape), method="mc")) == (1, 2)


def test_separate_keeps_voxels_that_touch_across_an_edge_apart():
    inside = np.zeros((8, 8, 8), bool)
    inside[3, 3, 2:6] = True
    inside[4, 4, 2:6] = True  # two rods sharing only grid edges (checkerboard faces)
    F = np.where(inside, -0.5, 0.5).astype(np.float32)
    out, changed = fields.separate(F, 1.0)
    assert changed > 0
    assert np.all((out < 0) == inside)  # the signs are the voxels' own
    m = field_manifold(out, Grid(1.0, (0.0, 0.0, 0.0), F.shape), method="mc")
    assert counts(from_manifold(m)).bodies == 2


def test_ambiguous_corners_are_only_where_the_voxels_are_ambiguous():
    s = np.zeros((6, 6, 6), bool)
    s[1:4, 1:4, 1:4] = True  # a cube of voxels: nothing ambiguous
    assert not fields.ambiguous_corners(s).any()
    s[4, 4, 4] = True  # touches the cube at one corner only: one ambiguous cell
    mark = fields.ambiguous_corners(s)
    assert mark.sum() == 8 and mark[3:5, 3:5, 3:5].all()


@pytest.mark.parametrize("seed", range(3))
def test_fabrication_kernels_match_naive_versions_cell_by_cell(seed):
    import naive

    from vdbmold.kernels.ambiguity import ambiguity_marks, separate_field
    from vdbmold.kernels.cubical import cubical_counts
    from vdbmold.kernels.resampling import doubled_field

    rng = np.random.default_rng(seed)
    shape = (7, 6, 8) if seed else (1, 5, 4)  # a grid one voxel thin too
    for smooth in (0.0, 0.9):  # noise (every kind of ambiguity) and blobs
        f = rng.normal(size=shape)
        if smooth:
            f = ndimage.gaussian_filter(f, smooth)
        s = f < 0
        np.testing.assert_array_equal(ambiguity_marks(s), naive.ambiguous_corners(s))
        assert cubical_counts(s) == naive.cubical_counts(s)
        F = f.astype(np.float32)
        np.testing.assert_array_equal(doubled_field(F), naive.doubled(F))  # the same float32 steps
        mark = naive.ambiguous_corners(F < 0)
        want = F.copy()
        want[mark] = np.where(F[mark] < 0, -0.02, 0.5).astype(np.float32)
        got = F.copy()
        assert separate_field(got, np.float32(-0.02), np.float32(0.5)) == mark.sum()
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("seed", range(3))
def test_the_piece_region_field_is_the_numpy_maxima(seed):
    import naive

    from vdbmold.kernels.part_fields import piece_region_field

    rng = np.random.default_rng(seed)
    shape = (9, 7, 8) if seed else (1, 5, 4)
    # values on a coarse ladder, so that ties and zeros occur, and the sign margins decide
    g, pm, ph = (rng.integers(-4, 5, size=shape).astype(np.float32) * np.float32(0.125) for _ in range(3))
    un = rng.random(shape) < 0.2
    for layer in (np.float32(0.0), np.float32(0.125)):
        args = (np.float32(0.25), layer, np.float32(0.375), np.float32(0.0625))
        got = piece_region_field(g, pm, ph, un, *args)
        want = naive.piece_region_field(g, pm, ph, un, *args)
        assert got.dtype == np.float32
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("seed", range(3))
def test_outside_zone_raises_the_doubled_points_of_no_zone_voxel(seed):
    import naive

    from vdbmold.kernels.part_fields import outside_zone

    rng = np.random.default_rng(seed)
    shape = (6, 7, 5) if seed else (1, 4, 3)
    zone = rng.random(shape) < (0.3 if seed < 2 else 0.0)
    D = rng.normal(size=tuple(2 * n - 1 for n in shape)).astype(np.float32)
    want = D.copy()
    out = ~naive.doubled_zone(zone)
    want[out] = np.maximum(want[out], np.float32(0.7))
    assert outside_zone(D, zone, np.float32(0.7)) == out.sum()
    np.testing.assert_array_equal(D, want)


@pytest.mark.parametrize("seed", range(3))
def test_complex_signs_are_the_numpy_versions(seed):
    import naive

    from vdbmold.kernels.meshing import complex_signs

    rng = np.random.default_rng(seed)
    shape = (6, 7, 5) if seed else (1, 4, 3)  # one of them a voxel thin
    inside = rng.random(shape) < 0.6
    zone = rng.random(shape) < (0.3 if seed < 2 else 0.0)
    D = rng.normal(size=tuple(2 * n - 1 for n in shape)).astype(np.float32)
    want = D.copy()
    n = naive.complex_signs(want, inside, zone, np.float32(0.1))
    assert complex_signs(D, inside, zone, np.float32(0.1)) == n
    assert (n > 0) == (seed < 2)
    np.testing.assert_array_equal(D, want)


@pytest.mark.parametrize("slab", [1, 3, 32, 1000])
def test_marching_cubes_by_slabs_is_scikit_images(slab):
    from scipy.spatial import cKDTree
    from skimage import measure

    from vdbmold.kernels.meshing import lift_near_zero
    from vdbmold.parts.meshes import marching_cubes

    rng = np.random.default_rng(slab)
    f = ndimage.gaussian_filter(rng.normal(size=(23, 31, 19)), 1.5).astype(np.float32)
    f -= np.float32(np.median(f))
    for a in range(3):  # outside at the border: a closed surface
        f[(slice(None),) * a + (0,)] = f[(slice(None),) * a + (-1,)] = 1.0
    lift_near_zero(f, np.float32(1e-6))
    v0, f0, _, _ = measure.marching_cubes(f, 0.0, allow_degenerate=False)
    v, faces = marching_cubes(f, slab)
    assert len(v) == len(v0) and len(faces) == len(f0) > 1000
    d, idx = cKDTree(v0).query(v)
    assert d.max() < 1e-4 and len(np.unique(idx)) == len(v0)  # float32 rounding apart, the vertices

    def canon(fc):  # each face from its least vertex, orientation kept; sorted
        r = np.argmin(fc, axis=1)
        fc = np.stack([fc[np.arange(len(fc)), (r + i) % 3] for i in range(3)], axis=1)
        return fc[np.lexsort(fc.T[::-1])]

    np.testing.assert_array_equal(canon(idx[faces]), canon(f0.astype(np.int64)))


def test_lift_near_zero_moves_the_values_next_to_zero_only():
    from vdbmold.kernels.meshing import lift_near_zero

    f = np.array([[[-1e-3, -1e-5, 0.0, 1e-5, 1e-3, -2e-4, 2e-4]]], dtype=np.float32)
    assert lift_near_zero(f, np.float32(2e-4)) == 3
    np.testing.assert_array_equal(f.ravel(), np.float32([-1e-3, 2e-4, 2e-4, 2e-4, 1e-3, -2e-4, 2e-4]))


def test_resample_off_the_lattice_is_scipys_trilinear_interpolation():
    rng = np.random.default_rng(3)
    F = rng.normal(size=(9, 7, 8)).astype(np.float32)
    src = Grid(1.0, (0.0, 0.0, 0.0), F.shape)
    dst = Grid(0.7, (-1.3, 0.2, 0.45), (16, 11, 14))  # beyond src on every side: border values
    x = np.stack(np.meshgrid(*(dst.axis(a) for a in range(3)), indexing="ij"), axis=-1).reshape(-1, 3)
    want = ndimage.map_coordinates(F, src.world_to_index(x).T, order=1, mode="nearest").reshape(dst.shape)
    np.testing.assert_allclose(fields.resample(F, src, dst, fill=9.0), want, rtol=1e-5, atol=1e-5)
    # on a shared lattice, a copy with `fill` beyond src
    same = fields.resample(F, src, Grid(1.0, (-2.0, 1.0, 0.0), (12, 5, 8)), fill=9.0)
    assert np.all(same[:2] == 9.0) and np.array_equal(same[2:11, :, :], F[:, 1:6, :])


# --- exact primitives ---------------------------------------------------------------------------


def test_the_hull_of_a_cube_is_its_rounded_offset():
    a, r = 20.0, 5.0
    box = _box((0, 0, 0), (a, a, a))
    H = prism.hull_manifold(box.vertices, r, 0.01)
    want = a**3 + 6 * a**2 * r + 3 * np.pi * a * r**2 + 4 / 3 * np.pi * r**3
    assert H.volume() == pytest.approx(want, rel=5e-3)
    assert H.volume() <= want  # inscribed polygons
    c = counts(from_manifold(H))
    assert (c.closed, c.manifold, c.bodies, c.euler) == (True, True, 1, 2)


def test_a_cylinder_is_closed_and_has_its_volume():
    m = channels.cylinder(np.zeros(3), np.array([0.0, 0.0, 30.0]), 2.5, segments=64)
    c = counts(from_manifold(m))
    assert (c.closed, c.manifold, c.oriented, c.bodies, c.euler) == (True, True, True, 1, 2)
    assert c.volume == pytest.approx(np.pi * 2.5**2 * 30.0, rel=2e-3)


def test_a_silicone_channel_whose_cylinder_cuts_its_piece_is_blocked():
    """A silicone channel's axis that misses its piece by less than the channel's radius still
    cuts the piece (its hole would groove the container's wall beside the cavity): the piece's
    inside test counts it, as the object's test does for the resin channels, and the channel is
    routed clear of the piece by its radius."""
    g = Grid(1.0, (0.0, 0.0, 0.0), (40, 40, 40))
    sides = np.zeros(g.shape, np.int8)
    sides[5:35, 5:35, 5:15] = 1  # piece 1: a slab, its top voxels at z = 14
    sides[5:35, 22:27, 15:31] = 1  # and a ridge on it, 2 mm beside the channel's axis
    start, up, radius = np.array([20.0, 20.0, 14.5]), np.array([0.0, 0.0, 1.0]), 2.5
    axis = start + np.arange(3.5, 20.0, 0.5)[:, None] * up
    assert not np.any(sides[tuple(np.rint(g.world_to_index(axis)).astype(np.int64).T)])  # the axis misses it
    inside = channels.piece_inside(sides, 1, g)
    assert inside(axis, radius).any()  # the cylinder does not
    assert not inside(axis, 1.5).any()  # a channel thinner than the gap does not cut it either
    P = prism.prism(np.array([[x, y, z] for x in (0, 39) for y in (0, 39) for z in (0, 39)], float), up, 2.0)
    d, L, clear, tilt = channels.route(start, up, P, radius, inside, 0.5, config.CHANNEL_BEYOND_WALL)
    assert clear and tilt > 0 and d[1] < 0  # tilted away from the ridge
    piece = g.index_to_world(np.argwhere(sides == 1))
    t = np.arange(radius + 1.0, L, 0.5)
    along = start + t[:, None] * d
    gap = np.min(np.linalg.norm(along[:, None, :] - piece[None, :, :], axis=2))
    assert gap > radius - 0.5 * np.sqrt(3)  # (within the half diagonal of the voxel a point rounds to)


def test_air_pockets_closer_than_the_merge_distance_share_the_higher_ones_vent():
    """vent_points: pockets snap to the cavity's surface, highest first; one within the pour
    hole's reach is its, one within VENT_MERGE_MM of a kept vent shares it, others get their own."""
    surface = np.array([[x, 0.0, z] for x in np.arange(0.0, 40.0, 0.5) for z in (0.0, 1.0, 2.0)])
    up = np.array([0.0, 0.0, 1.0])
    pour = np.array([0.0, 0.0, 2.0])
    pockets = [
        [2.0, 0.3, 1.9],  # 2 mm from the pour hole (within its 5 mm): the pour hole's
        [20.0, 0.1, 0.9],  # the lower of a pair 2.24 mm apart: shares the vent at x = 22
        [22.0, 0.0, 2.1],
        [26.0, 0.0, 2.0],  # 4 mm from x = 22: a vent of its own
    ]
    taken = [pour]
    got = channels.vent_points(surface, pockets, up, taken, 5.0)
    assert [(p.tolist(), n) for p, n in got] == [([22.0, 0.0, 2.0], 2), ([26.0, 0.0, 2.0], 1)]
    assert len(taken) == 3
    assert config.VENT_MERGE_MM == 3.0
    assert channels.vent_points(surface, [], up, [pour], 5.0) == []


def test_the_prism_contains_the_hull_and_stands_on_its_axis():
    H = _tm(trimesh.creation.icosphere(2, 30.0))
    P = prism.prism(H.vertices, np.array([0.0, 0.0, 1.0]), 5.0)
    assert np.all(P.sdf(H.vertices) <= -5.0 + 1e-6)
    assert P.high - P.low == pytest.approx(60.0 + 10.0, abs=1e-6)


def test_to_manifold_refuses_an_open_mesh_and_says_why():
    with pytest.raises(NotManifold, match="manifold3d refuses it"):
        to_manifold(MESHES["open box"]())
    with pytest.raises(NotManifold, match="no triangles"):
        to_manifold(TriMesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64)))


def test_a_consumed_surface_makes_the_same_manifold_and_is_let_go():
    # a torus's signed distance on a grid, meshed by marching cubes like the pieces' fields
    g = Grid(1.0, (-24.0, -24.0, -10.0), (49, 49, 21))
    x, y, z = g.centers()
    field = np.sqrt((np.hypot(x, y) - 15.0) ** 2 + z**2) - 5.0
    field = field.astype(np.float32)
    kept = field_surface(field, g, method="mc")
    used = field_surface(field, g, method="mc")
    a = surface_manifold(kept, 1.0, "mc")
    b = surface_manifold(used, 1.0, "mc", consume=True)
    assert len(kept.faces) > 1000 and len(used.faces) == 0 and len(used.vertices) == 0
    assert (a.num_tri(), a.genus()) == (b.num_tri(), 1)
    assert b.volume() == pytest.approx(a.volume(), rel=1e-12)
    assert b.volume() == pytest.approx(2 * np.pi**2 * 15.0 * 5.0**2, rel=0.02)


# --- files ----------------------------------------------------------------------------------------


def test_stl_round_trip_and_repeatable_bytes(tmp_path):
    m = MESHES["torus"]()
    export.write_stl(tmp_path / "a.stl", m)
    back = export.read_stl(tmp_path / "a.stl")
    assert len(back.faces) == len(m.faces)
    np.testing.assert_allclose(back.vertices[back.faces], m.vertices[m.faces], atol=1e-4)
    c = counts(back)
    assert (c.closed, c.manifold, c.euler) == (True, True, 0)
    assert export.stl_bytes(m) == (tmp_path / "a.stl").read_bytes()
    assert struct.unpack("<I", export.stl_bytes(m)[80:84])[0] == len(m.faces)


def test_read_stl_refuses_what_is_not_an_stl(tmp_path):
    (tmp_path / "x.stl").write_text("not a mesh at all")
    with pytest.raises(InputError, match="not a readable STL"):
        export.read_stl(tmp_path / "x.stl")


def test_3mf_and_glb_hold_every_object():
    a, b = MESHES["box"](), MESHES["torus"]()
    objs = [("a", a, (1.0, 0.0, 0.0, 1.0)), ("b", b, (0.0, 1.0, 0.0, 0.5))]
    data = export.threemf_bytes([o[:2] for o in objs])
    assert data == export.threemf_bytes([o[:2] for o in objs])
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        assert {"[Content_Types].xml", "_rels/.rels", "3D/3dmodel.model"} <= set(z.namelist())
        root = ET.fromstring(z.read("3D/3dmodel.model"))
    ns = {"m": "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"}
    got = [
        (len(o.findall(".//m:vertex", ns)), len(o.findall(".//m:triangle", ns)))
        for o in root.findall(".//m:object", ns)
    ]
    assert sorted(got) == sorted([(len(a.vertices), len(a.faces)), (len(b.vertices), len(b.faces))])
    glb = export.glb_bytes(objs)
    magic, version, length = struct.unpack("<4sII", glb[:12])
    assert (magic, version, length) == (b"glTF", 2, len(glb))
    n = struct.unpack("<I", glb[12:16])[0]
    doc = json.loads(glb[20 : 20 + n])
    assert [m["name"] for m in doc["meshes"]] == ["a", "b"]


def test_print_pose_lays_a_part_on_a_face_of_its_own():
    m = _box((3, -2, 5), (10, 20, 4))
    placed, _, down = export.print_pose(m)
    assert placed.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert np.ptp(placed.vertices[:, 2]) == pytest.approx(4.0, abs=1e-6)  # the largest face down
    assert abs(abs(down[2]) - 1.0) < 1e-9


# --- whole designs ------------------------------------------------------------------------------


def _write(tmp_path_factory, name, v, f):
    p = tmp_path_factory.mktemp(name) / f"{name}.stl"
    shapes.write_stl(p, v, f)
    return p


@pytest.fixture(scope="module")
def sphere_file(tmp_path_factory):
    m = trimesh.creation.icosphere(4, R_SPHERE)
    return _write(tmp_path_factory, "sphere", m.vertices, m.faces)


@pytest.fixture(scope="module")
def sphere(sphere_file):
    return pipeline.run(sphere_file, FAST)


@pytest.fixture(scope="module")
def sphere_voxel(sphere_file):
    return pipeline.run(sphere_file, dict(FAST, booleans="voxel"))


def _failed(d):
    return [f"{c['name']}: {c['detail']}" for c in d.fabrication_json["checks"] if not c["ok"]]


def test_every_part_of_a_sphere_is_sound(sphere):
    pj, fj = sphere.parts_json, sphere.fabrication_json
    assert _failed(sphere) == [] and fj["ok"]
    assert {"silicone_1", "silicone_2", "shell_1", "shell_2", "metamold_1", "metamold_2", "pin_1"} <= set(pj)
    for name, e in pj.items():
        c = e["checks"]
        assert (c["closed"], c["manifold"], c["oriented"], c["bodies"]) == (True, True, True, 1), name
    for k in (1, 2):
        assert pj[f"silicone_{k}"]["boolean"]["path"] == "exact"  # a clean closed input
        assert pj[f"silicone_{k}"]["euler_channels_plugged"] == 2
        assert pj[f"silicone_{k}"]["silicone_g"] == pytest.approx(pj[f"silicone_{k}"]["silicone_ml"] * 1.15, abs=0.1)


def test_the_silicone_of_a_sphere_is_the_shell_between_two_spheres(sphere):
    """H is the sphere grown by the silicone thickness (inscribed polygons): the pieces, the slits
    and the channels fill the space between it and the object."""
    t = sphere.params["silicone_thickness"]
    want = 4 / 3 * np.pi * ((R_SPHERE + t) ** 3 - R_SPHERE**3) / 1000
    fill = sphere.fabrication_json["fill"]
    assert fill["hull_cm3"] == pytest.approx(4 / 3 * np.pi * (R_SPHERE + t) ** 3 / 1000, rel=0.03)
    assert fill["silicone_cm3"] == pytest.approx(want, rel=0.04)
    assert abs(fill["unfilled_share"]) <= config.FILL_TOLERANCE
    # resin in the cast: the sphere's volume (the icosphere's, exactly) and the pour channel
    assert sphere.fabrication_json["resin_ml"] == pytest.approx(
        counts(_tm(trimesh.creation.icosphere(4, R_SPHERE))).volume / 1000, abs=0.01
    )


def test_the_exact_cavity_is_the_input_and_the_voxel_one_within_a_voxel(sphere, sphere_voxel):
    h = sphere.grid.voxel_size
    ex, vx = sphere.fabrication_json["fidelity"], sphere_voxel.fabrication_json["fidelity"]
    assert ex["paths"] == ["exact"] and vx["paths"] == ["voxel"]
    assert ex["mean_mm"] < 0.02 * h and ex["beyond_band"] == 0
    assert vx["mean_mm"] < 0.1 * h and vx["max_mm"] < 0.5 * h and vx["beyond_band"] == 0
    assert _failed(sphere_voxel) == []
    for k in (1, 2):
        a, b = sphere.parts_json[f"silicone_{k}"], sphere_voxel.parts_json[f"silicone_{k}"]
        assert b["boolean"] == {"path": "voxel", "why": "--booleans voxel"}
        # the two paths differ only at the cavity: by less than a tenth of a voxel over its area
        cavity = 4 * np.pi * R_SPHERE**2 / 2
        assert abs(a["volume_cm3"] - b["volume_cm3"]) * 1000 < 0.1 * h * cavity


def test_the_sphere_mold_holds_its_casts(sphere):
    """Shell k with metamold k holds piece k's cavity and nothing else, open at its pour hole; the
    mold of shells and pieces holds the object's, open at the resin's."""
    fj = sphere.fabrication_json
    assert {c["part"] for c in fj["pour_holes"]} == {"resin", "silicone_1", "silicone_2"}
    assert all(c["clear"] for c in fj["pour_holes"])
    assert len(fj["closure"]["bolts"]) >= config.MIN_BOLTS
    for k in (1, 2):
        c = fj["containers"][f"shell_{k} + metamold_{k}"]
        assert c["cavities"] == 1 and c["open_through_pour_hole"]
        assert c["mismatch_share"] <= config.CONTAINER_TOLERANCE
        assert c["piece_cm3"] == pytest.approx(sphere.parts_json[f"silicone_{k}"]["volume_cm3"], rel=0.03)
    a = fj["assembly"]
    assert a["enclosed_when_plugged"] and a["open_through_pour_hole"]
    assert a["cavity_cm3"] == pytest.approx(a["object_cm3"], rel=0.03)


def test_shell_metamold_and_piece_fill_the_prism(sphere):
    """Casting piece k, shell half k and metamold k hold it: the three fill the prism with its
    flange, but for the bolt holes, the pins' sockets and the channels (a few cm^3)."""
    P_fl = sphere.parts_report["_internal"]["P_fl"].volume() / 1000
    for k in (1, 2):
        v = sum(sphere.parts_json[f"{n}_{k}"]["volume_cm3"] for n in ("shell", "metamold", "silicone"))
        assert v == pytest.approx(P_fl, rel=0.02)
        assert v < P_fl


@pytest.mark.parametrize("name", ["torus", "linked_rings"])
def test_the_pieces_around_handles_are_balls(tmp_path_factory, name):
    v, f = shapes.torus(30.0, 10.0) if name == "torus" else shapes.linked_rings()
    d = pipeline.run(_write(tmp_path_factory, name, v, f), FAST)
    assert _failed(d) == []
    for k in (1, 2):
        assert d.parts_json[f"silicone_{k}"]["euler_channels_plugged"] == 2
    if name == "linked_rings":  # membranes: cut into the pieces as slits
        assert d.membrane_report["membrane_area_mm2"] > 0
        assert d.fabrication_json["fill"]["slits_and_gaps_cm3"] > 0
        # two bodies, no runner between them: a resin pour hole each, at its top
        holes = [c for c in d.fabrication_json["pour_holes"] if c["part"] == "resin"]
        assert len(holes) == 2 and all(c["clear"] for c in holes)
        assert sum(v["kind"] == "pour hole" and v["part"] == "resin" for v in d.pouring["vents"]) == 2
        assert d.gaps["bodies"] == 2


def test_a_split_piece_is_the_whole_regions_piece(tmp_path_factory, monkeypatch):
    """The exact path meshes a piece's region on the doubled lattice near the parting surface and
    the slits only, and coarse through the object and beyond H (silicone.split): within H less
    the object it is the same region, so the pieces are the same but for the simplification
    (MC_SIMPLIFY of a doubled voxel over their faces), and balls."""
    v, f = shapes.linked_rings()
    path = _write(tmp_path_factory, "rings_split", v, f)
    split = pipeline.run(path, FAST)
    monkeypatch.setattr(config, "PIECE_SPLIT", False)
    whole = pipeline.run(path, FAST)
    h = split.grid.voxel_size
    assert _failed(split) == [] and "split_failed" not in split.parts_report
    for k in (1, 2):
        reach = split.parts_report["complex_reach"][k]
        assert 0 < reach["split"]["fine_voxel_share"] < 1, reach
        assert "split" not in whole.parts_report["complex_reach"][k]
        a, b = split.parts[f"silicone_{k}"], whole.parts[f"silicone_{k}"]
        assert split.parts_json[f"silicone_{k}"]["euler_channels_plugged"] == 2
        xor = (a.manifold - b.manifold).volume() + (b.manifold - a.manifold).volume()
        assert xor < config.MC_SIMPLIFY * h / 2 * a.mesh.area(), (k, xor)


def test_a_split_piece_that_fails_its_checks_is_made_whole(sphere_file, monkeypatch):
    """Where a split piece fails its checks, its region is meshed whole on the doubled lattice and
    the piece is made again on the exact path; the report says why (split_failed)."""
    pending = []
    split, problems = silicone.split, verify.piece_problems

    def split_and_note(pf):
        zones = split(pf)
        pending.append(zones is not None)
        return zones

    def failing_once_split(*args):
        out, mesh, plugged = problems(*args)
        if pending and pending.pop():
            return ["forced"] + out, mesh, plugged
        return out, mesh, plugged

    monkeypatch.setattr(silicone, "split", split_and_note)
    monkeypatch.setattr(verify, "piece_problems", failing_once_split)
    d = pipeline.run(sphere_file, FAST)
    assert d.parts_report["split_failed"] == {1: "forced", 2: "forced"}
    assert _failed(d) == []
    for k in (1, 2):
        assert "split" not in d.parts_report["complex_reach"][k]
        assert d.parts_json[f"silicone_{k}"]["boolean"]["path"] == "exact"
        assert d.parts_json[f"silicone_{k}"]["euler_channels_plugged"] == 2


def test_a_scan_takes_the_voxel_path_and_exact_refuses_it(tmp_path_factory):
    m = trimesh.creation.icosphere(4, R_SPHERE)
    f = m.faces[m.vertices[m.faces].mean(axis=1)[:, 2] < 0.9 * R_SPHERE]  # a hole on top
    p = _write(tmp_path_factory, "open_sphere", m.vertices, f)
    d = pipeline.run(p, FAST)
    assert _failed(d) == []
    for k in (1, 2):
        b = d.parts_json[f"silicone_{k}"]["boolean"]
        assert b["path"] == "voxel" and "repairs" in b["why"]
    with pytest.raises(StageError, match="--booleans voxel"):
        pipeline.run(p, dict(FAST, booleans="exact"))


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"booleans": "fast"}, "booleans must be one of"),
        ({"pour_diameter": 0}, "pour-diameter must be in"),
        ({"membrane_wall": 0.1}, "membrane-wall must be in"),
        ({"bolt_diameter": 6, "flange_width": 10}, "flange-width must be at least"),
        ({"plate_thickness": -1}, "plate-thickness must be in"),
        ({"seed": 1.5}, "seed must be a whole number"),
        ({"registration": "yes"}, "registration must be true or false"),
    ],
)
def test_bad_fabrication_parameters_are_refused_by_name(sphere_file, bad, message):
    with pytest.raises(InputError, match=message):
        pipeline.run(sphere_file, dict(FAST, **bad))


def test_check_reads_the_parts_back_and_finds_a_broken_one(default_design, tmp_path):
    folder, _ = default_design
    r = run_cli("check", folder)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "parts:" in r.stdout and "FAILED" not in r.stdout
    broken = tmp_path / "broken"
    shutil.copytree(folder, broken)
    m = export.read_stl(broken / "silicone_1.stl")
    export.write_stl(broken / "silicone_1.stl", TriMesh(m.vertices, m.faces[: len(m.faces) // 2]))
    r = run_cli("check", broken)
    assert r.returncode == 3
    assert "FAILED silicone_1" in r.stdout


def test_wall_thickness_of_a_box_is_its_sides_up_to_the_probe():
    """Every ray from a face of a 6 x 14 x 40 mm box crosses it to the opposite face: the
    thickness is the side across that face (less the 1e-4 mm the rays start inside), and the
    probe's depth where that is longer."""
    b = trimesh.creation.box((6.0, 14.0, 40.0))
    for _ in range(3):
        b = b.subdivide()
    box = _tm(b)
    th, pts = verify.thickness(box, 500)
    assert len(th) == 500
    side = np.where(np.isclose(np.abs(pts[:, 0]), 3.0), 6.0, np.where(np.isclose(np.abs(pts[:, 1]), 7.0), 14.0, 40.0))
    want = np.where(side > config.WALL_PROBE, config.WALL_PROBE, side - 1e-4)
    np.testing.assert_allclose(th, want, atol=1e-9)
    assert set(np.round(th, 3)) == {6.0, 14.0, config.WALL_PROBE}


def test_wall_thickness_of_a_hollow_ball_is_its_shell():
    """A ball of radius 10 with a concentric void of radius 7 (an inward-facing inner sphere):
    from the outer face the ray meets the void after about 3 mm, from the inner face it crosses
    the shell (about 3 mm too, within the facets' sag)."""
    outer = trimesh.creation.icosphere(4, 10.0)
    inner = trimesh.creation.icosphere(4, 7.0)
    inner.invert()
    m = _tm(trimesh.util.concatenate([outer, inner]))
    th, pts = verify.thickness(m, 2000)
    r = np.linalg.norm(pts, axis=1)
    assert np.all(np.abs(th - 3.0) < 0.06), (th.min(), th.max())
    assert (r > 8.5).any() and (r < 8.5).any()


@pytest.mark.parametrize("seed", [0, 1])
def test_first_hits_are_the_numpy_versions(seed):
    """The BVH's first hits against every triangle tested at once (tests/naive.py): a torus and
    a large slanted triangle (it spans the whole hierarchy's box), segments from random points in
    random directions, some starting on a triangle (tmin leaves that one out), some missing all."""
    import naive

    from vdbmold.kernels.rays import build_bvh, first_hits

    rng = np.random.default_rng(seed)
    tor = trimesh.creation.torus(12.0, 4.0, major_sections=40, minor_sections=20)
    big = np.array([[[-30.0, -30.0, -8.0], [30.0, -25.0, 9.0], [0.0, 35.0, 2.0]]])
    tri = np.ascontiguousarray(np.concatenate([tor.vertices[tor.faces], big]))
    o = rng.uniform(-20, 20, (400, 3))
    o[:50] = tri[rng.integers(0, len(tri), 50)].mean(axis=1)  # on a triangle
    v = rng.normal(size=(400, 3)) * rng.uniform(1, 30, (400, 1))
    got = first_hits(tri, *build_bvh(tri), o, v, 1e-9)
    want = naive.first_hits(tri, o, v, 1e-9)
    assert np.array_equal(np.isfinite(got), np.isfinite(want))
    assert 50 < np.isfinite(want).sum() < 400
    np.testing.assert_allclose(got[np.isfinite(got)], want[np.isfinite(want)], rtol=1e-12)
    # a leaf of one triangle, and every triangle at one centroid, are hierarchies too
    one = tri[-1:].copy()
    np.testing.assert_allclose(first_hits(one, *build_bvh(one), o, v, 1e-9), naive.first_hits(one, o, v, 1e-9))
    same = np.repeat(tri[-1:], 9, axis=0)
    np.testing.assert_allclose(first_hits(same, *build_bvh(same), o, v, 1e-9), naive.first_hits(same, o, v, 1e-9))
