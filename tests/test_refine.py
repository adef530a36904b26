"""--refine N (analysis/refine.py): the coarse grid's mapping to the fine one, pooling and upsampling against
naive loops, the membranes' transfer keeping the pieces' topology, the agreement measure, and the
refined analysis against a uniform run on primitives."""

import json

import numpy as np
import pytest
from conftest import run_cli

from vdbmold import config, params, pipeline
from vdbmold.analysis import escape, refine, release
from vdbmold.errors import InputError, StageError
from vdbmold.grid import Grid
from vdbmold.kernels.simple_points import fins, flip_simple, simple
from vdbmold.synthetic import shapes

STAGES = ["load", "grid", "solid", "parting", "hull", "escape", "cuts", "release"]
FAST = {"directions": 64, "samples": 4000, "parts": False}


@pytest.mark.parametrize("n", [2, 3, 4])
def test_coarse_grid_blocks(n):
    g = Grid(0.5, (1.0, -2.0, 3.0), (9, 8, 13))
    gc = refine.coarse_grid(g, n)
    assert gc.voxel_size == pytest.approx(0.5 * n)
    assert gc.shape == tuple(-(-s // n) for s in g.shape)
    # the centre of coarse voxel c is the mean of its block's fine centres
    c = np.array([[1, 0, 2]])
    block = np.stack(np.meshgrid(*[np.arange(n * k, n * k + n) for k in c[0]], indexing="ij"), -1).reshape(-1, 3)
    assert np.allclose(gc.index_to_world(c)[0], g.index_to_world(block).mean(axis=0))


def test_coarse_grid_refuses_bad_factors():
    g = Grid(1.0, (0.0, 0.0, 0.0), (8, 8, 8))
    for n in (1, 0, 2.5):
        with pytest.raises(InputError, match="refine"):
            refine.coarse_grid(g, n)


@pytest.mark.parametrize("n", [2, 3])
def test_pool_against_loops(n):
    rng = np.random.default_rng(1)
    f = rng.normal(size=(7, 5, 8)).astype(np.float32)
    b = f > 0.8
    cs = [-(-s // n) for s in f.shape]
    for how, arr, red in (("max", f, np.max), ("min", f, np.min), ("any", b, np.any)):
        out = refine.pool(arr, n, how)
        assert out.shape == tuple(cs)
        for i in range(cs[0]):
            for j in range(cs[1]):
                for k in range(cs[2]):
                    blk = arr[n * i : n * i + n, n * j : n * j + n, n * k : n * k + n]  # cropped at the edge
                    assert out[i, j, k] == red(blk), (how, i, j, k)
    with pytest.raises(ValueError):
        refine.pool(f, n, "mean")


@pytest.mark.parametrize("n", [2, 3])
def test_upsample_and_edges_against_loops(n):
    rng = np.random.default_rng(2)
    coarse = rng.integers(0, 3, size=(3, 4, 2)).astype(np.int8)
    shape = (3 * n - 1, 4 * n, 2 * n - 1)
    up = refine.upsample(coarse, n, shape)
    for idx in np.ndindex(*shape):
        assert up[idx] == coarse[tuple(i // n for i in idx)]
    for a in range(3):
        cshape = list(coarse.shape)
        cshape[a] -= 1
        cc = rng.random(cshape) < 0.5
        fine = refine.upsample_edges(cc, a, n, shape)
        fshape = list(shape)
        fshape[a] -= 1
        assert fine.shape == tuple(fshape)
        for idx in np.ndindex(*fshape):
            u = np.array(idx)
            v = u.copy()
            v[a] += 1
            bu, bv = u // n, v // n
            want = bool(bu[a] != bv[a] and cc[tuple(bu)])
            assert fine[idx] == want, (a, idx)


def _ring_with_membrane():
    """A coarse square ring of silicone (one side) around a hole, cut once by a membrane: a ball."""
    side = np.zeros((8, 8, 4), dtype=np.int8)
    side[1:7, 1:7, 1:3] = 1
    side[3:5, 3:5, :] = 0  # the object through the middle
    mem = [np.zeros((7, 8, 4), bool), np.zeros((8, 7, 4), bool), np.zeros((8, 8, 3), bool)]
    mem[0][4, 1:3, 1:3] = True  # faces between x = 4 and 5 on the arm y = 1..2
    return side, tuple(mem)


@pytest.mark.parametrize("n", [2, 3])
def test_transfer_keeps_the_pieces_balls(n):
    side_c, mem_c = _ring_with_membrane()
    assert release.check_pieces(side_c, escape.parting_cut(side_c))[0]["betti"] == [1, 1, 0]
    assert release.check_pieces(side_c, tuple(p | m for p, m in zip(escape.parting_cut(side_c), mem_c)))[0][
        "betti"
    ] == [1, 0, 0]
    shape = tuple(n * s for s in side_c.shape)
    side = refine.upsample(side_c, n, shape)
    fine = refine.transfer_membranes(mem_c, n, side)
    assert int(sum(f.sum() for f in fine)) == n * n * int(sum(m.sum() for m in mem_c))
    cuts = tuple(p | m for p, m in zip(escape.parting_cut(side), fine))
    assert release.check_pieces(side, cuts)[0]["betti"] == [1, 0, 0]


def _naive_simple(side, cuts, v, s):
    """v simple in piece s: the piece's Betti numbers with and without v are the same (a necessary
    condition, computed on the whole complex)."""
    with_v = side == s
    with_v[v] = True
    without = with_v.copy()
    without[v] = False
    return release.betti_numbers(with_v, cuts) == release.betti_numbers(without, cuts)


def test_simple_voxels_keep_the_betti_numbers():
    rng = np.random.default_rng(3)
    L = np.zeros((3, 3, 3, 3), dtype=bool)
    n_simple = n_not = 0
    for trial in range(60):
        side = np.zeros((6, 6, 6), dtype=np.int8)
        side[1:5, 1:5, 1:5] = rng.integers(1, 3, size=(4, 4, 4))
        cuts = [rng.random(tuple(5 if ax == a else 6 for ax in range(3))) < 0.1 for a in range(3)]
        for v in [tuple(x) for x in np.argwhere(side > 0)][::3]:
            for s in (1, 2):
                got = simple(side, cuts[0], cuts[1], cuts[2], *v, s, L)
                if got:
                    n_simple += 1
                    assert _naive_simple(side, cuts, v, s), (trial, v, s)
                else:
                    n_not += 1
    assert n_simple > 100 and n_not > 100  # both answers were exercised


def test_simple_on_known_cases():
    L = np.zeros((3, 3, 3, 3), dtype=bool)
    z = [np.zeros((4, 5, 5), bool), np.zeros((5, 4, 5), bool), np.zeros((5, 5, 4), bool)]
    side = np.zeros((5, 5, 5), dtype=np.int8)
    side[1:4, 1:4, 2] = 1  # a 3 x 3 plate: a disc
    assert simple(side, *z, 1, 1, 2, 1, L)  # its corner
    assert simple(side, *z, 2, 1, 2, 1, L)  # the middle of a side
    assert not simple(side, *z, 2, 2, 2, 1, L)  # its centre: without it, a ring
    ring = side == 1
    ring[2, 2, 2] = False
    assert release.betti_numbers(ring, z) == (1, 1, 0)
    # a cut between the centre and a neighbour: now the centre hangs on three links, and is simple
    zc = [c.copy() for c in z]
    zc[0][1, 2, 2] = True
    assert simple(side, *zc, 2, 2, 2, 1, L) == (release.betti_numbers(side == 1, zc) == release.betti_numbers(ring, zc))
    alone = np.zeros((5, 5, 5), dtype=np.int8)
    alone[2, 2, 2] = 1
    assert not simple(alone, *z, 2, 2, 2, 1, L)  # a lone voxel: taking it out removes a component


def test_flip_simple_moves_only_what_keeps_the_topology():
    rng = np.random.default_rng(4)
    side = np.zeros((12, 12, 12), dtype=np.int8)
    side[1:11, 1:11, 1:11] = 1
    side[1:6, 1:11, 1:11] = 2
    cuts = [np.zeros(tuple(11 if ax == a else 12 for ax in range(3)), bool) for a in range(3)]
    before = [p["betti"] for p in release.check_pieces(side, cuts)]
    cand = np.argwhere(side > 0)
    target = rng.integers(1, 3, size=len(cand)).astype(np.int8)  # noise: most moves would make holes
    moved = flip_simple(side, *cuts, cand.astype(np.int64), target, 16)
    assert moved > 0
    assert [p["betti"] for p in release.check_pieces(side, cuts)] == before == [[1, 0, 0], [1, 0, 0]]
    # a move every voxel allows is made: the plane one voxel over
    side2 = np.zeros((12, 12, 12), dtype=np.int8)
    side2[1:11, 1:11, 1:11] = 1
    side2[1:6, 1:11, 1:11] = 2
    cand2 = np.argwhere(side2[6:7] > 0) + [6, 0, 0]
    assert flip_simple(side2, *cuts, cand2.astype(np.int64), np.full(len(cand2), 2, np.int8), 16) == len(cand2)
    assert np.all(side2[1:7, 1:11, 1:11] == 2)


def _fin_targets(side, within):
    """kernels/simple_points.fins as an array, and the same from numpy slices."""

    ijk, to = fins(side, within)
    out = np.zeros(side.shape, np.int8)
    out[tuple(ijk.T)] = to
    naive = np.zeros(side.shape, np.int8)
    for s, t in ((1, 2), (2, 1)):
        thin = np.zeros(side.shape, bool)
        for a in range(3):
            mid, lo, hi = [slice(None)] * 3, [slice(None)] * 3, [slice(None)] * 3
            mid[a], lo[a], hi[a] = slice(1, -1), slice(0, -2), slice(2, None)
            thin[tuple(mid)] |= (side[tuple(lo)] == t) & (side[tuple(hi)] == t)
        border = np.zeros(side.shape, bool)
        border[1:-1, 1:-1, 1:-1] = True
        naive[thin & (side == s) & within & border] = t
    np.testing.assert_array_equal(out, naive)
    return out


def test_fins_against_numpy():
    rng = np.random.default_rng(2)
    for p in (0.3, 0.5, 0.8):
        side = np.where(rng.random((9, 10, 11)) < p, 1, 2).astype(np.int8)
        side[rng.random(side.shape) < 0.1] = 0
        assert _fin_targets(side, rng.random(side.shape) < 0.7).any()


def test_clear_fins_moves_fins_but_not_bridges():
    side = np.zeros((14, 14, 14), dtype=np.int8)
    side[1:13, 1:13, 1:13] = 1
    side[1:13, 1:13, 7:13] = 2  # two slabs, the parting plane at z = 6.5
    side[3:9, 6, 7:11] = 1  # a fin of piece 1 into piece 2 from the plane up, one voxel thick in y
    side[10, 10, 3:7] = 2  # a one-voxel spike of piece 2 down into piece 1
    cuts = [np.zeros(tuple(13 if ax == a else 14 for ax in range(3)), bool) for a in range(3)]
    before = [p["betti"] for p in release.check_pieces(side, cuts)]
    within = side > 0
    assert (_fin_targets(side, within)[3:9, 6, 7:11] == 2).all()
    moved = refine.clear_fins(side, cuts, within, 4)
    assert moved > 0
    assert not _fin_targets(side, within).any()
    assert (side[3:9, 6, 7:11] == 2).all() and (side[10, 10, 3:7] == 1).all()
    assert [p["betti"] for p in release.check_pieces(side, cuts)] == before == [[1, 0, 0], [1, 0, 0]]
    # a column one voxel thick joining two slabs of piece 2 through piece 1: a fin along x and y,
    # but moving any of its voxels would cut piece 2 in two (and piece 1's hole round it): it stays
    side2 = np.zeros((12, 12, 12), dtype=np.int8)
    side2[1:11, 1:11, 1:11] = 1
    side2[1:11, 1:11, 1:4] = 2
    side2[1:11, 1:11, 8:11] = 2
    side2[5, 5, 4:8] = 2
    cuts2 = [np.zeros(tuple(11 if ax == a else 12 for ax in range(3)), bool) for a in range(3)]
    before2 = [p["betti"] for p in release.check_pieces(side2, cuts2)]
    assert (_fin_targets(side2, side2 > 0)[5, 5, 4:8] == 1).all()
    refine.clear_fins(side2, cuts2, side2 > 0, 4)
    assert (side2[5, 5, 4:8] == 2).all()
    assert [p["betti"] for p in release.check_pieces(side2, cuts2)] == before2


def test_agreement_measures():
    side = np.zeros((10, 10, 10), dtype=np.int8)
    side[1:9, 1:9, 1:9] = 1
    side[1:5, 1:9, 1:9] = 2
    same = refine.agreement(side, side, 1.0)
    assert same["same_side_share"] == 1.0
    assert same["refined_to_uniform"]["max"] == 0.0
    moved = side.copy()
    moved[5, 1:9, 1:9] = 2  # the parting plane one voxel over
    ag = refine.agreement(side, moved, 1.0)
    assert ag["same_side_share"] == pytest.approx(1 - 64 / 512)
    assert ag["refined_to_uniform"]["within_one_voxel"] == 1.0
    assert ag["refined_to_uniform"]["median"] == pytest.approx(1.0)
    far = side.copy()
    far[5:8, 1:9, 1:9] = 2  # three voxels over
    assert refine.agreement(side, far, 1.0)["refined_to_uniform"]["within_one_voxel"] == 0.0
    with pytest.raises(InputError, match="shape"):
        refine.agreement(side, side[:5], 1.0)


def test_refine_parameter_is_checked():
    assert params.validate({})["refine"] == 1
    assert params.validate({"refine": 3})["refine"] == 3
    for bad in (0, config.REFINE_MAX + 1, 1.5, "two"):
        with pytest.raises(InputError, match="refine"):
            params.validate({"refine": bad})


@pytest.fixture(scope="module")
def rings_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("rr") / "rings.stl"
    shapes.write_stl(p, *shapes.linked_rings(30.0, 8.0, 48))
    return p


@pytest.fixture(scope="module")
def rings_runs(rings_file):
    uni = pipeline.run(rings_file, dict(FAST, voxel_size=1.25), stages=STAGES)
    ref = pipeline.run(rings_file, dict(FAST, voxel_size=1.25, refine=2), stages=STAGES)
    return uni, ref


def test_refined_rings_release_and_agree_with_the_uniform_run(rings_runs):
    uni, ref = rings_runs
    assert uni.release_report["balls"] and ref.release_report["balls"]
    rr = ref.escape_report["refine"]
    assert rr["factor"] == 2 and rr["coarse_voxel_size"] == pytest.approx(2.5)
    # the band is a small part of Omega; it alone was solved on the fine grid
    assert 0 < rr["band_share_of_omega"] < 0.5
    assert ref.cuts_report["coarse"]["balls"]
    assert ref.cuts_report["membrane_edges"] > 0  # the rings need membranes; they came from the coarse grid
    ag = refine.agreement(uni.sides, ref.sides, 1.25)
    assert ag["same_side_share"] >= 0.99
    assert ag["refined_to_uniform"]["median"] <= 1.0
    assert ag["refined_to_uniform"]["within_one_voxel"] >= 0.8
    # Omega is the fine one: every voxel of it is in a piece
    assert np.array_equal(ref.sides > 0, uni.sides > 0)
    # the fine escape has no paths (the loop test ran on the coarse grid)
    assert ref.escape.exit is None and ref.escape.parent is None


def test_refined_torus_needs_no_membranes(tmp_path):
    p = tmp_path / "torus.stl"
    shapes.write_stl(p, *shapes.torus(30.0, 10.0, 48, 24))
    d = pipeline.run(p, dict(FAST, voxel_size=2.0, refine=2), stages=STAGES)
    assert d.release_report["balls"]
    assert int(sum(m.sum() for m in d.membrane_cuts)) == 0
    assert d.cuts_report["coarse"]["membrane_edges"] == 0


def test_refined_without_membranes_keeps_the_rings_tunnel(rings_file):
    d = pipeline.run(rings_file, dict(FAST, voxel_size=1.25, refine=2, membranes=False), stages=STAGES)
    assert int(sum(m.sum() for m in d.membrane_cuts)) == 0
    # the parting cut alone leaves each ring's piece wrapped round the other ring, on both grids
    assert d.cuts_report["coarse"]["pieces_betti"] == [p["betti"] for p in d.pieces]
    assert not d.release_report["balls"]


def test_refine_too_coarse_is_a_clear_error(tmp_path):
    p = tmp_path / "small.stl"
    shapes.write_stl(p, *shapes.torus(6.0, 2.0, 32, 16))
    with pytest.raises(StageError, match="--refine 4"):
        pipeline.run(p, dict(FAST, voxel_size=1.0, refine=4, silicone_thickness=2.0), stages=STAGES)


def test_cli_refine_writes_its_report(tmp_path, rings_file):
    out = tmp_path / "rings"
    r = run_cli(
        "design", rings_file, "-o", out, "--voxel-size", "2.5", "--refine", "2", "--no-parts", "--directions", "64"
    )
    assert r.returncode == 0, r.stderr
    dj = json.loads((out / "design.json").read_text())
    assert dj["parameters"]["refine"] == 2
    assert dj["escape"]["refine"]["coarse_voxel_size"] == pytest.approx(5.0)
    rf = dj["escape"]["refine"]
    assert "refine 2: sides, loop test and release on the 5 mm grid" in r.stdout + r.stderr
    assert f"{rf['fin_voxels_moved']} fin voxels moved" in r.stdout + r.stderr
    # the folder's sides and cuts pass the release check as `vdbmold check` recomputes it
    chk = run_cli("check", out)
    assert chk.returncode == 0, chk.stdout + chk.stderr
    bad = run_cli("design", rings_file, "-o", tmp_path / "x", "--refine", "9")
    assert bad.returncode != 0 and "refine" in bad.stderr and "Traceback" not in bad.stderr
