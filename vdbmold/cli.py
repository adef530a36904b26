"""Command line: `vdbmold design MESH -o OUT`, `report`, `info`, `check`, `slice`, `compare`, `batch`.

Each command parses its options, calls one function of the library (api.py) and prints what it
returns. Errors are one line on stderr (the traceback too with --debug) and an exit code: 2 bad
input, 3 a stage found no solution, 4 a broken environment, 1 another failure, 70 a bug.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import time
import traceback

from rich.console import Console
from rich.progress import BarColumn, ProgressColumn, TaskProgressColumn, TextColumn
from rich.progress import Progress as RichProgress
from rich.text import Text

from vdbmold import __version__, api, params
from vdbmold.analysis import gaps
from vdbmold.errors import VdbmoldError, one_line
from vdbmold.io import atomic, configfile
from vdbmold.pipeline import DESIGN_STEPS
from vdbmold.report import summary


class _StageTime(ProgressColumn):
    """The running stage's time so far."""

    def render(self, task) -> Text:
        t0 = task.fields.get("t0")
        return Text(f"{time.perf_counter() - t0:6.1f} s" if t0 is not None else "")


class Progress:
    """Per-stage progress: on a terminal a live bar of the steps done, their share, the running
    step and its time so far (rich), above it a line per finished step; on another stream only
    those lines; nothing if quiet. It is the `progress(step, event, seconds)` callback of
    pipeline.run (event "start", seconds None, or "done") and a context manager that takes the
    live bar down however the command ends."""

    def __init__(self, quiet: bool, stream=None, total: int | None = None) -> None:
        self.quiet = quiet
        self.stream = sys.stderr if stream is None else stream
        self.total = total
        self._bar = None
        self._task = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _live(self) -> RichProgress:
        if self._bar is None:
            console = Console(file=self.stream, force_terminal=True, highlight=False)
            self._bar = RichProgress(
                TextColumn("  "),
                BarColumn(bar_width=20),
                TaskProgressColumn(),
                TextColumn("{task.description:<12}"),
                _StageTime(),
                console=console,
                transient=True,
                refresh_per_second=4,
            )
            self._task = self._bar.add_task("", total=self.total)
            self._bar.start()
        return self._bar

    def __call__(self, stage: str, event: str, seconds: float | None) -> None:
        if self.quiet:
            return
        tty = self.stream.isatty()
        if event == "start":
            if tty:
                self._live().update(self._task, description=stage, t0=time.perf_counter())
            return
        line = f"  {stage:<12} {seconds:7.2f} s"
        if tty:
            bar = self._live()
            bar.console.print(line, markup=False)
            bar.update(self._task, advance=1, t0=None)
        else:
            self.stream.write(line + "\n")
            self.stream.flush()

    def message(self, text: str) -> None:
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.console.print(text, markup=False)
        else:
            self.stream.write(text + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


class _Retired(argparse.Action):
    """An option that was retired: one line saying what replaced it."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        parser.error(
            f"{option_string} was retired: large openings are no longer filled by fans; the solid "
            "closes them with the winding number, and --max-invented F sets how much of its surface "
            f"may be invented (default {params.table()['max_invented'].default})"
        )


def _add_design_args(p: argparse.ArgumentParser, command: str = "design", target: bool = True) -> None:
    """The options of design (and compare, batch; `command` "info" for info's): with `target`,
    the MESH, -o OUT and --force of one design too (batch has its own), then one option per
    parameter of the table (params.add_options)."""
    if target:
        p.add_argument("mesh", help="the object: OBJ, STL, PLY, OFF, GLB or GLTF")
        p.add_argument("-o", "--out", required=True, metavar="OUT", help="output folder (must be new or empty)")
        p.add_argument("--force", action="store_true", help="replace a non-empty OUT")
    if command == "design":
        p.add_argument(
            "--config",
            metavar="FILE",
            help="read parameters from FILE: a TOML file of parameter names (as the options below, "
            "dashes or underscores) or a design.json, whose parameters reproduce that design; "
            "options given here override the file",
        )
        p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    params.add_options(p, command)
    for old in ("--max-hole", "--flat-hole"):
        p.add_argument(old, action=_Retired, help=argparse.SUPPRESS)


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
    "selftest": (
        "check the installation: a few small designs through every stage",
        "Design a few small models that vdbmold makes itself (the default knot on a coarse grid, a "
        "scan of a vase missing its base, --refine 2) through every stage into a temporary folder, "
        "each checked as 'design' checks it. It compiles every kernel the default design and the "
        "common options use into numba's cache, so that the first real design runs as fast as the "
        "second (tools/setup.sh runs it). Exit status 1 when one of them fails.",
        "example:\n  vdbmold selftest",
    ),
    "slice": (
        "slice the printed parts of a design folder: print time and filament",
        "Slice every printed part of a design folder (its 3MF files) with PrusaSlicer's command line "
        "(--slicer PATH, else the folder's --slicer, else prusa-slicer on the PATH; "
        "tools/install_prusaslicer.sh installs it) at the infill and perimeters the instructions recommend, "
        "the folder's --nozzle and --bed, 0.2 mm layers and PLA; put the print time and the filament (g, m, "
        "cm^3) per part and in total into design.json (`printing`), the report and INSTRUCTIONS.md. Without a "
        "working slicer each part gets an estimate, marked as such, and the reason.",
        "example:\n  vdbmold slice trefoil_mold",
    ),
    "compare": (
        "the voxel design beside the tetrahedral reference (the paper's method)",
        "Design the mold on voxels and, beside it, with the paper's method on a tetrahedral mesh (TetGen) "
        "of the same silicone volume; write both and compare.json (side agreement, parting-surface "
        "distances in mm, membrane areas, Betti numbers, seconds and MB per stage).",
        "example:\n  vdbmold compare data/trefoil_tube.stl -o cmp --resolution 80",
    ),
}


def _common() -> argparse.ArgumentParser:
    """Options every subcommand takes (also accepted before the subcommand)."""
    c = argparse.ArgumentParser(add_help=False)
    c.add_argument(
        "--debug", action="store_true", default=argparse.SUPPRESS, help="on an error, print the traceback too"
    )
    return c


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command; `parser.subcommands` maps each name to its subparser."""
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

    def add(name: str) -> argparse.ArgumentParser:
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

    _add_design_args(add("design"))
    pr = add("report")
    pr.add_argument("design", metavar="OUT", help="a folder written by vdbmold design")
    pr.add_argument("--quiet", action="store_true", help="print nothing but errors")
    add("check").add_argument("design", metavar="OUT", help="a folder written by vdbmold design")
    pi = add("info")
    pi.add_argument("mesh", help="the mesh file: OBJ, STL, PLY, OFF, GLB or GLTF")
    _add_design_args(pi, "info", target=False)
    ps = add("slice")
    ps.add_argument("design", metavar="OUT", help="a folder written by vdbmold design")
    ps.add_argument("--slicer", metavar="PATH", help="the slicer's program (default: the folder's, else prusa-slicer)")
    ps.add_argument("--quiet", action="store_true", help="print nothing but errors")
    _add_batch_args(add("batch"))
    add("selftest").add_argument("--quiet", action="store_true", help="print nothing but errors")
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


def _add_batch_args(pb: argparse.ArgumentParser) -> None:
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


def design_params(args: argparse.Namespace) -> dict:
    """The parameters of design, compare and batch, validated: the defaults, then the --config
    file's values, then the options the command line gives (which override the file)."""
    from_file = configfile.read(args.config) if getattr(args, "config", None) else None
    return params.validate(params.resolve(params.given(args), from_file))


# --- the commands ------------------------------------------------------------------------------


def cmd_info(args: argparse.Namespace) -> int:
    """Diagnosis, repairs, and what design would do: never refuses a readable mesh."""
    i = api.info(args.mesh, params.validate(params.given(args)))
    m, r = i.mesh, i.mesh.report
    lo, hi = r.bounds
    unit = "mm" if (i.params["size"] or i.params["units"]) else "units (read as mm)"
    hole = f", largest {r.largest_hole:.1f} mm across" if r.boundary_loops else ""
    print(f"{args.mesh}")
    print(f"  triangles        {r.triangles}")
    print(f"  vertices         {r.vertices}")
    print(f"  closed           {'yes' if r.closed else 'no'} ({r.boundary_loops} boundary loops{hole})")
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
    if i.gaps is not None:
        for line in gaps.info_lines(i.gaps):
            print(line)
    if i.memory is not None:
        g, est = i.grid, i.memory
        limit = f"{est['limit_mb'] / 1024:.1f} GB ({est['limit']})" if est["limit_mb"] else est["limit"]
        print(
            f"  memory           about {est['peak_mb'] / 1024:.2f} GB at its peak ({est['peak_stage']} stage) on a "
            f"{g.shape[0]}x{g.shape[1]}x{g.shape[2]} grid at {g.voxel_size:.3g} mm "
            f"({est['voxels'] / 1e6:.1f} M voxels); limit {limit}"
        )
    if i.solid is not None:
        sr = i.solid
        sign = "winding numbers of the closed surface" if m.closed else "the generalized winding number of all parts"
        print(
            f"  solid            {sr['volume_mm3'] / 1000:.1f} cm^3 at {i.grid.voxel_size:.3g} mm voxels, sign from {sign}"
        )
        print(
            f"  invented         {sr['invented_share']:.1%} of the solid's surface ({sr['invented_area_mm2'] / 100:.1f} "
            f"cm^2) lies farther than {sr['invented_tolerance_mm']:.2g} mm from every input triangle"
        )
    if i.verdict == "go ahead":
        print("  design           would go ahead" + (f", with a note: {i.reason}" if i.reason else ""))
    else:
        print(f"  design           would {i.verdict}: {i.reason}")
    return 0


def cmd_design(args: argparse.Namespace) -> int:
    atomic.check_target(args.out, args.force)  # refuse early, before any work
    p = design_params(args)
    with Progress(args.quiet, total=len(DESIGN_STEPS) + bool(p["slice"])) as progress:
        progress.message(
            f"vdbmold {__version__}: designing a mold for {args.mesh}"
            + (f" (parameters from {args.config}, overridden by the options given)" if args.config else "")
        )
        r = api.design(args.mesh, args.out, p, force=args.force, progress=progress, log=progress.message)
        for line in summary.design_lines(r.design) + summary.folder_printing_lines(r.folder):
            progress.message(line)
        if r.report_error is not None and r.code == 1:
            progress.message(f"wrote {r.folder}/ without its report")
        elif r.code == 0:
            progress.message(
                f"wrote {r.folder}/: open {r.folder / 'report.html'} for the pictures and the casting instructions"
            )
    if r.report_error is not None and getattr(args, "debug", False):
        traceback.print_exception(r.report_error)
    for line in r.errors:
        print(f"vdbmold: {line}", file=sys.stderr)
    return r.code


def cmd_report(args: argparse.Namespace) -> int:
    with Progress(args.quiet, total=1) as progress:
        r = api.report(args.design, progress=progress)
        progress.message(
            f"wrote {r['report']} ({r['bytes'] / 1e6:.1f} MB), {r['instructions']} and "
            f"{len(r['figures'])} picture(s) in {args.design}/figures/"
        )
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    r = api.check(args.design)
    for piece in r.pieces:
        b = piece["betti"]
        verdict = (
            "a topological ball: it releases"
            if piece["ball"]
            else f"NOT a ball ({b[0]} component(s), {b[1]} tunnel(s), {b[2]} cavit(y/ies)): it may not release"
        )
        print(f"piece {piece['side']}: {piece['voxels']} voxels, Betti numbers {tuple(b)} -> {verdict}")
        for w in piece["tunnels"]:
            print(
                f"  a tunnel or cavity closes at {summary.mm(w['at_mm'])} mm: a cut of {w['area_mm2'] / 100:.2f} cm^2 there "
                f"({w['edges']} edges) would open it"
            )
    print(f"membrane edges: {r.membrane_edges}")
    if r.part_checks is None:
        print("parts: none in this folder (designed with --no-parts, or before they were built)")
    else:
        for c in r.part_checks:
            print(f"{'ok    ' if c['ok'] else 'FAILED'} {c['name']}: {c['detail']}")
        print(f"parts: {len(r.part_checks) - r.failed_parts} of {len(r.part_checks)} checks passed")
    return r.code


def cmd_slice(args: argparse.Namespace) -> int:
    with Progress(args.quiet) as progress:
        r = api.slice_parts(args.design, args.slicer, log=lambda f, got: progress.message(f"  sliced {f}"))
        for line in summary.printing_lines(r):
            progress.message(line)
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    atomic.check_target(args.out, args.force)
    p = design_params(args)
    with Progress(args.quiet) as progress:
        progress.message(f"vdbmold {__version__}: the voxel design and the tetrahedral reference for {args.mesh}")
        r = api.compare(
            args.mesh, args.out, p, tet_edge=args.tet_edge, samples=args.samples, force=args.force, progress=progress
        )
        for line in summary.compare_lines(r.doc, args.out):
            progress.message(line)
    return r.code


def cmd_selftest(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()

    def say(step: api.SelftestStep) -> None:
        if not args.quiet or not step.ok:
            verdict = "ok" if step.ok else f"FAILED: {step.detail}"
            print(f"  {step.what:<45} {step.seconds:6.1f} s  {verdict}", file=sys.stderr)

    steps = api.selftest(progress=say)
    failed = [st for st in steps if not st.ok]
    if failed:
        print(f"vdbmold: error: {len(failed)} of {len(steps)} selftest designs failed", file=sys.stderr)
        return 1
    if not args.quiet:
        print(f"vdbmold {__version__}: selftest passed ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0


def cmd_batch(args: argparse.Namespace) -> int:
    r = api.batch(
        args.inputs,
        args.out,
        design_params(args),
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


COMMANDS = {
    "info": "cmd_info",
    "check": "cmd_check",
    "compare": "cmd_compare",
    "design": "cmd_design",
    "report": "cmd_report",
    "slice": "cmd_slice",
    "batch": "cmd_batch",
    "selftest": "cmd_selftest",
}


def main(argv: list[str] | None = None) -> int:
    """`vdbmold ARGS`: the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    debug = bool(getattr(args, "debug", False))
    try:
        return globals()[COMMANDS[args.command]](args)
    except VdbmoldError as exc:
        if debug:
            traceback.print_exc()
        print(f"vdbmold: error: {one_line(exc)}", file=sys.stderr)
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
        print(f"vdbmold: error: {one_line(exc)}", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug: one line, and the traceback a developer needs with --debug
        if debug:
            traceback.print_exc()
            print("vdbmold: internal error (a bug); please report it with the traceback above", file=sys.stderr)
        else:
            print(
                f"vdbmold: internal error (a bug): {type(exc).__name__}: {one_line(exc)}; "
                "run again with --debug for the traceback, and please report it",
                file=sys.stderr,
            )
        return 70


if __name__ == "__main__":
    sys.exit(main())
