"""The memory estimate (memory.py) and --max-memory: parsing, the refusal before any grid is
allocated with a voxel size that fits, the estimate's growth with the voxel count, its record in
design.json, and how it compares with what a small run really takes."""

import json
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import trimesh

from vdbmold import cli, config, memory, pipeline
from vdbmold.errors import InputError
from vdbmold.grid import grid_for_bounds, grid_shape
from vdbmold.params import parse_memory, validate
from vdbmold.state import Design

ROOT = Path(__file__).resolve().parents[1]
STAGES = pipeline.STAGE_NAMES


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    p = tmp_path_factory.mktemp("mem") / "sphere.stl"
    trimesh.creation.icosphere(3, radius=20.0).export(p)
    return p


@pytest.mark.parametrize(
    "text, mb",
    [
        ("8GB", 8192.0),
        ("8000MB", 8000.0),
        ("8 GiB", 8192.0),
        ("512", 512.0),
        (512, 512.0),
        ("1.5g", 1536.0),
        ("2048k", 2.0),
        ("1T", 1024.0**2),
    ],
)
def test_sizes_are_parsed_to_mb(text, mb):
    assert parse_memory(text) == pytest.approx(mb)
    assert validate({"max_memory": text})["max_memory"] == pytest.approx(mb)


@pytest.mark.parametrize("bad", ["abc", "-1GB", -5, 0, "0", "8 parsecs", "nan", float("inf"), True, [8]])
def test_bad_sizes_are_refused_with_a_clear_error(bad):
    with pytest.raises(InputError, match=r"--max-memory must be"):
        validate({"max_memory": bad})


def test_the_default_limit_is_a_share_of_the_machines_memory():
    phys = memory.physical_memory_mb()
    assert phys is not None and phys > 100
    limit, source = memory.limit_mb(None)
    assert limit == pytest.approx(config.MAX_MEMORY_SHARE * phys)
    assert "%" in source
    assert memory.limit_mb(1234.0) == (1234.0, "--max-memory")


def _grid_only(path, params):
    """The load and grid stages alone: the estimate for a whole design, no grid-sized array."""
    d = Design(validate(params))
    d.add(input_path=str(path), size=None, units=None)
    pipeline.stage_load(d)
    pipeline.stage_grid(d)
    return d


def test_the_estimate_grows_with_the_voxel_count(sphere):
    p = validate({})
    base = memory.estimate((100, 100, 100), 1.0, 1000, p, STAGES)
    big = memory.estimate((200, 200, 200), 1.0, 1000, p, STAGES)
    grid_part = lambda e: e["peak_mb"] - e["fixed_mb"]  # noqa: E731
    assert grid_part(big) == pytest.approx(8 * grid_part(base), rel=1e-3)
    assert base["peak_stage"] == "parts" and base["fixed_mb"] > 100
    # on a real model: the grid-sized part goes with N ~ 1 / v^3
    e = {v: _grid_only(sphere, {"voxel_size": v}).memory_estimate for v in (2.0, 1.0)}
    ratio = grid_part(e[1.0]) / grid_part(e[2.0])
    assert ratio == pytest.approx(e[1.0]["voxels"] / e[2.0]["voxels"], rel=0.01)
    assert 6 < ratio < 9
    # a refined design's parts take more (its coarse membranes' larger shells and metamolds)
    refined = memory.estimate((200, 200, 200), 1.0, 1000, validate({"refine": 2}), STAGES)
    assert refined["peak_stage"] == "parts"
    assert refined["peak_mb"] - big["peak_mb"] == pytest.approx(
        config.MEMORY_REFINE_BYTES_PER_VOXEL["parts"] * 200**3 / 2**20, abs=0.2
    )
    # ... and its escape stage (the band's solve beside the coarse analysis)
    assert refined["stages_mb"]["escape"] - big["stages_mb"]["escape"] == pytest.approx(
        config.MEMORY_REFINE_BYTES_PER_VOXEL["escape"] * 200**3 / 2**20, abs=0.2
    )
    assert refined["stages_mb"]["release"] == big["stages_mb"]["release"]
    assert (
        memory.estimate((200, 200, 200), 1.0, 1000, validate({"refine": 2, "parts": False}), STAGES)["peak_mb"]
        == memory.estimate((200, 200, 200), 1.0, 1000, validate({"parts": False}), STAGES)["peak_mb"]
    )
    # without the parts the peak is an analysis stage, and lower
    no_parts = memory.estimate((200, 200, 200), 1.0, 1000, validate({"parts": False}), STAGES)
    assert no_parts["peak_stage"] != "parts"
    assert no_parts["peak_mb"] < memory.estimate((200, 200, 200), 1.0, 1000, p, STAGES)["peak_mb"]


def test_a_tiny_limit_refuses_before_any_grid_stage_with_a_voxel_size_that_fits(sphere):
    est = _grid_only(sphere, {"voxel_size": 1.0}).memory_estimate
    assert est["peak_mb"] == pytest.approx(
        est["fixed_mb"] + est["bytes_per_voxel"] * est["voxels"] / memory.MB, abs=0.2
    )
    limit = est["fixed_mb"] + 0.2 * (est["peak_mb"] - est["fixed_mb"])  # room for a fifth of the grid
    started = []
    with pytest.raises(InputError) as err:
        pipeline.run(
            sphere,
            {"voxel_size": 1.0, "max_memory": limit},
            progress=lambda stage, event, s: started.append(stage) if event == "start" else None,
        )
    assert started == ["load", "grid"]  # nothing that allocates a grid ran
    msg = str(err.value)
    assert "\n" not in msg and "more than the" in msg and f"{limit:.0f} MB" in msg
    assert f"{est['peak_mb']:.0f} MB" in msg or f"{est['peak_mb'] / 1024:.1f} GB" in msg
    fit = float(re.search(r"--voxel-size ([0-9.]+) or larger", msg).group(1))
    assert fit > 1.0
    # the suggested voxel size does fit, and it is not far from the smallest that does
    ok = _grid_only(sphere, {"voxel_size": fit, "max_memory": limit}).memory_estimate
    assert ok["peak_mb"] <= limit
    with pytest.raises(InputError):
        _grid_only(sphere, {"voxel_size": fit * 0.9, "max_memory": limit})


def test_the_command_line_refuses_in_one_line(sphere, tmp_path, capsys):
    est = _grid_only(sphere, {"voxel_size": 1.0}).memory_estimate
    limit = round(est["fixed_mb"] + 0.2 * (est["peak_mb"] - est["fixed_mb"]))
    rc = cli.main(
        [
            "design",
            str(sphere),
            "-o",
            str(tmp_path / "out"),
            "--voxel-size",
            "1",
            "--max-memory",
            f"{limit}MB",
            "--quiet",
        ]
    )
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and f"{limit} MB allowed (--max-memory); use --voxel-size" in err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    rc = cli.main(["design", str(sphere), "-o", str(tmp_path / "out"), "--max-memory", "abc", "--quiet"])
    assert rc == 2 and "--max-memory must be a size" in capsys.readouterr().err


def test_info_prints_the_estimate(sphere, capsys):
    assert cli.main(["info", str(sphere), "--voxel-size", "2"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"memory +about [0-9.]+ GB at its peak \(parts stage\) on a \d+x\d+x\d+ grid at 2 mm", out)
    assert "would go ahead" in out
    est = _grid_only(sphere, {"voxel_size": 0.5}).memory_estimate
    limit = est["fixed_mb"] + 0.2 * (est["peak_mb"] - est["fixed_mb"])
    assert cli.main(["info", str(sphere), "--voxel-size", "0.5", "--max-memory", f"{limit:.0f}MB"]) == 0
    out = capsys.readouterr().out
    assert "memory " in out and "would refuse" in out and "--voxel-size" in out


def test_a_design_records_the_estimate_and_its_limit(sphere, tmp_path):
    out = tmp_path / "d"
    rc = cli.main(
        ["design", str(sphere), "-o", str(out), "--voxel-size", "4", "--no-parts", "--max-memory", "3GB", "--quiet"]
    )
    assert rc == 0
    doc = json.loads((out / "design.json").read_text())
    assert doc["parameters"]["max_memory"] == 3072.0
    est = doc["memory_estimate"]
    assert doc["memory_estimate_mb"] == est["peak_mb"] > 0
    assert est["limit_mb"] == 3072.0 and est["limit"] == "--max-memory"
    assert "parts" not in est["stages_mb"] and est["voxels"] == int(np.prod(doc["grid"]["shape"]))
    assert doc["peak_memory_mb"] > 0
    # --config reuses it, and the command line overrides it
    argv = ["design", str(sphere), "-o", "x", "--config", str(out / "design.json")]
    assert cli.design_params(cli.build_parser().parse_args(argv))["max_memory"] == 3072.0
    argv += ["--max-memory", "5GB"]
    assert cli.design_params(cli.build_parser().parse_args(argv))["max_memory"] == 5120.0


CHILD = r"""
import json, sys
from vdbmold import pipeline
def status(key):
    with open("/proc/self/status") as f:
        return next(int(l.split()[1]) for l in f if l.startswith(key + ":")) / 1024
params = {"parts": False, "directions": 64, "samples": 4000}
start = status("VmRSS")
pipeline.run(sys.argv[1], dict(params, voxel_size=4.0))  # loads (or compiles) the kernels
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")  # the high-water mark starts again from here
before = status("VmRSS")
d = pipeline.run(sys.argv[1], dict(params, voxel_size=float(sys.argv[2])))
print(json.dumps({"start": start, "before": before, "peak": status("VmHWM"), "estimate": d.memory_estimate}))
"""


@pytest.mark.skipif(not Path("/proc/self/clear_refs").exists(), reason="reads /proc")
def test_the_estimate_is_above_what_a_small_run_takes(sphere):
    r = subprocess.run([sys.executable, "-c", CHILD, str(sphere), "0.8"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout.strip().splitlines()[-1])
    est = m["estimate"]
    assert est["peak_stage"] == "release"
    # what the design added at its peak to a process whose kernels were loaded already (by a coarse
    # run: a compile, when the cache is cold, is no part of a design's memory), against the
    # estimate's grid-sized part: above it, within a generous factor
    added = m["peak"] - m["before"]
    grid_part = est["peak_mb"] - est["fixed_mb"]
    assert added <= grid_part <= 4 * added, m
    # and the whole estimate is above everything the process took for its designs
    assert m["peak"] - m["start"] <= est["peak_mb"], m


def test_grids_the_kernels_cannot_index_are_refused():
    with pytest.raises(InputError, match="kernels can index"):
        grid_for_bounds(np.array([[0.0, 0, 0], [100, 100, 100]]), 10.0, voxel_size=0.01)
    with pytest.raises(InputError, match="larger --voxel-size"):
        grid_shape([100.0, 100.0, 100.0], 1e-310)
    # a fine grid that is only large is the memory check's business, not the grid's
    g = grid_for_bounds(np.array([[0.0, 0, 0], [400, 400, 400]]), 10.0, voxel_size=0.5)
    assert g.n_voxels > 400**3


def test_freed_results_say_so():
    @dataclass
    class Pair:
        a: np.ndarray
        b: np.ndarray

    d = Design({})
    d.add(x=np.zeros(3), pair=Pair(np.zeros(2), np.ones(2)))
    d.free("x", "pair.b", "missing", why="before the parts stage")
    with pytest.raises(AttributeError, match="freed 'x' before the parts stage to save memory"):
        _ = d.x
    assert d.pair.b is None and np.all(d.pair.a == 0)
    assert not d.has("x")


def test_a_packed_array_is_the_array_bit_for_bit_in_a_fraction_of_its_bytes():
    rng = np.random.default_rng(3)
    dist = np.zeros((40, 30, 20), np.float32)
    inside = rng.random(dist.shape) < 0.3
    dist[inside] = rng.random(int(inside.sum()), dtype=np.float32) * 50
    dist[0, 0, :3] = (-0.0, 0.0, -1.5)  # a negative zero is a value (its sign bit is set), kept as it is
    flags = rng.random((39, 30, 20)) < 0.01
    tags = (rng.integers(0, 3, flags.shape) * flags).astype(np.int8)
    for a in (dist, flags, tags, np.zeros((5, 4, 3), np.int32), np.full((2, 3), 7, np.int64)):
        pk = memory.Packed(a)
        back = np.asarray(pk)
        assert back.dtype == a.dtype and back.shape == a.shape and pk.shape == a.shape and pk.ndim == a.ndim
        assert np.array_equal(back.view(np.uint8), a.view(np.uint8))  # bit for bit
        assert not back.flags.writeable
        assert np.array_equal(np.asarray(pk, dtype=np.float64), a.astype(np.float64))
    assert np.signbit(np.asarray(memory.Packed(dist))[0, 0, 0])
    # a bit per voxel and the nonzero values
    assert memory.Packed(dist).nbytes == dist.size // 8 + 4 * int(np.count_nonzero(dist.view(np.uint32)))
    assert memory.Packed(flags).nbytes < flags.nbytes / 4
    # the cut flags' tuple, packed axis by axis; what is not an array stays as it is
    three = memory.Packed.of((flags, flags[:, :, :-1], flags[:, :-1]))
    assert isinstance(three, tuple) and [p.shape for p in three] == [(39, 30, 20), (39, 30, 19), (39, 29, 20)]
    assert np.count_nonzero(three[1]) == np.count_nonzero(flags[:, :, :-1])
    assert memory.Packed.of(None) is None and memory.Packed.of(three[0]) is three[0]


def test_packed_results_read_back_with_asarray():
    @dataclass
    class Pair:
        a: np.ndarray
        b: np.ndarray

    d = Design({})
    flags = (np.eye(4, dtype=bool), np.ones((4, 4), bool))
    d.add(x=np.arange(12.0).reshape(3, 4), pair=Pair(np.zeros(2), np.arange(5)), cuts=flags)
    d.pack("x", "pair.b", "cuts", "missing")
    assert isinstance(d.x, memory.Packed) and np.array_equal(np.asarray(d.x), np.arange(12.0).reshape(3, 4))
    assert isinstance(d.pair.b, memory.Packed) and np.array_equal(np.asarray(d.pair.b), np.arange(5))
    assert isinstance(d.pair.a, np.ndarray)  # the rest of the result as it was
    assert [np.count_nonzero(c) for c in d.cuts] == [4, 16]
    d.pack("x")  # packing twice changes nothing
    assert np.array_equal(np.asarray(d.x), np.arange(12.0).reshape(3, 4))


def test_the_pipeline_packs_only_what_the_parts_stage_does_not_read_as_an_array():
    # the parts stage (vdbmold/parts) reads the membrane flags through np.asarray alone, and none
    # of the other packed results
    src = "\n".join(p.read_text() for p in (ROOT / "vdbmold" / "parts").glob("*.py"))
    for name in pipeline.PACK_BEFORE_PARTS:
        base = name.split(".")[0]
        uses = re.findall(rf"design\.{base}\b[^\n]*", src)
        assert base == "membrane_cuts" or not uses, (name, uses)
    assert "np.asarray(membrane_cuts[a], bool)" in (ROOT / "vdbmold" / "parts" / "silicone.py").read_text()
    assert set(memory.PACKED_BEFORE_PARTS) == {
        f"{n} ({t})"
        for n, t in (
            ("escape.distance", "float32"),
            ("escape.side", "int8"),
            ("cuts", "3 bool"),
            ("cut_tags", "3 int8"),
            ("membrane_cuts", "3 bool"),
        )
    }
    assert {k.split(" ")[0] for k in memory.PACKED_BEFORE_PARTS} == set(pipeline.PACK_BEFORE_PARTS)


def test_the_fabrication_grid_is_a_whole_multiple_of_the_analysis_voxel_up_to_1mm_and_the_estimate_follows_it():
    from vdbmold.params import fab_voxel_size

    p = validate({})
    assert config.FAB_VOXEL_MAX == 1.0
    for h, want in (
        (2.0, 2.0),
        (1.0, 1.0),
        (0.969, 0.969),
        (0.75, 0.75),
        (0.5, 1.0),
        (0.35, 0.7),
        (0.3, 0.9),
        (0.25, 1.0),
        (0.2, 1.0),
    ):
        assert fab_voxel_size(p, h) == pytest.approx(want, rel=1e-12), h
    assert fab_voxel_size(validate({"fab_voxel_size": 0.5}), 0.5) == 0.5  # as asked
    assert fab_voxel_size(validate({"fab_voxel_size": 1.0}), 0.35) == 1.0
    same = memory.stage_bytes_per_voxel(validate({"fab_voxel_size": 0.5}), 0.5, STAGES)["parts"]
    # a coarser fabrication grid: the fab-grid figure at (h / h_fab)^3 of a voxel per voxel
    coarse = memory.stage_bytes_per_voxel(p, 0.5, STAGES)["parts"]
    assert coarse == pytest.approx(
        memory.stage_bytes_per_voxel(validate({"fab_voxel_size": 1.0}), 0.5, STAGES)["parts"]
    )
    assert same - coarse == pytest.approx(config.MEMORY_PARTS_FAB_BYTES_PER_VOXEL * (1 - 0.5**3))
