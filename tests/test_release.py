"""Betti numbers of pieces with cuts, the membrane test, and `vdbmold check`."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from naive import betti_numbers as naive_betti
from naive import edge_cells
from scipy import ndimage

from vdbmold import pipeline
from vdbmold.analysis import release
from vdbmold.analysis.release import (
    betti_numbers,
    cut_to_ball,
    flip_label_islands,
    make_release,
    pack_cuts,
    parting_of,
    patch_summary,
    remove_membrane_islands,
    restore_crumbs,
    trim_cuts,
    unpack_cuts,
)
from vdbmold.errors import InputError
from vdbmold.grid import mask_box
from vdbmold.kernels.topology import count_components26
from vdbmold.synthetic import shapes

ROOT = Path(__file__).resolve().parents[1]


def no_cuts(shape):
    return tuple(np.zeros([s - (1 if i == a else 0) for i, s in enumerate(shape)], bool) for a in range(3))


def _xyz(n=22):
    return np.meshgrid(*[np.arange(n) - (n - 1) / 2] * 3, indexing="ij")


@pytest.mark.parametrize(
    "name,expected",
    [
        ("ball", (1, 0, 0)),
        ("shell", (1, 0, 1)),
        ("torus", (1, 1, 0)),
        ("two balls", (2, 0, 0)),
        ("double torus", (1, 2, 0)),
    ],
)
def test_betti_numbers_of_primitives(name, expected):
    X, Y, Z = _xyz()
    r2 = X**2 + Y**2 + Z**2
    if name == "ball":
        m = r2 < 64
    elif name == "shell":
        m = (r2 < 81) & (r2 > 16)
    elif name == "torus":
        m = (np.sqrt(X**2 + Y**2) - 6) ** 2 + Z**2 < 6
    elif name == "two balls":
        m = ((X - 5) ** 2 + Y**2 + Z**2 < 12) | ((X + 5) ** 2 + Y**2 + Z**2 < 12)
    else:
        m = ((np.sqrt((X - 4.5) ** 2 + Y**2) - 3.5) ** 2 + Z**2 < 3) | (
            (np.sqrt((X + 4.5) ** 2 + Y**2) - 3.5) ** 2 + Z**2 < 3
        )
    assert betti_numbers(m, no_cuts(m.shape)) == expected


def test_cuts_are_gaps():
    X, Y, Z = _xyz()
    torus = (np.sqrt(X**2 + Y**2) - 6) ** 2 + Z**2 < 6
    cuts = no_cuts(torus.shape)
    # a membrane across the ring (cut the y-edges crossing the plane y = 0 for x > 0) opens the tunnel
    cuts[1][11:, 10, :] = True
    assert betti_numbers(torus, cuts) == (1, 0, 0)
    # two such cuts split it in two
    cuts[1][:11, 10, :] = True
    assert betti_numbers(torus, cuts) == (2, 0, 0)
    # a slit from the surface that ends inside a ball changes nothing
    ball = X**2 + Y**2 + Z**2 < 64
    c = no_cuts(ball.shape)
    c[2][:14, 8:14, 10] = True
    assert betti_numbers(ball, c) == (1, 0, 0)
    # a slit wholly inside is a flat cavity: a ball minus a disk is a sphere up to homotopy
    c = no_cuts(ball.shape)
    c[2][8:14, 8:14, 10] = True
    assert betti_numbers(ball, c) == (1, 0, 1)


@pytest.mark.parametrize("seed", [0, 1])
def test_betti_numbers_are_the_numpy_version(seed):
    """release.betti_numbers (the complex drawn on the doubled box by one kernel, b0 and b2 from
    runs) against the whole-grid numpy arrays, union-find over the voxels and scipy's labels
    (tests/naive.betti_numbers), on ragged random pieces with random cuts."""

    rng = np.random.default_rng(seed)
    seen = set()
    for _ in range(12):
        piece = ndimage.gaussian_filter(rng.random((15, 13, 12)), 1.0) > rng.uniform(0.45, 0.55)
        piece[0, 0, :3] = True  # on the grid's border
        cuts = [
            rng.random(tuple(s - (a == ax) for ax, s in enumerate(piece.shape))) < rng.uniform(0.0, 0.3)
            for a in range(3)
        ]
        got = betti_numbers(piece, cuts)
        assert got == naive_betti(piece, cuts)
        seen |= {("components", got[0] > 1), ("tunnels", got[1] > 0), ("cavities", got[2] > 0)}
    assert {("components", True), ("tunnels", True), ("cavities", True)} <= seen


def test_count_components26_against_scipy_labels():
    rng = np.random.default_rng(8)
    for p in (0.2, 0.5, 0.8):
        for _ in range(10):
            m = rng.random((8, 9, 10)) < p
            want = ndimage.label(~m, structure=np.ones((3, 3, 3), bool))[1]
            assert count_components26(m, False) == want
            assert count_components26(m, True) == ndimage.label(m, structure=np.ones((3, 3, 3), bool))[1]
    # two voxels touching at a corner only: one 26-component
    m = np.zeros((4, 4, 4), bool)
    m[1, 1, 1] = m[2, 2, 2] = True
    assert count_components26(m, True) == 1


def test_bad_input_and_packing():
    with pytest.raises(InputError):
        betti_numbers(np.ones((3, 3)), no_cuts((3, 3, 3)))
    with pytest.raises(InputError):
        betti_numbers(np.ones((3, 3, 3), bool), no_cuts((4, 4, 4)))
    rng = np.random.default_rng(0)
    cuts = tuple(rng.random(s.shape) < 0.3 for s in no_cuts((5, 6, 7)))
    tags = tuple(np.where(c & (rng.random(c.shape) < 0.5), 2, np.where(c, 1, 0)) for c in cuts)
    back, mem = unpack_cuts(pack_cuts(cuts, tags))
    assert all(np.array_equal(a, b) for a, b in zip(cuts, back))
    assert all(np.array_equal(m, t == 2) for m, t in zip(mem, tags))


@pytest.fixture(scope="module")
def rings_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("r") / "rings.stl"
    shapes.write_stl(p, *shapes.linked_rings(30.0, 8.0, 48))
    return p


FAST = {"voxel_size": 2.5, "directions": 64, "samples": 4000, "parts": False}


def test_linked_rings_need_membranes_and_then_release(rings_file):
    without = pipeline.run(rings_file, dict(FAST, membranes=False))
    assert any(p["betti"][1] > 0 for p in without.pieces), [p["betti"] for p in without.pieces]
    with_m = pipeline.run(rings_file, FAST)
    assert all(p["betti"] == [1, 0, 0] for p in with_m.pieces), [p["betti"] for p in with_m.pieces]
    assert with_m.cuts_report["membrane_edges"] > 0 and with_m.membrane_report["membrane_area_mm2"] > 0


def test_knot_needs_membranes_and_then_releases():
    path = ROOT / "data" / "trefoil_tube.stl"
    without = pipeline.run(path, dict(FAST, membranes=False))
    assert any(p["betti"][1] > 0 for p in without.pieces)
    with_m = pipeline.run(path, FAST)
    assert all(p["betti"] == [1, 0, 0] for p in with_m.pieces), [p["betti"] for p in with_m.pieces]


@pytest.mark.parametrize("shape", ["sphere", "torus along its axis"])
def test_shapes_that_release_without_membranes_get_none(tmp_path, shape):
    p = tmp_path / "m.stl"
    if shape == "sphere":
        trimesh.creation.icosphere(3, radius=40.0).export(p)
    else:
        shapes.write_stl(p, *shapes.torus(40.0, 12.0, 64, 32))
    d = pipeline.run(p, FAST)
    assert d.cuts_report["membrane_edges"] == 0
    assert all(q["betti"] == [1, 0, 0] for q in d.pieces)


def test_check_command(tmp_path, rings_file):
    out = tmp_path / "o"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "vdbmold",
            "design",
            str(rings_file),
            "-o",
            str(out),
            "--voxel-size",
            "2.5",
            "--directions",
            "64",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "vdbmold", "check", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0 and r.stdout.count("a topological ball") == 2, r.stdout
    out2 = tmp_path / "o2"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "vdbmold",
            "design",
            str(rings_file),
            "-o",
            str(out2),
            "--voxel-size",
            "2.5",
            "--directions",
            "64",
            "--quiet",
            "--no-membranes",
            "--no-parts",
        ],
        check=True,
        cwd=ROOT,
    )
    r = subprocess.run([sys.executable, "-m", "vdbmold", "check", str(out2)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 1 and "NOT a ball" in r.stdout
    # each ring of silicone is located: where a cut would open it, inside the mold's box
    assert r.stdout.count("a tunnel or cavity closes at") >= 1, r.stdout

    doc = json.loads((out2 / "design.json").read_text())
    lo = np.array(doc["grid"]["origin"])
    rows = [q for q in doc["metrics"]["pieces"] if q["betti"] != [1, 0, 0]]
    assert rows and all(q["tunnels_at"] for q in rows)
    for q in rows:
        w = q["tunnels_at"][0]
        assert w["edges"] > 0 and w["area_mm2"] == pytest.approx(w["edges"] * 2.5**2)
        assert np.all(np.array(w["at_mm"]) >= lo - 1e-6)
    r = subprocess.run(
        [sys.executable, "-m", "vdbmold", "check", str(tmp_path)], capture_output=True, text=True, cwd=ROOT
    )
    assert r.returncode == 2 and "missing" in r.stderr


def _two_sides(n=14):
    side = np.zeros((n, n, n), np.int8)
    side[1:-1, 1:-1, 1:7] = 1
    side[1:-1, 1:-1, 7:-1] = 2
    return side


def test_label_islands_are_flipped():
    side = _two_sides()
    side[5, 5, 3] = 2  # a one-voxel island of side 2 inside side 1
    side[2:4, 2:4, 10:12] = 1  # a small island of side 1 inside side 2
    out, islands, voxels = flip_label_islands(side)
    assert (islands, voxels) == (2, 9)
    assert np.array_equal(out, _two_sides())


def test_crumbs_are_reconnected_with_the_fewest_edges():
    side = _two_sides()
    parting = parting_of(side)
    mem = no_cuts(side.shape)
    # wall off a 2 x 2 x 2 crumb in a corner of piece 1 (it touches the border of Omega)
    mem[0][2, 1:3, 1:3] = True  # x-edges between x = 2 and 3
    mem[1][1:3, 2, 1:3] = True
    mem[2][1:3, 1:3, 2] = True
    assert betti_numbers(side == 1, tuple(p | m for p, m in zip(parting, mem)))[0] == 2
    mem2, restored = restore_crumbs(side, parting, mem)
    assert restored == 1
    assert betti_numbers(side == 1, tuple(p | m for p, m in zip(parting, mem2))) == (1, 0, 0)


def test_membrane_islands_touching_nothing_are_removed():
    side = _two_sides(18)
    parting = parting_of(side)
    mem = no_cuts(side.shape)
    mem[2][8:10, 8:10, 3] = True  # a 2 x 2 floating patch inside piece 1
    mem[2][3:5, 3:5, 3] = True  # another, next to the "object"
    near = np.zeros(side.shape, bool)
    near[3:5, 3:5, 4] = True
    out, removed = remove_membrane_islands(side, parting, mem, near, max_edges=4)
    assert removed == 1
    assert out[2][8:10, 8:10, 3].sum() == 0 and out[2][3:5, 3:5, 3].sum() == 4


@pytest.mark.parametrize("seed", [0, 1])
def test_edge_cells_are_the_cut_edges_shifted(seed):
    rng = np.random.default_rng(seed)
    shape = (6, 7, 8)
    cuts = tuple(rng.random(c.shape) < 0.2 for c in no_cuts(shape))
    for a in range(3):
        for du in (0, 1):
            for dv in (0, 1):
                got = release._edge_cells(cuts[a], a, du, dv, shape)
                assert got.shape == (5, 6, 7)
                assert np.array_equal(got, edge_cells(cuts[a], a, du, dv, shape))


def test_mask_box_is_the_box_of_the_true_voxels():
    rng = np.random.default_rng(3)
    m = np.zeros((9, 10, 11), bool)
    m[2:7, 1:4, 5:11] = rng.random((5, 3, 6)) < 0.3
    m[2, 1, 5] = m[6, 3, 10] = True
    lo, hi = mask_box(m)
    assert lo.tolist() == [2, 1, 5] and hi.tolist() == [7, 4, 11]
    idx = np.argwhere(m)
    assert np.array_equal(lo, idx.min(axis=0)) and np.array_equal(hi, idx.max(axis=0) + 1)
    assert mask_box(np.zeros((3, 3, 3), bool)) is None
    with pytest.raises(InputError, match="3-d"):
        mask_box(np.ones((3, 3), bool))


def test_make_release_cuts_a_ring_at_its_thinnest_section_and_says_where():
    X, Y, Z = _xyz()
    torus = (np.sqrt(X**2 + Y**2) - 6) ** 2 + Z**2 < 6
    side = np.where(torus, 1, 0).astype(np.int8)
    side[1:4, 1:4, 1:4] = 2  # a second piece somewhere
    near = np.zeros(side.shape, bool)
    # without the last step the ring is reported, not fixed
    s, p, m, pieces, rep = make_release(side, no_cuts(side.shape), near, cut_tunnels=False)
    assert not rep["balls"] and rep["unresolved"] == [{"side": 1, "betti": [1, 1, 0]}]
    assert [st["step"] for st in rep["steps"]] == ["loop test", "label islands flipped", "crumbs reconnected"]
    s, p, m, pieces, rep = make_release(side, no_cuts(side.shape), near, voxel_size=2.0, origin=(-10.0, 0.0, 0.0))
    last = rep["steps"][-1]
    assert rep["balls"] and last["step"] == "tunnels cut at their thinnest section" and last["tunnels_closed"] == 1
    assert len(last["cuts"]) == 1 and last["cuts"][0]["edges"] == sum(x.sum() for x in m)
    # the cut is one cross-section of the ring: about its area (pi * 6 voxels^2)
    assert 10 <= last["cuts"][0]["edges"] <= 30
    assert last["cuts"][0]["area_mm2"] == 4.0 * last["cuts"][0]["edges"]


@pytest.mark.parametrize("name", ["ball", "torus", "shell", "noise", "two_blobs"])
def test_cut_to_ball_leaves_balls_and_cuts_nothing_in_a_ball(name):
    n = 24
    x = np.arange(n) - n / 2 + 0.5
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    R = np.sqrt(X**2 + Y**2 + Z**2)
    piece = {
        "ball": R < 9,
        "torus": (np.sqrt(X**2 + Y**2) - 6) ** 2 + Z**2 < 9,
        "shell": (R < 10) & (R > 6),
        "noise": ndimage.gaussian_filter(np.random.default_rng(3).random((n, n, n)), 1.5) > 0.5,
        "two_blobs": (np.abs(X) > 4) & (R < 10),
    }[name]
    cuts = no_cuts(piece.shape)
    before = betti_numbers(piece, cuts)
    new = cut_to_ball(piece, cuts)
    after = betti_numbers(piece, tuple(c | d for c, d in zip(cuts, new)))
    assert after == (before[0], 0, 0)  # as many components as before, each a ball
    for a in range(3):  # new cuts only between two voxels of the piece
        sl0 = [slice(None)] * 3
        sl1 = [slice(None)] * 3
        sl0[a] = slice(0, -1)
        sl1[a] = slice(1, None)
        assert not (new[a] & ~(piece[tuple(sl0)] & piece[tuple(sl1)])).any()
    if before == (1, 0, 0) or name == "two_blobs":
        assert sum(d.sum() for d in new) == 0


def test_cut_to_ball_finds_the_thinnest_section_of_a_ring():
    n = 48
    x = np.arange(n) - n / 2 + 0.5
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    minor = 4.5 + 2 * np.cos(np.arctan2(Y, X))  # thick at +x, thin (2.5) at -x
    piece = (np.sqrt(X**2 + Y**2) - 14) ** 2 + Z**2 < minor**2
    new = cut_to_ball(piece, no_cuts(piece.shape))
    patches = patch_summary(new, piece.shape, 1.0, (x[0],) * 3)
    assert len(patches) == 1
    at = np.array(patches[0]["at_mm"])
    assert np.allclose(at, [-14, 0, 0], atol=1.5)
    assert patches[0]["edges"] <= 1.3 * np.pi * 2.5**2


def test_trim_cuts_takes_back_the_cuts_a_ball_does_not_need():
    n = 40
    x = np.arange(n) - n / 2 + 0.5
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    ring = (np.sqrt(X**2 + Y**2) - 12) ** 2 + Z**2 < 16
    j = n // 2 - 1  # y-edges between y = -0.5 and +0.5: across the ring at +x and at -x

    def across(piece, side_of_x, outside=0.0):
        c = no_cuts(piece.shape)
        c[1][:, j, :] = (
            piece[:, j, :] & piece[:, j + 1, :] & (np.sign(X[:, j, :]) == side_of_x) & (np.abs(X[:, j, :]) > outside)
        )
        return c

    none = no_cuts(ring.shape)
    # a cut across the ring at +x opens it; a slit through half its section at -x changes nothing
    plus = across(ring, 1)
    slit = across(ring, -1)
    slit[1][:] &= Z[:, :-1, :] > 0
    assert betti_numbers(ring, slit) == (1, 1, 0) and betti_numbers(ring, plus) == (1, 0, 0)
    both = tuple(p | q for p, q in zip(plus, slit))
    kept, dropped = trim_cuts(ring, none, both, 1, min_edges=1)
    assert dropped == 1 and all(np.array_equal(k, p) for k, p in zip(kept, plus))
    # a ring filled by a thin disk is a ball already: cuts across the ring outside the disk
    # (as the growing makes when its fronts go round the ring first) are not needed
    drum = ring | ((np.sqrt(X**2 + Y**2) < 12) & (np.abs(Z) < 1))
    assert betti_numbers(drum, none) == (1, 0, 0)
    kept, dropped = trim_cuts(
        drum, none, tuple(p | m for p, m in zip(across(drum, 1, 12), across(drum, -1, 12))), 1, min_edges=1
    )
    assert dropped == 2 and sum(k.sum() for k in kept) == 0
