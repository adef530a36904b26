"""The tetrahedral reference (reference/tet.py, reference/tet_mesh.py) and `vdbmold compare`."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from naive import loop_test as naive_loop_test

from vdbmold import pipeline
from vdbmold.analysis import loop_test as cuts
from vdbmold.errors import InputError, StageError
from vdbmold.kernels.loop_test import loop_test, loop_test_graph
from vdbmold.reference import compare, tet, tet_mesh
from vdbmold.synthetic import shapes


def kuhn_mesh(n):
    """The (n+1)^3 lattice of unit cubes, each split into six tets around its main diagonal."""
    idx = np.arange((n + 1) ** 3).reshape(n + 1, n + 1, n + 1)
    nodes = np.stack(np.meshgrid(*[np.arange(n + 1.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    corners = {}
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                corners[(dx, dy, dz)] = idx[dx : n + dx, dy : n + dy, dz : n + dz].ravel()
    tets = []
    for perm in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        c = [0, 0, 0]
        path = [corners[tuple(c)]]
        for a in perm:
            c[a] = 1
            path.append(corners[tuple(c)])
        tets.append(np.stack(path, 1))
    return tet_mesh.topology(nodes, np.concatenate(tets))


def node_side(mesh, inside):
    return np.where(inside(mesh.nodes), 1, 2).astype(np.int8)


@pytest.mark.parametrize(
    "name,expected", [("ball", (1, 0, 0)), ("torus", (1, 1, 0)), ("shell", (1, 0, 1)), ("two balls", (2, 0, 0))]
)
def test_tet_betti_numbers_of_primitives(name, expected):
    n = 16
    m = kuhn_mesh(n)
    c = np.full(3, n / 2)

    def inside(p):
        q = p - c
        r = np.linalg.norm(q, axis=1)
        if name == "ball":
            return r < 5
        if name == "shell":
            return (r < 7) & (r > 4)
        if name == "two balls":
            return (np.linalg.norm(q - [4, 0, 0], axis=1) < 2.5) | (np.linalg.norm(q + [4, 0, 0], axis=1) < 2.5)
        return (np.hypot(q[:, 0], q[:, 1]) - 4.5) ** 2 + q[:, 2] ** 2 < 2.2**2

    side = node_side(m, inside)
    assert tet_mesh.betti_numbers(m, side, np.zeros(len(m.edges), bool), 1) == expected


def test_tet_betti_of_the_complement_and_cut_edges():
    n = 12
    m = kuhn_mesh(n)
    c = np.full(3, n / 2)
    # side 2 (outside a ball, out to the box) is a shell around a cavity... but the cavity is
    # side 1, not empty space: as a piece on its own it is (1, 0, 1)
    side = node_side(m, lambda p: np.linalg.norm(p - c, axis=1) < 3)
    assert tet_mesh.betti_numbers(m, side, np.zeros(len(m.edges), bool), 2) == (1, 0, 1)
    # one cut edge inside the ball opens a cavity in piece 1 (its open star is gone)
    cut = np.zeros(len(m.edges), bool)
    mid = 0.5 * (m.nodes[m.edges[:, 0]] + m.nodes[m.edges[:, 1]])
    cut[np.argmin(np.linalg.norm(mid - c, axis=1))] = True
    assert tet_mesh.betti_numbers(m, side, cut, 1) == (1, 0, 1)
    # a slab of cut edges across the ball splits it in two
    slab = (m.nodes[m.edges[:, 0], 0] <= 6) != (m.nodes[m.edges[:, 1], 0] <= 6)
    assert tet_mesh.betti_numbers(m, side, slab, 1) == (2, 0, 0)


def test_marching_tets_and_dual_faces_on_a_plane():
    m = kuhn_mesh(8)
    side = np.where(m.nodes[:, 2] < 3.5, 1, 2).astype(np.int8)
    v, f = tet_mesh.parting_surface(m, side)
    assert np.allclose(v[:, 2], 3.5) or np.ptp(v[:, 2]) < 1.01
    assert abs(tet_mesh.area(v, f) - 64.0) < 1e-6  # the plane z = 3.5 across the 8 x 8 box, exactly
    cut = side[m.edges[:, 0]] != side[m.edges[:, 1]]
    cv, cf = tet_mesh.cut_surface(m, cut)  # the same surface from the cut edges alone
    assert abs(tet_mesh.area(cv, cf) - 64.0) < 1e-6
    dv, df, _ = tet_mesh.dual_faces(m, cut)  # the barycentric dual zig-zags: larger, never smaller
    assert tet_mesh.area(dv, df) > 64.0
    assert tet_mesh.patches(m, cut) == 1
    # a membrane: the same cut inside one piece, only over half the box (x < 4): its surface
    # covers that half, less the rim tets its cut edges do not split
    half = cut & (m.nodes[m.edges[:, 0], 0] < 4) & (m.nodes[m.edges[:, 1], 0] < 4)
    hv, hf = tet_mesh.cut_surface(m, half)
    assert tet_mesh.area(hv, hf) == pytest.approx(24.0)  # x in [0, 3]: the cubes from 3 to 4 are its rim


@pytest.fixture(scope="module")
def trefoil_candidates():
    """The default model at 4 mm up to its escape stage, and its loop-test candidates' arguments."""
    path = Path(__file__).parent.parent / "data" / "trefoil_tube.stl"
    d = pipeline.run(path, {"voxel_size": 4.0}, stages=["load", "grid", "solid", "parting", "hull", "escape"])
    g = d.grid
    e = d.escape
    cand = cuts.membrane_candidates(e.side, e.exit, d.exit_points, d.parting_cuts, g)
    u = np.concatenate([c[1] for c in cand])
    v = np.concatenate([c[2] for c in cand])
    eu = np.concatenate([c[3] for c in cand]).astype(np.int64)
    ev = np.concatenate([c[4] for c in cand]).astype(np.int64)
    assert len(u) > 50
    phi_m = np.ascontiguousarray(d.object_sdf, np.float32).ravel()
    phi_h = np.ascontiguousarray(d.hull_sdf, np.float32).ravel()
    par = np.ascontiguousarray(e.parent, np.int32).ravel()
    return d, (u, v, eu, ev, par, d.exit_points, phi_m, phi_h)


def test_graph_loop_test_equals_the_voxel_loop_test(trefoil_candidates):
    d, args = trefoil_candidates
    u, v, eu, ev, par, exit_points, phi_m, phi_h = args
    g = d.grid
    shape = np.array(g.shape, np.int64)
    origin = np.array(g.origin, float)
    max_loop = 8 * int(sum(g.shape))
    a = loop_test(*args, shape, origin, g.voxel_size, max_loop)
    coords = np.stack(np.meshgrid(*[g.axis(k) for k in range(3)], indexing="ij"), -1).reshape(-1, 3)
    b = loop_test_graph(
        u,
        v,
        par,
        np.ascontiguousarray(coords),
        np.ascontiguousarray(exit_points[eu]),
        np.ascontiguousarray(exit_points[ev]),
        phi_m,
        phi_h,
        shape,
        origin,
        g.voxel_size,
        max_loop,
        0.0,
    )
    assert (a == 1).sum() > 0
    assert np.array_equal(a, b)


def test_loop_test_is_the_plain_python_version(trefoil_candidates):
    """kernels.loop_test.loop_test (candidates in order of their exit pair, one projected segment per
    run of a pair, every ray's first sample shared) against one candidate at a time in plain
    Python, with the grid's own max_loop and with one so short that some loops do not fit."""

    d, args = trefoil_candidates
    u, eu, ev = args[0], args[2], args[3]
    g = d.grid
    assert len(np.unique(eu * len(d.exit_points) + ev)) < len(u)  # pairs shared by several candidates
    for max_loop in (8 * int(sum(g.shape)), 60):
        got = loop_test(*args, np.array(g.shape, np.int64), np.array(g.origin, float), g.voxel_size, max_loop)
        want = naive_loop_test(*args, tuple(g.shape), tuple(g.origin), g.voxel_size, max_loop)
        assert (want == 0).sum() > 0
        assert (want == 1).sum() > 0 if max_loop > 60 else (want == -1).sum() > 0
        assert np.array_equal(got, want)


@pytest.fixture(scope="module")
def torus_design(tmp_path_factory):
    p = tmp_path_factory.mktemp("torus") / "torus.stl"
    shapes.write_stl(p, *shapes.torus(25.0, 9.0, 48, 24))
    return p, pipeline.run(
        p, {"voxel_size": 3.0}, stages=[s for s, _ in pipeline.STAGES if s not in ("pouring", "parts")]
    )


def test_reference_on_a_torus_agrees_with_the_voxel_pipeline(torus_design):
    """What the paper's method promises on a torus parted along its axis: every node reached,
    the sides of the voxel pipeline, the parting surface on the mid-plane, next to no membrane, one
    connected piece per side (every node is joined to its exits by its escape path, which
    never crosses a cut). Not balls: the nodes on the torus where the parting line meets it
    escape to both sides at nearly the same cost, their labels interleave, and one-node fingers
    of a side on the torus are tunnels of the other piece. Which nodes those are depends on the
    last bits of the input, so the pieces were (1, 0, 0) (1, 0, 0) on one processor and
    (1, 2, 0) (1, 1, 0) on another (OpenBLAS's dot product kernels differ; the torus's vertices
    by 1e-15 mm, then TetGen's mesh). The Betti numbers are reported, not asserted."""
    _, d = torus_design
    res = tet.reference(d)
    r = res.report
    assert r["unreached_nodes"] == 0 and r["tets"] > 1000
    assert 2.0 < r["median_edge_length_mm"] < 4.5

    agree = compare.side_agreement(d, res, 20000, np.random.default_rng(0))
    assert agree["fraction"] > 0.9 and agree["samples"] >= 20000
    # the torus parts along its axis: the parting surface is its mid-plane, through the hole too
    v, f = res.parting_surface
    axis = np.asarray(d.parting.d1)
    assert tet_mesh.area(v, f) > 0
    assert np.median(np.abs(v @ axis - d.mesh.vertices.mean(axis=0) @ axis)) < 3.0
    assert r["membrane_area_mm2"] < 50.0
    for p in res.pieces:
        b0, b1, b2 = p["betti"]
        assert b0 == 1 and b1 >= 0 and b2 >= 0 and p["nodes"] > 1000


def test_reference_refuses_bad_arguments(torus_design):
    _, d = torus_design
    with pytest.raises(InputError, match="edge length"):
        tet.reference(d, edge_length=-1.0)
    partial = pipeline.run(torus_design[0], {"voxel_size": 3.0}, stages=["load", "grid", "solid"])
    with pytest.raises(InputError, match="hull stage"):
        tet.reference(partial)


def test_tetgen_failure_is_a_stage_error_not_a_crash(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    # two overlapping spheres in one surface: TetGen aborts its process on them

    a = trimesh.creation.icosphere(3, radius=20.0)
    v = np.vstack([a.vertices, a.vertices + [15.0, 0, 0]])
    f = np.vstack([a.faces, a.faces + len(a.vertices)])
    hull = trimesh.creation.icosphere(3, radius=50.0)
    hull = (hull.vertices + [7.5, 0, 0], hull.faces)
    with pytest.raises(StageError, match="TetGen could not"):
        tet.mesh_omega(v, f, hull[0], hull[1], [[0.0, 0, 0]], 3.0)
    assert not list(tmp_path.iterdir())  # nothing left in the working folder


def test_compare_cli_writes_both_results(torus_design, tmp_path):
    path, _ = torus_design
    out = tmp_path / "cmp"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "vdbmold",
            "compare",
            str(path),
            "--voxel-size",
            "3",
            "-o",
            str(out),
            "--samples",
            "20000",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "compare.json").read_text())
    assert (out / "voxel" / "design.json").exists() and (out / "compare.png").exists()
    assert (out / "tet_parting.ply").exists()
    a = doc["agreement"]
    assert a["sides"]["fraction"] > 0.9
    assert a["parting_surfaces_away_from_seam"]["chamfer_mm"] < 2 * 3.0
    # the voxel pipeline's release stage makes balls; the tet reference reports what it has
    assert a["releases"]["voxel"] is True and [p["betti"] for p in doc["voxel"]["pieces"]] == [[1, 0, 0]] * 2
    assert a["releases"]["tet"] == all(p["betti"] == [1, 0, 0] for p in doc["tet"]["pieces"])
    assert [p["betti"][0] for p in doc["tet"]["pieces"]] == [1, 1]
    for side in ("voxel", "tet"):
        assert set(doc[side]["timings_s"]) and set(doc[side]["peak_memory_mb"])
    assert doc["tet"]["timings_s"].keys() >= {"tetrahedralise", "escape", "membranes", "release"}
    # an existing folder is refused, and a bad option is refused before any work
    r = subprocess.run(
        [sys.executable, "-m", "vdbmold", "compare", str(path), "-o", str(out)], capture_output=True, text=True
    )
    assert r.returncode == 2 and "not empty" in r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "vdbmold", "compare", str(path), "-o", str(tmp_path / "x"), "--tet-edge", "-2"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "--tet-edge" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "vdbmold", "compare", str(path), "-o", str(tmp_path / "x"), "--tet-edge", "fine"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "'paper'" in r.stderr and "Traceback" not in r.stderr


def test_compare_at_the_papers_resolution(torus_design, monkeypatch):
    path, _ = torus_design
    seen = {}

    def reference(design, edge_length=None, **kw):  # the tet edge compare asks for, without meshing
        seen["edge"] = edge_length
        raise StageError("stopped by the test")

    monkeypatch.setattr(tet, "reference", reference)
    d, res, doc = compare.run(path, {"voxel_size": 4.0, "directions": 64}, tet_edge="paper", samples=5000)
    diag = float(np.linalg.norm(np.ptp(d.mesh.vertices, axis=0)))
    assert seen["edge"] == pytest.approx(0.0065 * diag)
    assert res is None and doc["tet"] == {"failed": "stopped by the test"} and doc["voxel"]["pieces"]
