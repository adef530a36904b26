"""Command line: `vdbmold info MESH`, `vdbmold design MESH -o OUT`."""

from __future__ import annotations

import argparse
import sys
import time
import traceback

import numpy as np

from . import __version__, config
from .errors import InputError, VdbmoldError


class Progress:
    """Per-stage progress: a live line on a terminal, plain lines otherwise, nothing if quiet."""

    def __init__(self, quiet: bool, stream=sys.stderr):
        self.quiet = quiet
        self.stream = stream
        self.tty = stream.isatty()
        self.t0 = time.perf_counter()

    def __call__(self, stage, event, seconds):
        if self.quiet:
            return
        if event == "start":
            if self.tty:
                self.stream.write(f"  {stage:<12} ...")
                self.stream.flush()
        else:
            line = f"  {stage:<12} {seconds:7.2f} s"
            if self.tty:
                self.stream.write("\r" + line + "\n")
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
        parser.error(f"{option_string} was retired: large openings are no longer filled by fans; the solid "
                     "closes them with the winding number, and --max-invented F sets how much of its surface "
                     f"may be invented (default {config.DEFAULTS['max_invented']})")


def _add_repair_args(p):
    d = config.DEFAULTS
    p.add_argument("--max-invented", type=float, default=d["max_invented"], metavar="F",
                   help="refuse when more than F of the solid's surface lies where no input triangle is "
                        f"(closed openings, a base never scanned; default {d['max_invented']})")
    p.add_argument("--debris", type=float, default=d["debris"], metavar="F",
                   help=f"drop parts smaller than F of the largest (default {d['debris']})")
    for old in ("--max-hole", "--flat-hole"):
        p.add_argument(old, action=_Retired, help=argparse.SUPPRESS)


def _add_design_args(pd):
    d = config.DEFAULTS
    pd.add_argument("mesh")
    pd.add_argument("-o", "--out", required=True, metavar="OUT", help="output folder (must be new or empty)")
    pd.add_argument("--force", action="store_true", help="replace a non-empty OUT")
    pd.add_argument("--quiet", action="store_true", help="print nothing but errors")
    _add_scale_args(pd)
    grid = pd.add_mutually_exclusive_group()
    grid.add_argument("--voxel-size", type=float, metavar="MM", help="voxel size (overrides --resolution)")
    grid.add_argument("--resolution", type=int, default=d["resolution"], metavar="N",
                      help=f"voxels across the mold's longest side (default {d['resolution']})")
    pd.add_argument("--silicone-thickness", type=float, default=d["silicone_thickness"], metavar="MM",
                    help=f"minimum silicone thickness r (default {d['silicone_thickness']})")
    pd.add_argument("--shell-thickness", type=float, default=d["shell_thickness"], metavar="MM",
                    help=f"rigid shell wall (default {d['shell_thickness']})")
    pd.add_argument("--directions", type=int, default=d["directions"], metavar="K",
                    help=f"candidate parting directions (default {d['directions']})")
    pd.add_argument("--hull-split", choices=config.CHOICES["hull_split"], default=d["hull_split"],
                    help=f"how the outer boundary is split in two (default {d['hull_split']})")
    pd.add_argument("--seam-zone", type=float, default=d["seam_zone"], metavar="F",
                    help=f"no escape targets this close to the seam, fraction of the hull diagonal (default {d['seam_zone']})")
    pd.add_argument("--epsilon", type=float, default=d["epsilon"], metavar="MM2",
                    help=f"escape cost 1/(d^2 + epsilon) (default {d['epsilon']})")
    pd.add_argument("--escape-bias", choices=config.CHOICES["escape_bias"], default=d["escape_bias"],
                    help=f"start paths at 0 or at the offset bias lambda_w (default {d['escape_bias']})")
    pd.add_argument("--escape-solver", choices=config.CHOICES["escape_solver"], default=d["escape_solver"],
                    help=f"weighted fast marching or 26-neighbour Dijkstra (default {d['escape_solver']})")
    pd.add_argument("--no-membranes", action="store_true",
                    help="no additional membranes: the parting cut alone (for comparison)")
    pd.add_argument("--smoothing-iterations", type=int, default=d["smoothing_iterations"], metavar="N",
                    help=f"smoothing iterations of the cut mesh (default {d['smoothing_iterations']})")
    _add_repair_args(pd)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="vdbmold", description="Design two-piece composite molds on voxel grids.")
    ap.add_argument("--version", action="version", version=f"vdbmold {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)

    pc = sub.add_parser("check", help="release check of a design folder: is each silicone piece a ball?")
    pc.add_argument("design", metavar="OUT", help="a folder written by vdbmold design")

    pi = sub.add_parser("info", help="print mesh diagnostics, the repairs and what design would do")
    pi.add_argument("mesh")
    _add_scale_args(pi)
    _add_repair_args(pi)
    ig = pi.add_mutually_exclusive_group()
    ig.add_argument("--voxel-size", type=float, metavar="MM", help="voxel size of the solid (as design)")
    ig.add_argument("--resolution", type=int, default=config.DEFAULTS["resolution"], metavar="N",
                    help=f"voxels across the mold's longest side (as design; default {config.DEFAULTS['resolution']})")

    pd = sub.add_parser("design", help="design a mold into a folder")
    _add_design_args(pd)

    pm = sub.add_parser("compare", help="the voxel design beside the tetrahedral reference (the paper's method)")
    _add_design_args(pm)
    pm.add_argument("--tet-edge", metavar="MM",
                    help="target tet edge length in mm, or 'paper' for 0.0065 of the bounding-box diagonal "
                         "(default: the voxel size)")
    pm.add_argument("--samples", type=int, default=100000, metavar="N",
                    help="sample points for the side agreement and surface distances (default 100000)")
    return ap


def cmd_info(args) -> int:
    """Diagnosis, repairs, and what design would do: never refuses a readable mesh."""
    from . import load, pipeline, solid
    from . import params as params_mod
    from .errors import StageError
    from .state import Design

    m = load.load(args.mesh, size=args.size, units=args.units, params={"debris": args.debris}, strict=False)
    r = m.report
    lo, hi = r.bounds
    unit = "mm" if (args.size or args.units) else "units (read as mm)"
    print(f"{args.mesh}")
    print(f"  triangles        {r.triangles}")
    print(f"  vertices         {r.vertices}")
    print(f"  closed           {'yes' if r.closed else 'no'} ({r.boundary_loops} boundary loops"
          f"{f', largest {r.largest_hole:.1f} mm across' if r.boundary_loops else ''})")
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
    p = params_mod.validate({"voxel_size": args.voxel_size, "resolution": args.resolution,
                             "debris": args.debris, "max_invented": args.max_invented})
    design = Design(p)
    design.add(mesh=m)
    try:
        pipeline.stage_grid(design)
        g = design.grid
        s = solid.make_solid(m.vertices, m.faces, g, m.clean, m.closed, p["debris"])
    except (InputError, StageError) as exc:
        print(f"  design           would stop at the solid: {exc}")
        return 0
    sr = s.report
    print(f"  solid            {sr['volume_mm3'] / 1000:.1f} cm^3 at {g.voxel_size:.3g} mm voxels, sign from "
          + ("winding numbers of the closed surface" if m.closed else "the generalized winding number of all parts"))
    print(f"  invented         {sr['invented_share']:.1%} of the solid's surface ({sr['invented_area_mm2'] / 100:.1f} cm^2) "
          f"lies farther than {sr['invented_tolerance_mm']:.2g} mm from every input triangle")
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
    }


def cmd_design(args) -> int:
    from . import output, pipeline

    output.check_target(args.out, args.force)  # refuse early, before any work
    progress = Progress(args.quiet)
    params = _design_params(args)
    progress.message(f"vdbmold {__version__}: designing a mold for {args.mesh}")
    design = pipeline.run(args.mesh, params, size=args.size, units=args.units, progress=progress)
    for w in design.notes:
        progress.message(f"  note: {w}")
    for rep in design.mesh.repairs:
        progress.message(f"  repair: {rep['what']}: {rep['count']} ({rep['detail']})")
    with design.timed("write"):
        out = output.write_design(design, args.out, args.force, pipeline.peak_memory_mb())
    g = design.grid
    sr = design.solid_report
    progress.message(f"  grid {g.shape[0]}x{g.shape[1]}x{g.shape[2]} at {g.voxel_size:.3g} mm; "
                     f"solid {sr['volume_mm3'] / 1000:.1f} cm^3, {sr['invented_share']:.1%} of its surface invented; "
                     f"peak memory {pipeline.peak_memory_mb():.0f} MB")
    pdir = design.parting
    progress.message(f"  parting directions {_fmt(pdir.d1)} and {_fmt(pdir.d2)}: "
                     f"{pdir.hidden_fraction:.1%} of the surface hidden from both "
                     f"(best single direction: {pdir.best_single_hidden_fraction:.1%})")
    er = design.escape_report
    progress.message(f"  silicone {design.hull_report['omega_voxels']} voxels, sides "
                     f"{er['side_voxels'][0]} / {er['side_voxels'][1]}; parting cut {er['parting_cut_edges']} edges "
                     f"({er['parting_cut_area_mm2'] / 100:.0f} cm^2)")
    mr = design.membrane_report
    progress.message(f"  membranes: {int(sum(m.sum() for m in design.membrane_cuts))} edges in {mr['membrane_count']} patch(es), "
                     f"{mr['membrane_area_mm2'] / 100:.1f} cm^2; pieces: "
                     + ", ".join(f"{p['side']}: Betti {tuple(p['betti'])}{' (ball)' if p['ball'] else ' NOT A BALL'}"
                                 for p in design.pieces))
    cut_step = [st for st in design.release_report["steps"] if st["step"] == "tunnels cut at their thinnest section"]
    if cut_step and cut_step[0]["cuts"]:
        c = cut_step[0]["cuts"]
        progress.message(f"  release: {cut_step[0]['tunnels_closed']} tunnel(s) the loop test missed, cut at their thinnest "
                         f"section: {len(c)} cut(s), {sum(x['area_mm2'] for x in c) / 100:.1f} cm^2, the largest "
                         f"{c[0]['area_mm2'] / 100:.1f} cm^2 at ({c[0]['at_mm'][0]:.1f}, {c[0]['at_mm'][1]:.1f}, "
                         f"{c[0]['at_mm'][2]:.1f}) mm")
    progress.message(f"wrote {out}/")
    return 0


def cmd_check(args) -> int:
    from pathlib import Path

    from . import release, vdb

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
        print(f"piece {piece['side']}: {piece['voxels']} voxels, Betti numbers {tuple(b)} -> "
              + ("a topological ball: it releases" if ball else
                 f"NOT a ball ({b[0]} component(s), {b[1]} tunnel(s), {b[2]} cavit(y/ies)): it may not release"))
        if b[1] or b[2]:
            for w in release.locate_tunnels(s == piece["side"], cuts, g.voxel_size, g.origin)[:10]:
                print(f"  a tunnel or cavity closes at ({w['at_mm'][0]:.1f}, {w['at_mm'][1]:.1f}, {w['at_mm'][2]:.1f}) mm: "
                      f"a cut of {w['area_mm2'] / 100:.2f} cm^2 there ({w['edges']} edges) would open it")
    print(f"membrane edges: {int(sum(m.sum() for m in mem))}")
    return 0 if ok else 1


def cmd_compare(args) -> int:
    from . import compare, output, pipeline

    output.check_target(args.out, args.force)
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
    progress = Progress(args.quiet)
    progress.message(f"vdbmold {__version__}: the voxel design and the tetrahedral reference for {args.mesh}")
    design, res, doc = compare.run(args.mesh, _design_params(args), size=args.size, units=args.units,
                                   tet_edge=tet_edge, samples=args.samples, progress=progress)
    with output.atomic_folder(args.out, args.force) as tmp:
        (tmp / "voxel").mkdir()
        output.write_design_files(design, tmp / "voxel", pipeline.peak_memory_mb())
        compare.write_outputs(tmp, design, res, doc)
        output.write_json(tmp / "compare.json", doc)
    v = doc["voxel"]
    progress.message(f"  voxel: {v['matched_s']:.1f} s (escape to smoothing), pieces "
                     + ", ".join(str(tuple(p["betti"])) for p in v["pieces"])
                     + f", membranes {v['membrane_area_mm2'] / 100:.1f} cm^2 in {v['membrane_patches']} patch(es)")
    if res is None:
        progress.message(f"  tet: FAILED: {doc['tet']['failed']}")
        progress.message(f"wrote {args.out}/ (the voxel design in {args.out}/voxel/)")
        return 1
    t, a = doc["tet"], doc["agreement"]
    progress.message(f"  tet: {t['tets']} tets, median edge {t['median_edge_length_mm']:.2f} mm, {t['matched_s']:.1f} s, "
                     "pieces " + ", ".join(str(tuple(p["betti"])) for p in t["pieces"])
                     + f", membranes {t['membrane_area_mm2'] / 100:.1f} cm^2 in {t['membrane_patches']} patch(es)")
    sd, ps = a["sides"], a["parting_surfaces_away_from_seam"]
    progress.message(f"  sides agree on {sd['fraction']:.1%} of Omega; parting surfaces away from the seam: Chamfer "
                     + (f"{ps['chamfer_mm']:.2f} mm, Hausdorff {ps['hausdorff_mm']:.1f} mm" if ps["chamfer_mm"] is not None
                        else "n/a")
                     + f"; the tet reference took {a['tet_over_voxel_time']}x the voxel time")
    progress.message(f"wrote {args.out}/")
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "info":
            return cmd_info(args)
        if args.command == "check":
            return cmd_check(args)
        if args.command == "compare":
            return cmd_compare(args)
        return cmd_design(args)
    except VdbmoldError as exc:
        print(f"vdbmold: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("vdbmold: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print("vdbmold: error: out of memory; use a larger --voxel-size", file=sys.stderr)
        return 5
    except Exception:  # a bug: say so, with the traceback a developer needs
        traceback.print_exc()
        print("vdbmold: internal error (a bug); please report it with the traceback above", file=sys.stderr)
        return 70


if __name__ == "__main__":
    sys.exit(main())
