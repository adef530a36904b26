"""The gaps between the input's bodies, measured before any grid (analysis/gaps.py), and the
generated planetary gear set that has them (synthetic/gears.py)."""

import json
import subprocess
import sys
import time

import numpy as np
import pytest
from manifold3d import Manifold, Mesh64

from vdbmold import pipeline
from vdbmold.analysis import gaps
from vdbmold.errors import InputError
from vdbmold.io.mesh_topology import edge_table
from vdbmold.synthetic import gears, shapes


def _manifold(v, f):
    return Manifold(Mesh64(np.ascontiguousarray(v), np.ascontiguousarray(f).astype(np.uint64)))


@pytest.fixture(scope="module")
def small_set():
    """A gear set 60 mm across with 0.3 mm gaps (a print-in-place clearance)."""
    return gears.gear_bodies(0.3, 60.0)


def test_the_gear_set_is_separate_watertight_bodies_the_gap_apart(small_set):
    assert list(small_set) == ["sun", "planet_1", "planet_2", "planet_3", "planet_4", "ring", "carrier"]
    ms = {}
    for name, (v, f) in small_set.items():
        counts = edge_table(f)[4]
        assert np.all(counts == 2), name  # closed: every edge between two faces
        m = _manifold(v, f)
        assert m.status().name == "NoError" and m.volume() > 0, name
        ms[name] = m
    assert ms["carrier"].genus() == 3  # two plates joined by four posts
    assert all(ms[f"planet_{i}"].genus() == 1 for i in range(1, 5))  # threaded on the posts
    names = list(ms)
    closest = min(ms[a].min_gap(ms[b], 5.0) for i, a in enumerate(names) for b in names[i + 1 :])
    assert closest == pytest.approx(0.3, rel=1e-3)
    # every gear meshes with its neighbours at the gap, and sits that far from the carrier
    for i in range(1, 5):
        for other in ("sun", "ring", "carrier"):
            assert ms[f"planet_{i}"].min_gap(ms[other], 5.0) == pytest.approx(0.3, rel=1e-3), (i, other)
    v = np.concatenate([v for v, _ in small_set.values()])
    assert np.ptp(v[:, :2], axis=0) == pytest.approx([60.0, 60.0], abs=0.01)


def test_a_gap_too_wide_for_the_teeth_is_refused():
    with pytest.raises(InputError, match="leave teeth"):
        gears.gear_bodies(5.0, 60.0)


def test_the_gaps_measured_are_the_gear_sets(small_set):
    v, f = gears.gear_set(0.3, 60.0)
    record, close = gaps.measure(v, f, True, 3.0, 1.5)
    assert record["parts"] == 7 and record["bodies"] == 7
    assert record["narrowest_mm"] == pytest.approx(0.3, rel=0.01)
    # 4 planets x (sun, ring, carrier), sun-carrier and ring-carrier: 14 pairs closer than 1.5 mm
    thin = gaps.check_thin(record, "report")
    assert len(thin) == 14
    g = thin[0]
    at = np.array(g["at_mm"])
    ms = [_manifold(*b) for b in small_set.values()]
    # the middle of the narrowest gap lies half the gap from two bodies
    dot = Manifold.sphere(1e-3, 8).translate(at)
    near = sorted(m.min_gap(dot, 1.0) + 1e-3 for m in ms)
    assert near[0] == pytest.approx(0.15, abs=0.03) and near[1] == pytest.approx(0.15, abs=0.03)
    assert close["distance"].min() == pytest.approx(0.3, rel=0.01)


def test_linked_rings_are_two_bodies_their_distance_apart():
    v, f = shapes.linked_rings(30.0, 8.0, 64)
    record, _ = gaps.measure(v, f, True, 16.0, 1.5)
    assert record["bodies"] == 2
    n = len(v) // 2
    a, b = _manifold(v[:n], f[: len(f) // 2]), _manifold(v[n:], f[len(f) // 2 :] - n)
    assert record["narrowest_mm"] == pytest.approx(a.min_gap(b, 20.0), rel=0.01)
    assert 13.0 < record["narrowest_mm"] < 14.0  # the core circles are 30 mm apart, the tubes 8 mm thick


def test_a_hollow_ball_and_overlapping_parts_are_one_body():
    """The inner wall of a hollow ball is part of it (the distance between its walls is a wall's
    thickness, not a gap), and so is a part that runs through another."""

    def shell(X, Y, Z):
        return np.abs(np.sqrt(X**2 + Y**2 + Z**2) - 20.0) - 2.0

    v, f = shapes.implicit_mesh(shell, (-23, -23, -23), (23, 23, 23), 1.0)
    record, _ = gaps.measure(v, f, True, 6.0, 1.5)
    assert record["parts"] == 2 and record["bodies"] == 1 and record["between_bodies"] == []
    v1, f1 = shapes.torus(30.0, 8.0, 64, 32, axis=2)
    v2, f2 = shapes.torus(30.0, 8.0, 64, 32, axis=0)  # through the first one, crossing it twice
    record, _ = gaps.measure(np.concatenate([v1, v2]), np.concatenate([f1, f2 + len(v1)]), True, 6.0, 1.5)
    assert record["parts"] == 2 and record["bodies"] == 1 and record["between_bodies"] == []


def test_a_slot_inside_one_body_is_reported_with_its_width():
    base = Manifold.cube((20.0, 10.0, 5.0)).translate((-10.0, -5.0, 0.0))
    arm = Manifold.cube((9.5, 10.0, 24.0))
    u = base + arm.translate((-10.0, -5.0, 0.0)) + arm.translate((0.5, -5.0, 0.0))  # arms 1 mm apart
    mesh = u.to_mesh64()
    record, _ = gaps.measure(
        np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts, np.int64), True, 4.5, 1.5
    )
    assert record["bodies"] == 1 and record["between_bodies"] == []
    slot = record["slots"][0]
    assert slot["width_mm"] == pytest.approx(1.0, abs=1e-6)
    assert abs(slot["at_mm"][0]) < 1e-6 and 5.0 <= slot["at_mm"][2] <= 24.0


@pytest.fixture(scope="module")
def thin_set_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("gears") / "gears_0.3.stl"
    shapes.write_stl(p, *gears.gear_set(0.3, 60.0))
    return p


def test_gaps_thinner_than_min_silicone_are_refused_before_any_grid_with_where(thin_set_file, tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "vdbmold", "design", str(thin_set_file), "-o", str(tmp_path / "out")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2, r.stderr
    errors = [line for line in r.stderr.splitlines() if "error" in line]
    assert len(errors) == 1
    assert "0.30 mm apart at (" in errors[0] and "--min-silicone" in errors[0] and "--gaps fuse" in errors[0]
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    info = subprocess.run([sys.executable, "-m", "vdbmold", "info", str(thin_set_file)], capture_output=True, text=True)
    assert info.returncode == 0 and "design           would refuse: bodies" in info.stdout, info.stdout
    assert "(thinner than --min-silicone 1.5 mm)" in info.stdout
    t = time.process_time()  # the processor's time: the machine's other work does not count
    with pytest.raises(InputError, match=r"come 0\.30 mm apart at \(") as e:
        pipeline.run(thin_set_file, {})
    assert time.process_time() - t < 10
    assert "grid" not in str(e.value)


def test_gaps_fuse_bridges_the_bodies_into_one_piece(thin_set_file):
    d = pipeline.run(thin_set_file, {"gaps": "fuse", "resolution": 48}, stages=["load", "grid"])
    g = d.gaps
    assert g["bodies"] == 1 and g["before"]["bodies"] == 7
    assert len(g["bridged"]) == 14 and all(b["area_mm2"] > 0 and b["bridges"] > 0 for b in g["bridged"])
    assert g["bridged_area_mm2"] == pytest.approx(sum(b["area_mm2"] for b in g["bridged"]))
    m = _manifold(d.mesh.vertices, d.mesh.faces)
    assert m.status().name == "NoError" and len(m.decompose()) == 1
    assert any(r["what"] == "bridged gaps" for r in d.mesh.repairs)
    assert any("will not move" in n for n in d.notes)


def _pair(gap):
    """Two 20 mm cubes `gap` mm apart along x."""
    cube = Manifold.cube((20.0, 20.0, 20.0), True)
    mesh = (cube + cube.translate((20.0 + gap, 0.0, 0.0))).to_mesh64()
    return np.asarray(mesh.vert_properties)[:, :3].copy(), np.asarray(mesh.tri_verts, dtype=np.int64).copy()


def test_a_castable_gap_the_voxel_cannot_resolve_makes_the_grid_finer(tmp_path):
    p = tmp_path / "pair.stl"
    shapes.write_stl(p, *_pair(2.0))
    d = pipeline.run(p, {"resolution": 48}, stages=["load", "grid"])
    assert d.gaps["narrowest_mm"] == pytest.approx(2.0, abs=1e-6)
    assert d.grid.voxel_size == pytest.approx(0.66)
    assert d.gap_voxel["voxel_size_mm"] == pytest.approx(0.66)
    assert any("three across the gap" in n for n in d.notes)
    with pytest.raises(InputError, match=r"use --voxel-size 0\.66 or smaller"):
        pipeline.run(p, {"voxel_size": 1.0}, stages=["load", "grid"])
    with pytest.raises(InputError, match="raise --max-memory"):
        pipeline.run(p, {"resolution": 48, "max_memory": 200}, stages=["load", "grid"])
    assert pipeline.run(p, {"voxel_size": 0.66}, stages=["load", "grid"]).grid.voxel_size == 0.66


def test_design_json_and_info_show_the_gaps(tmp_path):
    p = tmp_path / "pair.stl"
    shapes.write_stl(p, *_pair(6.0))
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "vdbmold", "design", str(p), "-o", str(out), "--resolution", "40", "--no-parts"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    g = json.loads((out / "design.json").read_text())["input"]["gaps"]
    assert g["bodies"] == 2 and g["between_bodies"][0]["gap_mm"] == pytest.approx(6.0, abs=1e-6)
    page = (out / "report.html").read_text()
    assert "Bodies and gaps" in page and '<td>1 and 2</td><td class="num">6.00</td>' in page
    r = subprocess.run(
        [sys.executable, "-m", "vdbmold", "info", str(p), "--resolution", "40"], capture_output=True, text=True
    )
    assert "bodies           2" in r.stdout and "come 6.00 mm apart" in r.stdout, r.stdout
