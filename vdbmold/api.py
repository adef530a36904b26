"""The library functions behind the commands: what `vdbmold design`, `info`, `check`, `report`,
`slice` (slice_parts), `compare` and `batch` call, and the Python API.

    from vdbmold import api

    result = api.design("data/trefoil_tube.stl", "trefoil_mold", {"resolution": 64}, force=True)
    result.code, [piece["betti"] for piece in result.design.pieces]
    api.info("data/trefoil_tube.stl").closed
    api.check("trefoil_mold").balls

Each takes plain values (paths, a {name: value} dict of parameters as in params.PARAMETERS),
returns a result object and prints nothing; the CLI (cli.py) parses, calls one of them and
prints. Bad input raises InputError, a stage without a solution StageError.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vdbmold import memory, pipeline
from vdbmold import params as params_mod
from vdbmold.analysis import gaps, release, solid
from vdbmold.batch import runner as batch_runner
from vdbmold.errors import InputError, StageError, VdbmoldError, one_line
from vdbmold.io import atomic, load, vdb
from vdbmold.io.design_json import write_json
from vdbmold.parts import checks, slicing
from vdbmold.parts.export import read_stl
from vdbmold.parts.split import Joint, PrintPlan
from vdbmold.reference import compare as compare_mod
from vdbmold.report import page
from vdbmold.report.design_folder import DesignFolder, write_design_files
from vdbmold.state import Design
from vdbmold.synthetic import scan_sim, shapes

#: `vdbmold design MESH -o OUT`: pipeline.design_to_folder (the batch designs each model with it too)
design = pipeline.design_to_folder


def report(folder: str | Path, progress: pipeline.Progress | None = None) -> dict:
    """Rebuild a design folder's report.html, INSTRUCTIONS.md and figures/ from its files
    (`vdbmold report OUT`): {"report", "instructions", "figures", "seconds", "bytes"}."""
    DesignFolder(folder)  # one clear error, before any progress, when it is not a design folder
    with atomic.folder_lock(folder):  # it writes into the folder: not while a design replaces it
        if progress:
            progress("report", "start", None)
        r = page.write(folder)
    if progress:
        progress("report", "done", r["seconds"])
    return r


def slice_parts(
    folder: str | Path, slicer: str | None = None, log: Callable[[str, object], None] | None = None
) -> dict:
    """Slice every printed part of a design folder (`vdbmold slice OUT`): design.json's
    `printing` (print time and filament per print file and in total, parts/slicing.py) from the
    slicer (`slicer`, else the folder's --slicer, else prusa-slicer on the PATH), an estimate
    where there is none, and the report rebuilt. Returns `printing`."""
    df = DesignFolder(folder)
    if not df.parts_built:
        raise InputError(f"{folder} has no printed parts to slice (designed with --no-parts?)")
    p = params_mod.validate({k: v for k, v in df.get("parameters", default={}).items() if k in params_mod.table()})
    if slicer is not None:
        p["slicer"] = slicer
    with atomic.folder_lock(folder):
        out = slicing.slice_folder(folder, p, log)
        page.write(folder)
    return out


# --- info --------------------------------------------------------------------------------------


@dataclass
class MeshInfo:
    """What `info` found out about a mesh, and what `design` would do with it.

    mesh : the loaded mesh (io.load.LoadedMesh: report, scale, warnings, repairs, refusal)
    memory : the memory estimate on the grid design would use (memory.estimate, with the limit),
        None when the mesh was refused before
    grid : that grid, or None
    solid : the solid's report (analysis.solid.make_solid), or None
    gaps : the gaps between the bodies and the slots inside one (analysis.gaps.measure: design.json's
        input.gaps), or None when the mesh was refused before
    verdict : "go ahead", "refuse" or "stop at the solid"
    reason : why it would refuse or stop (one line), or the note it would go ahead with ("" if none)
    """

    mesh: load.LoadedMesh
    params: dict
    memory: dict | None = None
    grid: object = None
    solid: dict | None = None
    gaps: dict | None = None
    verdict: str = "go ahead"
    reason: str = ""

    @property
    def closed(self) -> bool:
        """Whether the input surface is closed (no boundary edges)."""
        return bool(self.mesh.report.closed)


def info(
    mesh: str | Path, params: dict | None = None, *, size: float | None = None, units: str | None = None
) -> MeshInfo:
    """Diagnose a mesh file and say what `design` would do with it, on the grid design would use
    with these parameters (`vdbmold info MESH`). Never refuses a mesh it can read: the refusal is
    in the result."""
    given = dict(params or {})
    if size is not None:
        given["size"] = size
    if units is not None:
        given["units"] = units
    p = params_mod.validate(given)
    m = load.load(mesh, size=p["size"], units=p["units"], params={"debris": p["debris"]}, strict=False)
    result = MeshInfo(m, p)
    if m.refusal:
        result.verdict, result.reason = "refuse", m.refusal
        return result
    state = Design(p)
    try:
        # measured first (refused after, so that the record is kept), bridged as design would
        m, result.gaps = gaps.examine(
            m, dict(p, gaps=p["gaps"] if p["gaps"] == "fuse" else "report"), pipeline.planned_voxel_size(m.vertices, p)
        )
        result.mesh = m
        state.add(mesh=m, gaps=result.gaps)
        gaps.check_thin(result.gaps, p["gaps"])
        pipeline.stage_grid(state)
    except InputError as exc:
        result.verdict, result.reason = "refuse", str(exc)
    if state.has("memory_estimate"):
        result.memory, result.grid = state.memory_estimate, state.grid
    if result.verdict != "go ahead":
        return result
    try:
        s = solid.make_solid(m.vertices, m.faces, state.grid, m.clean, m.closed, p["debris"])
    except (InputError, StageError) as exc:
        result.verdict, result.reason = "stop at the solid", str(exc)
        return result
    result.solid = s.report
    notes = []
    try:
        pipeline.check_invented(s.report, p["max_invented"], notes)
    except InputError as exc:
        result.verdict, result.reason = "refuse", str(exc)
        return result
    result.reason = notes[0] if notes else ""
    return result


# --- check -------------------------------------------------------------------------------------


@dataclass
class CheckResult:
    """The release check of a design folder, recomputed from its files.

    pieces : per silicone piece {"side", "voxels", "betti", "ball", "tunnels"} (tunnels: where
        each closes and the cut that would open it, release.locate_tunnels)
    membrane_edges : the number of membrane edges in cuts.vdb
    part_checks : the checks on the parts, from their STL files (None: the folder has no parts)
    """

    pieces: list[dict]
    membrane_edges: int
    part_checks: list[dict] | None

    @property
    def balls(self) -> bool:
        """Whether every silicone piece is a topological ball (it releases)."""
        return all(p["ball"] for p in self.pieces)

    @property
    def failed_parts(self) -> int:
        return sum(not c["ok"] for c in self.part_checks or [])

    @property
    def code(self) -> int:
        """The exit status of `vdbmold check`: 3 a check on the parts failed, 1 a piece is not a
        ball, 0 all well."""
        return 3 if self.failed_parts else (0 if self.balls else 1)


def check(folder: str | Path) -> CheckResult:
    """Recompute the release check of a design folder from its grids, and the checks on its parts
    from their STL files (`vdbmold check OUT`)."""
    out = Path(folder)
    atomic.ensure_not_written(out)  # never read a folder while it is being replaced
    for name in ("sides.vdb", "cuts.vdb"):
        if not (out / name).exists():
            raise InputError(f"{out / name} is missing: give a folder written by 'vdbmold design'")
    side, g = vdb.read_grid(out / "sides.vdb", "sides")
    packed, _ = vdb.read_grid(out / "cuts.vdb", "cuts")
    shape = tuple(max(a, b) for a, b in zip(side.shape, packed.shape))
    s = np.zeros(shape, np.int8)
    s[tuple(slice(0, n) for n in side.shape)] = np.rint(side).astype(np.int8)
    p = np.zeros(shape, np.uint8)
    p[tuple(slice(0, n) for n in packed.shape)] = np.rint(packed).astype(np.uint8)
    cuts, mem = release.unpack_cuts(p)
    pieces = []
    for piece in release.check_pieces(s, cuts):
        b = piece["betti"]
        tunnels = release.locate_tunnels(s == piece["side"], cuts, g.voxel_size, g.origin)[:10] if b[1] or b[2] else []
        pieces.append({**piece, "ball": b == [1, 0, 0], "tunnels": tunnels})
    return CheckResult(pieces, int(sum(m.sum() for m in mem)), _part_checks(out))


def _part_checks(out: Path) -> list[dict] | None:
    """The checks on the parts of a design folder, from their STL files (parts/checks.py); None
    when the folder has no parts."""
    doc = json.loads((out / "design.json").read_text())
    pj = doc.get("parts") or {}
    fab = doc.get("fabrication") or {}
    if not pj:
        return None
    meshes = {}
    for name, e in pj.items():
        f = out / e["file"]
        if not f.exists():
            raise InputError(f"{f} is missing: the folder's design.json lists it among the parts")
        meshes[name] = read_stl(f)
    obj = read_stl(out / "object.stl") if (out / "object.stl").exists() else None
    channels = list(fab.get("pour_holes", [])) + list(fab.get("vents", []))
    pour = min((c["diameter_mm"] for c in channels if c["kind"] == "pour hole"), default=5.0)
    voxel = checks.check_voxel(float(doc["grid"]["voxel_size"]), pour)
    bores = {n: e["bores"] for n, e in pj.items() if "bores" in e}
    paths = {n: e.get("boolean", {}).get("path") for n, e in pj.items()}
    bed = (doc.get("parameters") or {}).get("bed")  # none in a folder designed before the bed was a parameter
    bed = params_mod.parse_bed(bed) if bed is not None else None
    plans = {n: _print_plan(out, n, e) for n, e in pj.items() if e.get("pieces") or e.get("split_why")}
    results, _ = checks.fabrication_checks(meshes, channels, obj, voxel, paths, bores, bed, plans)
    return results


def _print_plan(out: Path, name: str, e: dict) -> PrintPlan:
    """A part's print plan as its design folder holds it: its pieces' STL files (design.json
    parts.NAME.pieces), or why it could not be cut for the bed."""
    pieces = []
    for piece in e.get("pieces") or []:
        f = out / piece["file"]
        if not f.exists():
            raise InputError(f"{f} is missing: the folder's design.json lists it among the pieces of {name}")
        pieces.append((piece["name"], read_stl(f)))
    joints = [
        Joint(
            j["tongue_on"],
            j["groove_in"],
            np.asarray(j["point"]),
            np.asarray(j["normal"]),
            100 * j["tongue_cm2"],
            100 * j["section_cm2"],
            j.get("gap_mm3"),
        )
        for j in e.get("joints") or []
    ]
    return PrintPlan(name, pieces, joints, not e.get("split_why"), e.get("split_why") or "")


# --- compare and batch -------------------------------------------------------------------------


@dataclass
class CompareResult:
    """The voxel design and the tetrahedral reference side by side (compare.json's `doc`);
    `tet` is None when TetGen failed (doc["tet"]["failed"] says why), and `code` is then 1."""

    design: Design
    tet: object
    doc: dict

    @property
    def code(self) -> int:
        return 1 if self.tet is None else 0


def compare(
    mesh: str | Path,
    out: str | Path,
    params: dict | None = None,
    *,
    tet_edge: float | str | None = None,
    samples: int = 100000,
    force: bool = False,
    progress: pipeline.Progress | None = None,
) -> CompareResult:
    """The voxel design and the paper's method on a tetrahedral mesh of the same silicone volume
    (`vdbmold compare`): OUT/voxel/ (the design folder without its report), compare.json and the
    tet surfaces. `tet_edge`: mm, "paper" (0.0065 of the bounding-box diagonal) or None (the
    voxel size)."""
    atomic.check_target(out, force)
    if samples < 1000:
        raise InputError(f"--samples must be at least 1000, not {samples}")
    if tet_edge is not None and tet_edge != "paper":
        try:
            tet_edge = float(tet_edge)
        except (TypeError, ValueError):
            tet_edge = float("nan")
        if not tet_edge > 0:
            raise InputError(f"--tet-edge must be a positive length in mm or 'paper', not {tet_edge}")
    with atomic.folder_lock(out):
        voxel, tet, doc = compare_mod.run(mesh, params, tet_edge=tet_edge, samples=samples, progress=progress)
        with atomic.atomic_folder(out, force) as tmp:
            (tmp / "voxel").mkdir()
            write_design_files(voxel, tmp / "voxel", memory.peak_memory_mb())
            compare_mod.write_outputs(tmp, voxel, tet, doc)
            write_json(tmp / "compare.json", doc)
    return CompareResult(voxel, tet, doc)


def batch(
    source: str | Path,
    out: str | Path,
    params: dict | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    quiet: bool = False,
    timeout: float | None = None,
) -> dict:
    """A design for every mesh of a folder or list file, each into OUT/<name>/ (`vdbmold batch`):
    batch.runner.run's {"rows", "csv", "html", ...}."""
    p = dict(params or {})
    size, units = p.pop("size", None), p.pop("units", None)
    return batch_runner.run(
        source, out, p, size, units, workers=workers, scheduler=scheduler, force=force, quiet=quiet, timeout=timeout
    )


# --- selftest ----------------------------------------------------------------------------------


#: The designs `selftest` makes: (what it tries, the shape, the parameters). Coarse grids: they
#: run in seconds once the kernels are compiled, and call every kernel the default design and the
#: common options call (a closed mesh on the exact path, a scan on the voxel path, --refine).
SELFTEST = (
    ("a closed mesh, every part (exact booleans)", "knot", {"resolution": 64}),
    ("an open scan, every part (voxel booleans)", "scan", {"resolution": 64}),
    ("--refine 2, the analysis", "knot", {"resolution": 48, "refine": 2, "parts": False}),
)


@dataclass
class SelftestStep:
    """One design of `selftest`: what it tries, its seconds, whether it ended well and why not."""

    what: str
    seconds: float
    ok: bool
    detail: str = ""


def _selftest_shape(kind: str, folder: Path) -> Path:
    """The selftest's inputs, made by vdbmold itself: the default model (a trefoil knot tube,
    150 mm) and a scan of a vase that stood on a table (no base, a ragged rim)."""
    path = folder / f"{kind}.stl"
    if kind == "knot":
        v, f = shapes.torus_knot_tube(2, 3, size=150.0)
    else:
        v, f = scan_sim.remove_base(*shapes.vessel(h=2.0))
    shapes.write_stl(path, v, f)
    return path


def selftest(progress: Callable[[SelftestStep], None] | None = None) -> list[SelftestStep]:
    """Check an installation (`vdbmold selftest`; tools/setup.sh runs it): design a few small
    models through every stage into a temporary folder, each checked as `design` checks it (both
    silicone pieces balls, every check on the parts passed). On the way every numba kernel the
    default design and the common options use is compiled into the cache, so that the first real
    design runs as fast as the second. `progress(step)` is told of each design as it ends."""
    steps = []
    with tempfile.TemporaryDirectory(prefix="vdbmold-selftest-") as tmp:
        work = Path(tmp)
        for i, (what, kind, p) in enumerate(SELFTEST):
            t0 = time.perf_counter()
            try:
                r = design(_selftest_shape(kind, work), work / f"out{i}", p)
                balls = all(piece["ball"] for piece in r.design.pieces)
                ok = r.code == 0 and balls
                detail = "; ".join(r.errors) or ("" if balls else "a silicone piece is not a ball")
            except VdbmoldError as exc:
                ok, detail = False, one_line(exc)
            step = SelftestStep(what, round(time.perf_counter() - t0, 2), ok, detail)
            steps.append(step)
            if progress:
                progress(step)
    return steps
