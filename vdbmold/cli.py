"""Command line: `vdbmold design MESH -o OUT`, `vdbmold report OUT`, `info`, `check`, `compare`, `batch`.

Errors are one line on stderr (the traceback too with --debug) and an exit code: 2 bad input,
3 a stage found no solution, 4 a broken environment, 1 another failure, 70 a bug.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import threading
import time
import traceback

import numpy as np

from vdbmold import __version__, config, memory
from vdbmold.errors import InputError, VdbmoldError


class Progress:
    """Per-stage progress: on a terminal a live line (a bar of the stages done, the share of them,
    the running stage and its time so far); plain lines, one per stage, when the output is not a
    terminal; nothing if quiet.

    It is the `progress(stage, event, seconds)` callback of pipeline.run: event "start" (seconds
    None) or "done".
    """

    BAR = 20

    def __init__(self, quiet: bool, stream=sys.stderr, total: int | None = None):
        self.quiet = quiet
        self.stream = stream
        self.tty = stream.isatty()
        self.total = total
        self.done = 0
        self.t0 = time.perf_counter()
        self._stage = None
        self._t_stage = 0.0
        self._lock = threading.Lock()
        self._stop = None

    def _line(self):
        elapsed = time.perf_counter() - self._t_stage
        if self.total:
            frac = min(self.done / self.total, 1.0)
            n = int(round(self.BAR * frac))
            return f"  [{'#' * n}{'-' * (self.BAR - n)}] {frac:4.0%}  {self._stage:<12} {elapsed:6.1f} s"
        return f"  {self._stage:<12} ... {elapsed:6.1f} s"

    def _tick(self, stop):
        while not stop.wait(0.5):
            with self._lock:
                if self._stop is stop:
                    self.stream.write("\r" + self._line())
                    self.stream.flush()

    def __call__(self, stage, event, seconds):
        if self.quiet:
            return
        if event == "start":
            self._stage, self._t_stage = stage, time.perf_counter()
            if self.tty:
                with self._lock:
                    self.stream.write("\r" + self._line())
                    self.stream.flush()
                    self._stop = threading.Event()
                threading.Thread(target=self._tick, args=(self._stop,), daemon=True).start()
            return
        self.done += 1
        line = f"  {stage:<12} {seconds:7.2f} s"
        if self.tty:
            with self._lock:
                if self._stop is not None:
                    self._stop.set()
                    self._stop = None
                self.stream.write("\r" + line + " " * max(0, len(self._line()) - len(line)) + "\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def message(self, text):
        if not self.quiet:
            self.stream.write(text + "\n")
            self.stream.flush()


def _add_scale_args(p):
    g = p.add_mutually_exclusive_group()
    g.add_argument("--size", type=float, metavar="MM", help="scale so the longest side is MM millimetres")
    g.add_argument("--units", choices=sorted(config.UNIT_SCALE), help="the file's units (default: mm)")


class _Retired(argparse.Action):
    """An option that was retired: one line saying what replaced it."""

    def __call__(self, parser, namespace, values, option_string=None):
        parser.error(
            f"{option_string} was retired: large openings are no longer filled by fans; the solid "
            "closes them with the winding number, and --max-invented F sets how much of its surface "
            f"may be invented (default {config.DEFAULTS['max_invented']})"
        )


def _add_repair_args(p):
    d = config.DEFAULTS
    p.add_argument(
        "--max-invented",
        type=float,
        default=d["max_invented"],
        metavar="F",
        help="refuse when more than F of the solid's surface lies where no input triangle is "
        f"(closed openings, a base never scanned; default {d['max_invented']})",
    )
    p.add_argument(
        "--debris",
        type=float,
        default=d["debris"],
        metavar="F",
        help=f"drop parts smaller than F of the largest (default {d['debris']})",
    )
    for old in ("--max-hole", "--flat-hole"):
        p.add_argument(old, action=_Retired, help=argparse.SUPPRESS)


def _add_memory_arg(p):
    p.add_argument(
        "--max-memory",
        metavar="SIZE",
        help="stop before any grid is allocated when the estimated peak memory exceeds SIZE "
        "(e.g. 8GB, 8000MB, or a number of MB; default "
        f"{config.MAX_MEMORY_SHARE * 100:.0f}%% of the machine's memory); the message gives the "
        "voxel size that fits",
    )


def _add_design_args(pd, target=True):
    """The options of design (and compare, batch): with `target`, the MESH, -o OUT and --force of
    one design too (batch has its own)."""
    d = config.DEFAULTS
    if target:
        pd.add_argument("mesh", help="the object: OBJ, STL, PLY, OFF, GLB or GLTF")
        pd.add_argument("-o", "--out", required=True, metavar="OUT", help="output folder (must be new or empty)")
    pd.add_argument(
        "--config",
        metavar="FILE",
        help="read parameters from FILE: a TOML file of parameter names (as the options below, "
        "dashes or underscores) or a design.json, whose parameters reproduce that design; "
        "options given here override the file",
    )
    if target:
        pd.add_argument("--force", action="store_true", help="replace a non-empty OUT")
    pd.add_argument("--quiet", action="store_true", help="print nothing but errors")
    _add_scale_args(pd)
    grid = pd.add_mutually_exclusive_group()
    grid.add_argument("--voxel-size", type=float, metavar="MM", help="voxel size (overrides --resolution)")
    grid.add_argument(
        "--resolution",
        type=int,
        default=d["resolution"],
        metavar="N",
        help=f"voxels across the mold's longest side (default {d['resolution']})",
    )
    pd.add_argument(
        "--refine",
        type=int,
        default=d["refine"],
        metavar="N",
        help="multiresolution: decide the sides and the membranes on a grid N times coarser, then "
        "solve the parting surface again on this grid in a band round it (2-"
        f"{config.REFINE_MAX}; default {d['refine']}: off)",
    )
    pd.add_argument(
        "--silicone-thickness",
        type=float,
        default=d["silicone_thickness"],
        metavar="MM",
        help=f"minimum silicone thickness r (default {d['silicone_thickness']})",
    )
    pd.add_argument(
        "--shell-thickness",
        type=float,
        default=d["shell_thickness"],
        metavar="MM",
        help=f"rigid shell wall (default {d['shell_thickness']})",
    )
    pd.add_argument(
        "--directions",
        type=int,
        default=d["directions"],
        metavar="K",
        help=f"candidate parting directions (default {d['directions']})",
    )
    pd.add_argument(
        "--hull-split",
        choices=config.CHOICES["hull_split"],
        default=d["hull_split"],
        help=f"how the outer boundary is split in two (default {d['hull_split']})",
    )
    pd.add_argument(
        "--seam-zone",
        type=float,
        default=d["seam_zone"],
        metavar="F",
        help=f"no escape targets this close to the seam, fraction of the hull diagonal (default {d['seam_zone']})",
    )
    pd.add_argument(
        "--epsilon",
        type=float,
        default=d["epsilon"],
        metavar="MM2",
        help=f"escape cost 1/(d^2 + epsilon) (default {d['epsilon']})",
    )
    pd.add_argument(
        "--escape-bias",
        choices=config.CHOICES["escape_bias"],
        default=d["escape_bias"],
        help=f"start paths at 0 or at the offset bias lambda_w (default {d['escape_bias']})",
    )
    pd.add_argument(
        "--escape-solver",
        choices=config.CHOICES["escape_solver"],
        default=d["escape_solver"],
        help=f"weighted fast marching or 26-neighbour Dijkstra (default {d['escape_solver']})",
    )
    pd.add_argument(
        "--no-membranes", action="store_true", help="no additional membranes: the parting cut alone (for comparison)"
    )
    pd.add_argument(
        "--smoothing-iterations",
        type=int,
        default=d["smoothing_iterations"],
        metavar="N",
        help=f"smoothing iterations of the cut mesh (default {d['smoothing_iterations']})",
    )
    _add_memory_arg(pd)
    _add_repair_args(pd)
    fab = pd.add_argument_group("the parts (shells, silicone pieces, metamolds, pins)")
    fab.add_argument("--no-parts", action="store_true", help="stop after the analysis: no printable parts")
    fab.add_argument(
        "--booleans",
        choices=config.CHOICES["booleans"],
        default=d["booleans"],
        help="exact (manifold3d, the input's own mesh), voxel (the object as its signed distance on the "
        "fabrication grid) or auto: exact where the input is a closed manifold and the result "
        f"passes its checks (default {d['booleans']})",
    )
    fab.add_argument(
        "--fab-voxel-size",
        type=float,
        metavar="MM",
        help="voxel of the fabrication grid: the shells' split, the flange, the plates (default: the "
        "largest whole multiple of the analysis voxel not above 1 mm, docs/fabrication.md)",
    )
    fab.add_argument(
        "--membrane-wall",
        type=float,
        default=d["membrane_wall"],
        metavar="MM",
        help=f"thickness of the metamold walls that form the membrane slits (default {d['membrane_wall']})",
    )
    fab.add_argument(
        "--no-registration",
        action="store_true",
        help="no registration noise on the parting surface between the silicone pieces",
    )
    fab.add_argument(
        "--registration-amplitude",
        type=float,
        default=d["registration_amplitude"],
        metavar="MM",
        help=f"height of the registration bumps (default {d['registration_amplitude']})",
    )
    fab.add_argument(
        "--registration-feature",
        type=float,
        default=d["registration_feature"],
        metavar="MM",
        help=f"spacing of the registration bumps (default {d['registration_feature']})",
    )
    fab.add_argument(
        "--seed", type=int, default=d["seed"], metavar="N", help=f"seed of the registration noise (default {d['seed']})"
    )
    fab.add_argument(
        "--pour-diameter",
        type=float,
        default=d["pour_diameter"],
        metavar="MM",
        help=f"resin and silicone pour holes (default {d['pour_diameter']})",
    )
    fab.add_argument(
        "--vent-diameter",
        type=float,
        default=d["vent_diameter"],
        metavar="MM",
        help=f"vents (default {d['vent_diameter']})",
    )
    fab.add_argument(
        "--bolt-diameter",
        type=float,
        default=d["bolt_diameter"],
        metavar="MM",
        help=f"bolts through the shell flange (default {d['bolt_diameter']}, M4)",
    )
    fab.add_argument(
        "--flange-width",
        type=float,
        default=d["flange_width"],
        metavar="MM",
        help=f"width of the flange the bolts go through (default {d['flange_width']})",
    )
    fab.add_argument(
        "--plate-thickness",
        type=float,
        default=d["plate_thickness"],
        metavar="MM",
        help=f"the material-saving metamolds' plate (default {d['plate_thickness']})",
    )
    fab.add_argument(
        "--silicone-density",
        type=float,
        default=d["silicone_density"],
        metavar="G_ML",
        help=f"for the silicone masses (default {d['silicone_density']} g/ml)",
    )
    fab.add_argument(
        "--resin-density",
        type=float,
        default=d["resin_density"],
        metavar="G_ML",
        help=f"for the resin mass (default {d['resin_density']} g/ml)",
    )


EPILOG = """examples:
  vdbmold design data/trefoil_tube.stl -o trefoil_mold        design a mold (about a minute)
  vdbmold design knot.obj -o knot_mold --size 150 --resolution 120
  vdbmold design knot.obj -o again --config knot_mold/design.json   the same design again
  vdbmold report trefoil_mold                                  rebuild trefoil_mold/report.html
  vdbmold info scan.ply --units cm                             what is wrong with a mesh
  vdbmold batch scans/ -o molds --resolution 120               a mold for every mesh of scans/

Open OUT/report.html in a browser for the pictures, the casting instructions and a 3D view;
OUT/INSTRUCTIONS.md has the instructions as text. Lengths are in mm throughout.
Exit status: 0 ok, 1 failed, 2 bad input, 3 a stage found no solution, 4 broken environment."""

HELP = {
    "design": (
        "design a two-piece composite mold into a folder",
        "Design a two-piece composite mold for MESH into the folder OUT: the parting directions, the "
        "silicone pieces with their membranes (cuts that let them release the object), the pouring "
        "directions and vents, the grids and meshes, design.json (every number and parameter), "
        "report.html (pictures, metrics, 3D view) and INSTRUCTIONS.md (what to print, what to pour).",
        "examples:\n"
        "  vdbmold design data/trefoil_tube.stl -o trefoil_mold\n"
        "  vdbmold design bunny.stl -o bunny_mold --size 120 --silicone-thickness 10\n"
        "  vdbmold design bunny.stl -o quick --resolution 80        a coarse grid, fast\n"
        "  vdbmold design bunny.stl -o again --config bunny_mold/design.json\n"
        "  vdbmold design bunny.stl -o tuned --config mold.toml --resolution 150\n"
        "\n"
        "mold.toml holds parameter names and values, e.g.  silicone-thickness = 12.0",
    ),
    "report": (
        "rebuild report.html and INSTRUCTIONS.md of a design folder",
        "Rebuild OUT/report.html (one self-contained page: pictures, casting instructions, release "
        "proof, metrics, parameters, an interactive 3D view; it works offline) and OUT/INSTRUCTIONS.md "
        "from the files of a folder written by 'vdbmold design'. Pictures go to OUT/figures/.",
        "example:\n  vdbmold report trefoil_mold && xdg-open trefoil_mold/report.html",
    ),
    "check": (
        "release check of a design folder: is each silicone piece a ball?",
        "Recompute the release check of a design folder from its grids: each silicone piece, with its "
        "membranes as cuts, must be a topological ball (Betti numbers 1, 0, 0). Exit status 1 when one "
        "is not, with where each tunnel closes and the cut that would open it.",
        "example:\n  vdbmold check trefoil_mold",
    ),
    "info": (
        "print mesh diagnostics and the repairs vdbmold would make",
        "Print a mesh's triangles, closedness, boundary loops, components, genus, bounding box (in the "
        "file's units, or mm after --size / --units), the likely units and the repairs 'design' would make.",
        "examples:\n  vdbmold info data/trefoil_tube.stl\n  vdbmold info scan.ply --units cm",
    ),
    "batch": (
        "design many models: locally in a process pool, or on a Dask cluster",
        "Design a mold for every mesh of FOLDER (its OBJ, STL, PLY, OFF, GLB and GLTF files) or of a list "
        "file (one path a line, # for comments, relative to the list's folder), each into OUT/<name>/ "
        "exactly as 'vdbmold design' writes it, with the same options. Locally in --workers processes, "
        "one model each at a time, or on the Dask distributed cluster at --scheduler (its workers must see "
        "the meshes and OUT at the same paths). A model that fails does not stop the others. A model done "
        "earlier with the same input and options is skipped (--force designs it again). OUT/batch.csv and "
        "OUT/batch.html (linking each report) list per model: status, seconds, peak memory, release check, "
        "membrane area, parts and the error. Exit status 0 when every model is ok, 3 when one failed.",
        "examples:\n"
        "  vdbmold batch scans/ -o molds --resolution 120          every mesh of scans/, 2 at a time here\n"
        "  vdbmold batch todo.txt -o molds --workers 1 --no-parts  the meshes todo.txt lists, one at a time\n"
        "  vdbmold batch scans/ -o molds                           again: only what changed or failed\n"
        "  vdbmold batch scans/ -o molds --scheduler tcp://10.0.0.5:8786   on a Dask cluster\n"
        "\n"
        "a Dask cluster: 'dask scheduler' on one machine (it prints its address, port 8786), then\n"
        "'dask worker tcp://HOST:8786 --nthreads 1' on each machine that designs (docs/batch.md).",
    ),
    "compare": (
        "the voxel design beside the tetrahedral reference (the paper's method)",
        "Design the mold on voxels and, beside it, with the paper's method on a tetrahedral mesh (TetGen) "
        "of the same silicone volume; write both and compare.json (side agreement, parting-surface "
        "distances in mm, membrane areas, Betti numbers, seconds and MB per stage).",
        "example:\n  vdbmold compare data/trefoil_tube.stl -o cmp --resolution 80",
    ),
}


def _common():
    """Options every subcommand takes (also accepted before the subcommand)."""
    c = argparse.ArgumentParser(add_help=False)
    c.add_argument(
        "--debug", action="store_true", default=argparse.SUPPRESS, help="on an error, print the traceback too"
    )
    return c


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="vdbmold",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Design two-piece composite molds (silicone pieces in a 3D-printed shell, "
        "and the metamolds to cast them) on voxel grids.",
        epilog=EPILOG,
    )
    ap.add_argument("--version", action="version", version=f"vdbmold {__version__}")
    ap.add_argument("--debug", action="store_true", help="on an error, print the traceback too")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    ap.subcommands = {}

    def add(name):
        short, desc, epilog = HELP[name]
        p = sub.add_parser(
            name,
            help=short,
            description=textwrap.fill(desc, 79),
            epilog=epilog,
            parents=[_common()],
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        ap.subcommands[name] = p
        return p

    pd = add("design")
    _add_design_args(pd)

    pr = add("report")
    pr.add_argument("design", metavar="OUT", help="a folder written by vdbmold design")
    pr.add_argument("--quiet", action="store_true", help="print nothing but errors")

    pc = add("check")
    pc.add_argument("design", metavar="OUT", help="a folder written by vdbmold design")

    pi = add("info")
    pi.add_argument("mesh", help="the mesh file: OBJ, STL, PLY, OFF, GLB or GLTF")
    _add_scale_args(pi)
    _add_repair_args(pi)
    ig = pi.add_mutually_exclusive_group()
    ig.add_argument("--voxel-size", type=float, metavar="MM", help="voxel size of the solid (as design)")
    ig.add_argument(
        "--resolution",
        type=int,
        default=config.DEFAULTS["resolution"],
        metavar="N",
        help=f"voxels across the mold's longest side (as design; default {config.DEFAULTS['resolution']})",
    )
    _add_memory_arg(pi)

    pb = add("batch")
    pb.add_argument(
        "inputs",
        metavar="FOLDER_OR_LIST",
        help="a folder of meshes (OBJ, STL, PLY, OFF, GLB, GLTF) or a text file listing them, one a line",
    )
    pb.add_argument(
        "-o",
        "--out",
        required=True,
        metavar="OUT",
        help="the batch's folder: OUT/<name>/ per model, OUT/batch.csv, OUT/batch.html, OUT/batch.json",
    )
    engine = pb.add_mutually_exclusive_group()
    engine.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="local worker processes, each designing one model at a time (default: the CPUs)",
    )
    engine.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="design on the Dask distributed cluster whose scheduler is at ADDR (tcp://HOST:PORT)",
    )
    pb.add_argument("--force", action="store_true", help="design again the models done earlier")
    pb.add_argument(
        "--timeout",
        type=float,
        metavar="S",
        help="seconds a model may take: one still designing then is stopped and recorded as failed (default: no limit)",
    )
    _add_design_args(pb, target=False)

    pm = add("compare")
    _add_design_args(pm)
    pm.add_argument(
        "--tet-edge",
        metavar="MM",
        help="target tet edge length in mm, or 'paper' for 0.0065 of the bounding-box diagonal "
        "(default: the voxel size)",
    )
    pm.add_argument(
        "--samples",
        type=int,
        default=100000,
        metavar="N",
        help="sample points for the side agreement and surface distances (default 100000)",
    )
    return ap


def cmd_info(args) -> int:
    """Diagnosis, repairs, and what design would do: never refuses a readable mesh."""
    from vdbmold import params as params_mod
    from vdbmold import pipeline
    from vdbmold.analysis import solid
    from vdbmold.errors import StageError
    from vdbmold.io import load
    from vdbmold.state import Design

    m = load.load(args.mesh, size=args.size, units=args.units, params={"debris": args.debris}, strict=False)
    r = m.report
    lo, hi = r.bounds
    unit = "mm" if (args.size or args.units) else "units (read as mm)"
    print(f"{args.mesh}")
    print(f"  triangles        {r.triangles}")
    print(f"  vertices         {r.vertices}")
    print(
        f"  closed           {'yes' if r.closed else 'no'} ({r.boundary_loops} boundary loops"
        f"{f', largest {r.largest_hole:.1f} mm across' if r.boundary_loops else ''})"
    )
    print(f"  non-manifold     {r.nonmanifold_edges} edges")
    print(f"  orientation      {'consistent' if r.winding_consistent else 'inconsistent'}")
    print(f"  components       {r.components}")
    print(f"  genus            {r.genus if r.genus is not None else 'n/a (not closed)'}")
    print(f"  bounding box     {r.extents[0]:.4g} x {r.extents[1]:.4g} x {r.extents[2]:.4g} {unit}")
    print(f"                   from ({lo[0]:.4g}, {lo[1]:.4g}, {lo[2]:.4g}) to ({hi[0]:.4g}, {hi[1]:.4g}, {hi[2]:.4g})")
    if m.scale != 1.0:
        print(f"  scale to mm      x{m.scale:.6g}")
    for w in m.warnings:
        print(f"  warning          {w}")
    if m.repairs:
        print("  repairs it would make:")
        for rep in m.repairs:
            print(f"    - {rep['what']}: {rep['count']} ({rep['detail']})")
    else:
        print("  repairs          none needed")
    if m.refusal:
        print(f"  design           would refuse: {m.refusal}")
        return 0
    # the solid, on the grid design would use with these options
    p = params_mod.validate(
        {
            "voxel_size": args.voxel_size,
            "resolution": args.resolution,
            "debris": args.debris,
            "max_invented": args.max_invented,
            "max_memory": args.max_memory,
        }
    )
    design = Design(p)
    design.add(mesh=m)
    refusal = None
    try:
        pipeline.stage_grid(design)
    except InputError as exc:
        refusal = exc
    if design.has("memory_estimate"):
        g = design.grid
        est = design.memory_estimate
        print(
            f"  memory           about {est['peak_mb'] / 1024:.2f} GB at its peak ({est['peak_stage']} stage) on a "
            f"{g.shape[0]}x{g.shape[1]}x{g.shape[2]} grid at {g.voxel_size:.3g} mm ({est['voxels'] / 1e6:.1f} M voxels); "
            "limit " + (f"{est['limit_mb'] / 1024:.1f} GB ({est['limit']})" if est["limit_mb"] else est["limit"])
        )
    if refusal is not None:
        print(f"  design           would refuse: {refusal}")
        return 0
    g = design.grid
    try:
        s = solid.make_solid(m.vertices, m.faces, g, m.clean, m.closed, p["debris"])
    except (InputError, StageError) as exc:
        print(f"  design           would stop at the solid: {exc}")
        return 0
    sr = s.report
    print(
        f"  solid            {sr['volume_mm3'] / 1000:.1f} cm^3 at {g.voxel_size:.3g} mm voxels, sign from "
        + ("winding numbers of the closed surface" if m.closed else "the generalized winding number of all parts")
    )
    print(
        f"  invented         {sr['invented_share']:.1%} of the solid's surface ({sr['invented_area_mm2'] / 100:.1f} cm^2) "
        f"lies farther than {sr['invented_tolerance_mm']:.2g} mm from every input triangle"
    )
    notes = []
    try:
        pipeline.check_invented(sr, p["max_invented"], notes)
    except InputError as exc:
        print(f"  design           would refuse: {exc}")
        return 0
    print("  design           would go ahead" + (f", with a note: {notes[0]}" if notes else ""))
    return 0


def _fmt(v):
    return "(" + ", ".join(f"{x:+.2f}" for x in v) + ")"


def _design_params(args) -> dict:
    return {
        "voxel_size": args.voxel_size,
        "resolution": args.resolution,
        "silicone_thickness": args.silicone_thickness,
        "shell_thickness": args.shell_thickness,
        "max_invented": args.max_invented,
        "debris": args.debris,
        "directions": args.directions,
        "hull_split": args.hull_split,
        "seam_zone": args.seam_zone,
        "epsilon": args.epsilon,
        "escape_bias": args.escape_bias,
        "escape_solver": args.escape_solver,
        "smoothing_iterations": args.smoothing_iterations,
        "membranes": not args.no_membranes,
        "refine": args.refine,
        "parts": not args.no_parts,
        "booleans": args.booleans,
        "fab_voxel_size": args.fab_voxel_size,
        "membrane_wall": args.membrane_wall,
        "registration": not args.no_registration,
        "registration_amplitude": args.registration_amplitude,
        "registration_feature": args.registration_feature,
        "seed": args.seed,
        "pour_diameter": args.pour_diameter,
        "vent_diameter": args.vent_diameter,
        "bolt_diameter": args.bolt_diameter,
        "flange_width": args.flange_width,
        "plate_thickness": args.plate_thickness,
        "silicone_density": args.silicone_density,
        "resin_density": args.resin_density,
        "max_memory": args.max_memory,
    }


#: Parameters whose command-line option has another name (the option sets the opposite).
_DEST = {"membranes": "no_membranes", "parts": "no_parts", "registration": "no_registration"}
#: Options of which only one is given: one of them on the command line overrides both from a file.
_EXCLUSIVE = (("voxel_size", "resolution"), ("size", "units"))


def _explicit(argv) -> set:
    """The option names (argparse dests) that `argv` gives explicitly, as opposed to defaults."""
    unset = object()
    ap = build_parser()
    for p in ap.subcommands.values():
        for a in p._actions:
            if a.dest != "help" and a.default is not argparse.SUPPRESS:
                a.default = unset
    return {k for k, v in vars(ap.parse_args(argv)).items() if v is not unset}


def design_params(args):
    """(params, size, units) of design/compare: the defaults, then the --config file, then the
    options given on the command line (which override the file)."""
    params = _design_params(args)
    params["size"], params["units"] = args.size, args.units
    if getattr(args, "config", None):
        from vdbmold.io import configfile

        given = _explicit(args.argv)
        blocked = set()
        for group in _EXCLUSIVE:
            if any(_DEST.get(k, k) in given for k in group):
                blocked.update(group)
        for k, v in configfile.read(args.config).items():
            if k in params and (k in blocked or _DEST.get(k, k) in given):
                continue
            params[k] = v
    size, units = params.pop("size"), params.pop("units")
    return params, size, units


def _write_report(folder, progress, debug):
    """The report into a finished design folder; returns the exception if it failed (the design is
    kept either way: `vdbmold report` can rebuild its report)."""
    from vdbmold.report import page

    progress("report", "start", None)
    t = time.perf_counter()
    try:
        page.write(folder)
    except Exception as exc:
        if debug:
            traceback.print_exc()
        return exc
    finally:
        progress("report", "done", time.perf_counter() - t)
    return None


def cmd_design(args) -> int:
    from vdbmold.io.atomic import check_target

    check_target(args.out, args.force)  # refuse early, before any work
    params, size, units = design_params(args)
    code, errors = design_to_folder(
        args.mesh,
        args.out,
        params,
        size,
        units,
        force=args.force,
        quiet=args.quiet,
        config_file=args.config,
        debug=getattr(args, "debug", False),
    )
    for line in errors:
        print(f"vdbmold: {line}", file=sys.stderr)
    return code


def design_to_folder(
    mesh, out, params: dict, size=None, units=None, *, force=False, quiet=False, config_file=None, debug=False
):
    """`vdbmold design MESH -o OUT`: the pipeline, then the design folder written atomically with
    its report, and the summary lines (on stderr unless quiet). `vdbmold batch` designs each model
    with it.

    Returns (exit code, error lines): 0 and [] when the design is complete; 3 when a check on the
    parts failed, 1 when the report failed (the folder is written either way), each with the lines
    that say why ("check failed: ...", then "error: ..."). Raises what pipeline.run raises (and
    then nothing is written).
    """
    from pathlib import Path

    from vdbmold import pipeline
    from vdbmold.io.atomic import atomic_folder, check_target
    from vdbmold.report.folder import write_design_files

    check_target(out, force)
    progress = Progress(quiet, total=len(pipeline.STAGES) + 2)  # the stages, then write and report
    progress.message(
        f"vdbmold {__version__}: designing a mold for {mesh}"
        + (f" (parameters from {config_file}, overridden by the options given)" if config_file else "")
    )
    design = pipeline.run(mesh, params, size=size, units=units, progress=progress)
    for w in design.notes:
        progress.message(f"  note: {w}")
    for rep in design.mesh.repairs:
        progress.message(f"  repair: {rep['what']}: {rep['count']} ({rep['detail']})")
    with atomic_folder(out, force) as tmp:
        progress("write", "start", None)
        with design.timed("write"):
            write_design_files(design, tmp, memory.peak_memory_mb())
        progress("write", "done", design.timings["write"])
        report_error = _write_report(tmp, progress, debug)
    out = Path(out)
    g = design.grid
    sr = design.solid_report
    progress.message(
        f"  grid {g.shape[0]}x{g.shape[1]}x{g.shape[2]} at {g.voxel_size:.3g} mm; "
        f"solid {sr['volume_mm3'] / 1000:.1f} cm^3, {sr['invented_share']:.1%} of its surface invented; "
        f"peak memory {memory.peak_memory_mb():.0f} MB"
    )
    pdir = design.parting
    progress.message(
        f"  parting directions {_fmt(pdir.d1)} and {_fmt(pdir.d2)}: "
        f"{pdir.hidden_fraction:.1%} of the surface hidden from both "
        f"(best single direction: {pdir.best_single_hidden_fraction:.1%})"
    )
    er = design.escape_report
    progress.message(
        f"  silicone {design.hull_report['omega_voxels']} voxels, sides "
        f"{er['side_voxels'][0]} / {er['side_voxels'][1]}; parting cut {er['parting_cut_edges']} edges "
        f"({er['parting_cut_area_mm2'] / 100:.0f} cm^2)"
    )
    if er.get("refine"):
        rf = er["refine"]
        progress.message(
            f"  refine {rf['factor']}: sides, loop test and release on the {rf['coarse_voxel_size']:.3g} mm grid; "
            f"the parting surface solved again in a band of {rf['band_share_of_omega']:.1%} of the silicone, "
            f"{rf['band_voxels_moved']} voxels moved to the other side "
            f"({rf['band_voxels_kept_for_topology']} kept where moving them would change a piece's topology), "
            f"{rf.get('fin_voxels_moved', 0)} fin voxels moved"
        )
    mr = design.membrane_report
    progress.message(
        f"  membranes: {int(sum(np.count_nonzero(m) for m in design.membrane_cuts))} edges in {mr['membrane_count']} patch(es), "
        f"{mr['membrane_area_mm2'] / 100:.1f} cm^2; pieces: "
        + ", ".join(
            f"{p['side']}: Betti {tuple(p['betti'])}{' (ball)' if p['ball'] else ' NOT A BALL'}, "
            f"{p['volume'] / 1000:.0f} ml"
            for p in design.pieces
        )
    )
    cut_step = [st for st in design.release_report["steps"] if st["step"] == "tunnels cut at their thinnest section"]
    if cut_step and cut_step[0]["cuts"]:
        c = cut_step[0]["cuts"]
        progress.message(
            f"  release: {cut_step[0]['tunnels_closed']} tunnel(s) the loop test missed, cut at their thinnest "
            f"section: {len(c)} cut(s), {sum(x['area_mm2'] for x in c) / 100:.1f} cm^2, the largest "
            f"{c[0]['area_mm2'] / 100:.1f} cm^2 at ({c[0]['at_mm'][0]:.1f}, {c[0]['at_mm'][1]:.1f}, "
            f"{c[0]['at_mm'][2]:.1f}) mm"
        )
    failed = []
    if design.has("fabrication_json"):
        fab, pj = design.fabrication_json, design.parts_json
        printed = sum(e["volume_cm3"] for n, e in pj.items() if e["material"] == "printed" and not n.endswith("_plate"))
        plates = [n for n in ("metamold_1_plate", "metamold_2_plate") if n in pj]
        with_plates = (
            (
                f" (with the plates instead of the blocks: "
                f"{printed - sum(pj[n.replace('_plate', '')]['volume_cm3'] - pj[n]['volume_cm3'] for n in plates):.0f}"
                " cm^3)"
            )
            if plates
            else ""
        )
        progress.message(
            f"  parts: silicone {pj['silicone_1']['silicone_ml']:.0f} + {pj['silicone_2']['silicone_ml']:.0f} ml "
            f"({pj['silicone_1']['boolean']['path']} / {pj['silicone_2']['boolean']['path']} booleans), resin "
            f"{fab['resin_ml']:.0f} ml; printed parts {printed:.0f} cm^3{with_plates}; "
            f"{len(fab['closure']['bolts'])} bolts of {fab['closure']['bolt_diameter_mm']:g} mm; "
            f"fabrication {design.timings.get('parts', 0.0):.1f} s"
        )
        failed = [c for c in fab["checks"] if not c["ok"]]
        progress.message(f"  checks on the parts: {len(fab['checks']) - len(failed)} of {len(fab['checks'])} passed")
    if failed:
        return 3, (
            [f"check failed: {c['name']}: {c['detail']}" for c in failed]
            + [
                f"error: {len(failed)} check(s) on the parts failed; the design is in {out}/ for a look, "
                "but do not print it as it is"
            ]
        )
    if report_error is not None:
        progress.message(f"wrote {out}/ without its report")
        return 1, [
            f"error: the design is complete in {out}/, but its report failed: {_one_line(report_error)}; "
            f"'vdbmold report {out} --debug' shows why"
        ]
    progress.message(f"wrote {out}/: open {out / 'report.html'} for the pictures and the casting instructions")
    return 0, []


def cmd_report(args) -> int:
    from vdbmold.io.folder import DesignFolder
    from vdbmold.report import page

    DesignFolder(args.design)  # one clear line, before any progress, when it is not a design folder
    progress = Progress(args.quiet, total=1)
    progress("report", "start", None)
    t = time.perf_counter()
    try:
        r = page.write(args.design)
    finally:
        progress("report", "done", time.perf_counter() - t)
    progress.message(
        f"wrote {r['report']} ({r['bytes'] / 1e6:.1f} MB), {r['instructions']} and "
        f"{len(r['figures'])} picture(s) in {args.design}/figures/"
    )
    return 0


def cmd_check(args) -> int:
    from pathlib import Path

    from vdbmold.analysis import release
    from vdbmold.io import vdb

    out = Path(args.design)
    for name in ("sides.vdb", "cuts.vdb"):
        if not (out / name).exists():
            raise InputError(f"{out / name} is missing: give a folder written by 'vdbmold design'")
    side, g = vdb.read_grid(out / "sides.vdb", "sides")
    packed, g2 = vdb.read_grid(out / "cuts.vdb", "cuts")
    shape = tuple(max(a, b) for a, b in zip(side.shape, packed.shape))
    s = np.zeros(shape, np.int8)
    s[tuple(slice(0, n) for n in side.shape)] = np.rint(side).astype(np.int8)
    p = np.zeros(shape, np.uint8)
    p[tuple(slice(0, n) for n in packed.shape)] = np.rint(packed).astype(np.uint8)
    cuts, mem = release.unpack_cuts(p)
    pieces = release.check_pieces(s, cuts)
    ok = True
    for piece in pieces:
        b = piece["betti"]
        ball = b == [1, 0, 0]
        ok &= ball
        print(
            f"piece {piece['side']}: {piece['voxels']} voxels, Betti numbers {tuple(b)} -> "
            + (
                "a topological ball: it releases"
                if ball
                else f"NOT a ball ({b[0]} component(s), {b[1]} tunnel(s), {b[2]} cavit(y/ies)): it may not release"
            )
        )
        if b[1] or b[2]:
            for w in release.locate_tunnels(s == piece["side"], cuts, g.voxel_size, g.origin)[:10]:
                print(
                    f"  a tunnel or cavity closes at ({w['at_mm'][0]:.1f}, {w['at_mm'][1]:.1f}, {w['at_mm'][2]:.1f}) mm: "
                    f"a cut of {w['area_mm2'] / 100:.2f} cm^2 there ({w['edges']} edges) would open it"
                )
    print(f"membrane edges: {int(sum(m.sum() for m in mem))}")
    part_failures = _check_parts(out)
    if part_failures:
        return 3
    return 0 if ok else 1


def _check_parts(out) -> int:
    """The checks on the parts of a design folder, from their STL files (parts/checks.py): one line
    each; returns how many failed (0 when the folder has no parts)."""
    import json

    from vdbmold.parts import checks
    from vdbmold.parts.export import read_stl

    doc = json.loads((out / "design.json").read_text())
    pj = doc.get("parts") or {}
    fab = doc.get("fabrication") or {}
    if not pj:
        print("parts: none in this folder (designed with --no-parts, or before they were built)")
        return 0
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
    results, _ = checks.fabrication_checks(meshes, channels, obj, voxel, paths, bores)
    failed = 0
    for c in results:
        failed += not c["ok"]
        print(f"{'ok    ' if c['ok'] else 'FAILED'} {c['name']}: {c['detail']}")
    print(f"parts: {len(results) - failed} of {len(results)} checks passed")
    return failed


def cmd_compare(args) -> int:
    from vdbmold.io.atomic import atomic_folder, check_target
    from vdbmold.io.design_json import write_json
    from vdbmold.reference import compare
    from vdbmold.report.folder import write_design_files

    check_target(args.out, args.force)
    if args.samples < 1000:
        raise InputError(f"--samples must be at least 1000, not {args.samples}")
    tet_edge = args.tet_edge
    if tet_edge is not None and tet_edge != "paper":
        try:
            tet_edge = float(tet_edge)
        except ValueError:
            tet_edge = float("nan")
        if not tet_edge > 0:
            raise InputError(f"--tet-edge must be a positive length in mm or 'paper', not {args.tet_edge}")
    params, size, units = design_params(args)
    progress = Progress(args.quiet)
    progress.message(f"vdbmold {__version__}: the voxel design and the tetrahedral reference for {args.mesh}")
    design, res, doc = compare.run(
        args.mesh, params, size=size, units=units, tet_edge=tet_edge, samples=args.samples, progress=progress
    )
    with atomic_folder(args.out, args.force) as tmp:
        (tmp / "voxel").mkdir()
        write_design_files(design, tmp / "voxel", memory.peak_memory_mb())
        compare.write_outputs(tmp, design, res, doc)
        write_json(tmp / "compare.json", doc)
    v = doc["voxel"]
    progress.message(
        f"  voxel: {v['matched_s']:.1f} s (escape to smoothing), pieces "
        + ", ".join(str(tuple(p["betti"])) for p in v["pieces"])
        + f", membranes {v['membrane_area_mm2'] / 100:.1f} cm^2 in {v['membrane_patches']} patch(es)"
    )
    if res is None:
        progress.message(f"  tet: FAILED: {doc['tet']['failed']}")
        progress.message(f"wrote {args.out}/ (the voxel design in {args.out}/voxel/)")
        return 1
    t, a = doc["tet"], doc["agreement"]
    progress.message(
        f"  tet: {t['tets']} tets, median edge {t['median_edge_length_mm']:.2f} mm, {t['matched_s']:.1f} s, "
        "pieces "
        + ", ".join(str(tuple(p["betti"])) for p in t["pieces"])
        + f", membranes {t['membrane_area_mm2'] / 100:.1f} cm^2 in {t['membrane_patches']} patch(es)"
    )
    sd, ps = a["sides"], a["parting_surfaces_away_from_seam"]
    progress.message(
        f"  sides agree on {sd['fraction']:.1%} of Omega; parting surfaces away from the seam: Chamfer "
        + (
            f"{ps['chamfer_mm']:.2f} mm, Hausdorff {ps['hausdorff_mm']:.1f} mm"
            if ps["chamfer_mm"] is not None
            else "n/a"
        )
        + f"; the tet reference took {a['tet_over_voxel_time']}x the voxel time"
    )
    progress.message(f"wrote {args.out}/")
    return 0


def cmd_batch(args) -> int:
    from vdbmold.batch import runner as batch

    params, size, units = design_params(args)
    r = batch.run(
        args.inputs,
        args.out,
        params,
        size,
        units,
        workers=args.workers,
        scheduler=args.scheduler,
        force=args.force,
        quiet=args.quiet,
        timeout=args.timeout,
    )
    failed = [row["model"] for row in r["rows"] if row["status"] == "failed"]
    if failed:
        print(
            f"vdbmold: error: {len(failed)} of {len(r['rows'])} model(s) failed ({', '.join(failed)}); "
            f"{r['html']} and {r['csv']} say why",
            file=sys.stderr,
        )
        return 3
    return 0


def _one_line(exc) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


COMMANDS = {
    "info": "cmd_info",
    "check": "cmd_check",
    "compare": "cmd_compare",
    "design": "cmd_design",
    "report": "cmd_report",
    "batch": "cmd_batch",
}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    debug = bool(getattr(args, "debug", False))
    try:
        return globals()[COMMANDS[args.command]](args)
    except VdbmoldError as exc:
        if debug:
            traceback.print_exc()
        print(f"vdbmold: error: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("vdbmold: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        if debug:
            traceback.print_exc()
        print("vdbmold: error: out of memory; use a larger --voxel-size", file=sys.stderr)
        return 5
    except OSError as exc:  # the disk, the file system, permissions: not a bug of vdbmold
        if debug:
            traceback.print_exc()
        print(f"vdbmold: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug: one line, and the traceback a developer needs with --debug
        if debug:
            traceback.print_exc()
            print("vdbmold: internal error (a bug); please report it with the traceback above", file=sys.stderr)
        else:
            print(
                f"vdbmold: internal error (a bug): {type(exc).__name__}: {_one_line(exc)}; "
                "run again with --debug for the traceback, and please report it",
                file=sys.stderr,
            )
        return 70


if __name__ == "__main__":
    sys.exit(main())
