"""The stages of `vdbmold design`, in order, the runner that times them, and the design folder.

A stage is a function `stage(design) -> None` that reads earlier results from the design and
adds its own with `design.add(...)`. STAGES lists them in pipeline order (docs/method.md);
`run` runs them, `design_to_folder` runs them and writes the design folder and its report
(`vdbmold design`, and each model of `vdbmold batch`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vdbmold import config, memory
from vdbmold import params as params_mod
from vdbmold.analysis import (
    contacts,
    cut_mesh,
    escape,
    gaps,
    hull,
    loop_test,
    parting,
    pouring,
    refine,
    release,
    smoothing,
    solid,
)
from vdbmold.errors import InputError, StageError, one_line
from vdbmold.grid import grid_extent, grid_for_bounds
from vdbmold.io import atomic
from vdbmold.io import load as load_mod
from vdbmold.parts import build, describe, slicing, verify
from vdbmold.report import page
from vdbmold.report.design_folder import write_design_files
from vdbmold.state import Design

#: progress(step, event, seconds): event "start" (seconds None) or "done"
Progress = Callable[[str, str, float | None], None]


def stage_load(design: Design) -> None:
    """Read, scale, diagnose and repair the input mesh; measure the gaps between its bodies (refused
    below --min-silicone, or bridged with --gaps fuse: analysis/gaps.py)."""
    p = design.params
    mesh = load_mod.load(design.input_path, size=design.size, units=design.units, params=p)
    if p["shrinkage"] > 0:  # the cast shrinks as it cures: the cavity (and all on it) that much larger
        f = params_mod.cavity_scale(p)
        mesh.vertices = mesh.vertices * f
        mesh.scale *= f
        mesh.warnings.append(
            f"--shrinkage {p['shrinkage']:g} %: the object is scaled by {f:.5f} (about the origin) so that the "
            "cured cast has the size asked for; the cavity and every part are that much larger"
        )
    mesh, gap_record = gaps.examine(mesh, p, planned_voxel_size(mesh.vertices, p))
    design.add(mesh=mesh, gaps=gap_record)
    design.notes.extend(mesh.warnings)
    design.notes.extend(gaps.notes(gap_record))


def _mold_box(vertices: np.ndarray, p: dict) -> tuple[np.ndarray, float]:
    """(bounds (2, 3) of the object, the grid's margin round it, mm)."""
    return np.array([vertices.min(axis=0), vertices.max(axis=0)]), p["silicone_thickness"] + p["shell_thickness"]


def planned_voxel_size(vertices: np.ndarray, p: dict) -> float:
    """The voxel size the grid takes from --voxel-size or --resolution (grid.grid_for_bounds)."""
    if p["voxel_size"] is not None:
        return float(p["voxel_size"])
    lo, hi = grid_extent(*_mold_box(vertices, p))
    return float((hi - lo).max()) / (int(p["resolution"]) - 4)


def stage_grid(design: Design) -> None:
    """The voxel grid over the mold's bounding box, and the estimate of the memory the design will
    take on it (memory.py): a run that would exceed --max-memory stops here, before any grid-sized
    array is allocated, with the voxel size that would fit."""
    p = design.params
    bounds, margin = _mold_box(design.mesh.vertices, p)
    lo, hi = grid_extent(bounds, margin)
    triangles = int(len(design.mesh.faces))
    run = design.stages if design.has("stages") else STAGE_NAMES
    voxel = p["voxel_size"]
    if design.has("gaps"):
        planned = planned_voxel_size(design.mesh.vertices, p)
        finer = gaps.grid_voxel(design.gaps, p, planned, hi - lo, triangles, run)
        if finer is not None:
            voxel = finer["voxel_size_mm"]
            design.notes.append(finer["note"])
            design.add(gap_voxel=finer)
    grid = grid_for_bounds(bounds, margin, voxel_size=voxel, resolution=p["resolution"])
    est = memory.estimate(grid.shape, grid.voxel_size, triangles, p, run)
    limit, source = memory.limit_mb(p["max_memory"])
    est.update(limit_mb=round(limit, 1) if np.isfinite(limit) else None, limit=source)
    design.add(grid=grid, memory_estimate=est)
    memory.check(est, hi - lo, grid.voxel_size, triangles, p, run)


def stage_solid(design: Design) -> None:
    """phi_M through the whole grid, its zero level (the surface the analysis sees), and what
    of that surface was invented (closing openings no input triangle covers)."""
    m = design.mesh
    s = solid.make_solid(m.vertices, m.faces, design.grid, m.clean, m.closed, design.params["debris"])
    r = s.report
    if r["volume_mm3"] <= 0:
        raise StageError("the solid has no volume at this voxel size; use a smaller --voxel-size")
    check_invented(r, design.params["max_invented"], design.notes)
    design.add(object_sdf=s.sdf, solid_report=r, object_surface=s.surface, invented_faces=s.invented)


def check_invented(report: dict, max_invented: float, notes: list) -> None:
    """Refuse (InputError) a solid more of whose surface was invented than `max_invented`; note a
    warning above config.INVENTED_WARN."""
    share = report["invented_share"]
    area = report["invented_area_mm2"]
    if share > max_invented:
        raise InputError(
            f"the surface is open: closing it would invent {share:.0%} of the solid's surface "
            f"({area / 100:.0f} cm^2 where no input triangle lies, more than the {max_invented:.0%} allowed), "
            f"as in a scan of one side only; vdbmold cannot guess the missing side. Scan the object all "
            f"round, or close the opening in a mesh editor (or allow it with --max-invented "
            f"{min(1.0, share + 0.05):.2f})"
        )
    if share > config.INVENTED_WARN:
        notes.append(
            f"{share:.0%} of the solid's surface ({area / 100:.0f} cm^2) was invented where no "
            "input triangle lies (openings closed by the winding number); see invented.png"
        )


def stage_parting(design: Design) -> None:
    """The pair of draw directions (stage 2), on the solid's surface: stacked scans and inner
    triangles of the input are not part of it."""
    sv, sf = design.object_surface
    pd = parting.parting_directions(sv, sf, k=design.params["directions"], samples=design.params["samples"])
    design.add(parting=pd)


def stage_hull(design: Design) -> None:
    """phi_H, Omega, the hull boundary voxels and their split into two sides (stage 3)."""
    p = design.params
    g = design.grid
    r = p["silicone_thickness"]
    phi_h = hull.hull_field(design.mesh.vertices, g, r)
    omega = hull.silicone_domain(design.object_sdf, phi_h, g, r, config.MIN_SILICONE_VOXELS)
    boundary = hull.hull_boundary(omega, phi_h, design.object_sdf, g)
    pd = design.parting
    R = float(boundary.object_distance.max())
    context = {
        "samples": pd.samples,
        "visible": [pd.visible[pd.pair[0]], pd.visible[pd.pair[1]]],
        "h": g.voxel_size,
        "R": R,
        "grid": g,
        "phi_h": phi_h,
        "ray_length": float(np.linalg.norm(np.ptp(boundary.point, axis=0))),
    }
    side_b = hull.split_hull(boundary, [pd.d1, pd.d2], g, p["hull_split"], context)
    diag = float(np.linalg.norm(np.ptp(boundary.point, axis=0)))
    zone = p["seam_zone"] * diag
    seam_d = hull.seam_distance(boundary, side_b, g, upper=zone)
    target = seam_d >= zone
    if p["escape_bias"] == "offset":
        bias = hull.offset_bias(boundary.object_distance, R, p["epsilon"])
    else:
        bias = np.zeros(len(boundary.ijk))
    design.add(
        hull_sdf=phi_h,
        omega=omega,
        hull_boundary=boundary,
        hull_side=side_b,
        seam_distance=seam_d,
        escape_targets=target,
        escape_bias=bias,
        hull_report={
            "offset_radius_R": R,
            "hull_bbox_diagonal": diag,
            "seam_zone_mm": zone,
            "boundary_voxels": int(len(boundary.ijk)),
            "side_voxels": [int((side_b == 1).sum()), int((side_b == 2).sum())],
            "escape_targets": [int((target & (side_b == 1)).sum()), int((target & (side_b == 2)).sum())],
            "omega_voxels": int(omega.sum()),
        },
    )
    for s in (1, 2):
        if not np.any(target & (side_b == s)):
            raise StageError(
                f"the seam zone ({p['seam_zone']} of the hull diagonal, {zone:.0f} mm) "
                f"leaves side {s} without escape targets; use a smaller --seam-zone"
            )


def stage_escape(design: Design) -> None:
    """Escape distances, exits, sides, parents, and the parting cut (stages 4-5). With --refine N
    the escape distances are solved on a grid N times coarser and again on this one in a band
    round the parting surface (refine.py); the fine escape then has no exits or parents."""
    p = design.params
    b = design.hull_boundary
    t = design.escape_targets
    extra = {}
    if p["refine"] > 1:
        # the coarse grid's escape distances, loop test and release repairs, then the band
        coarse = refine.coarse_escape(design, p["refine"])
        refine.coarse_release(design, coarse)
        esc, coarse.fine_membrane, rep = refine.refine_escape(design, coarse)
        rep.update(coarse.report, timings={**coarse.report["timings"], **rep["timings"]})
        design.add(refine_coarse=coarse)
        extra["refine"] = rep
    else:
        src_ijk = b.ijk[t]
        esc = escape.escape_distances(
            design.omega,
            design.object_sdf,
            src_ijk,
            design.hull_side[t],
            design.escape_bias[t],
            design.grid,
            p["epsilon"],
            p["escape_solver"],
        )
    pcuts = escape.parting_cut(esc.side)
    n_cut = int(sum(c.sum() for c in pcuts))
    design.add(
        escape=esc,
        exit_points=b.point[t],
        parting_cuts=pcuts,
        escape_report={
            "solver": p["escape_solver"],
            "bias": p["escape_bias"],
            "escape_targets": esc.sources,
            "unreached_voxels": esc.unreached,
            "parting_cut_edges": n_cut,
            "parting_cut_area_mm2": n_cut * design.grid.voxel_size**2,
            "side_voxels": [int((esc.side == 1).sum()), int((esc.side == 2).sum())],
            **extra,
        },
    )


def stage_cuts(design: Design) -> None:
    """Additional membranes where the silicone would wrap the object (stage 6)."""
    pc = design.parting_cuts
    if design.params["refine"] > 1:
        # the loop test and its repairs on the coarse grid, the membranes carried to this one
        extra, report = refine.coarse_cuts(design, design.refine_coarse)
        design.free("refine_coarse", why="after the membranes were carried to the fine grid")
    elif design.params["membranes"]:
        e = design.escape
        extra, report = loop_test.additional_membranes(
            e.side, e.exit, e.parent, design.exit_points, design.object_sdf, design.hull_sdf, pc, design.grid
        )
    else:
        extra = tuple(np.zeros_like(c) for c in pc)
        report = {"candidates": 0, "membrane_edges": 0, "skipped": "--no-membranes"}
    design.add(loop_test_cuts=extra, cuts_report=report)


def stage_release(design: Design) -> None:
    """The release check, and the repair of what the loop criterion missed."""
    e = design.escape
    near = design.object_sdf < 1.5 * design.grid.voxel_size
    g = design.grid
    side, parting, membrane, pieces, report = release.make_release(
        e.side,
        design.loop_test_cuts,
        near,
        cut_tunnels=design.params["membranes"],
        voxel_size=g.voxel_size,
        origin=g.origin,
        first_step="coarse membranes carried to this grid" if design.params["refine"] > 1 else "loop test",
    )
    h3 = design.grid.voxel_size**3
    for p in pieces:
        p["volume"] = p["voxels"] * h3
        p["ball"] = p["betti"] == [1, 0, 0]
    all_cuts = tuple(p | m for p, m in zip(parting, membrane))
    tags = tuple(
        np.where(p, cut_mesh.TAG_PARTING, np.where(m, cut_mesh.TAG_MEMBRANE, 0)).astype(np.int8)
        for p, m in zip(parting, membrane)
    )
    design.add(sides=side, cuts=all_cuts, cut_tags=tags, membrane_cuts=membrane, pieces=pieces, release_report=report)
    for p in pieces:
        if not p["ball"]:
            b0, b1, b2 = p["betti"]
            where = ""
            if b1 or b2:
                p["tunnels_at"] = release.locate_tunnels(side == p["side"], all_cuts, g.voxel_size, g.origin)[:10]
                w = p["tunnels_at"][0]
                where = (
                    f"; the largest closes at ({w['at_mm'][0]:.1f}, {w['at_mm'][1]:.1f}, {w['at_mm'][2]:.1f}) mm, "
                    f"where a cut of {w['area_mm2'] / 100:.2f} cm^2 would open it"
                )
            design.notes.append(
                f"silicone piece {p['side']} is not a topological ball: {b0} component(s), "
                f"{b1} tunnel(s), {b2} cavit(y/ies){where}; it may not release"
                + ("" if design.params["membranes"] else " (membranes were switched off)")
            )


def stage_membranes(design: Design) -> None:
    """The cut mesh C from the cut edges (stage 7)."""
    c = cut_mesh.extract(
        design.cuts,
        design.grid,
        object_sdf=design.object_sdf,
        hull_sdf=design.hull_sdf,
        tags=design.cut_tags,
        side=design.sides,
    )
    design.add(cut_mesh_raw=c)


def stage_smoothing(design: Design) -> None:
    """Constrained smoothing of C (stage 8)."""
    c = smoothing.smooth(
        design.cut_mesh_raw,
        design.grid,
        design.object_sdf,
        design.hull_sdf,
        iterations=design.params["smoothing_iterations"],
    )
    parting_area = c.part(cut_mesh.TAG_PARTING).area() if np.any(c.tags == cut_mesh.TAG_PARTING) else 0.0
    has_mem = np.any(c.tags == cut_mesh.TAG_MEMBRANE)
    design.add(
        cut_mesh=c,
        membrane_report={
            "faces": int(len(c.faces)),
            "vertices": int(len(c.vertices)),
            "parting_area_mm2": parting_area,
            "membrane_area_mm2": c.part(cut_mesh.TAG_MEMBRANE).area() if has_mem else 0.0,
            "membrane_count": cut_mesh.patch_count(c.part(cut_mesh.TAG_MEMBRANE)) if has_mem else 0,
        },
        # how square the cuts meet the object along their contact line (measured, not changed)
        contact_report=contacts.contact_angles(c, design.object_sdf, design.grid),
    )


def stage_pouring(design: Design) -> None:
    """Pouring directions for the silicone and the resin, and the vents (stage 10)."""
    sv, sf = design.object_surface  # the solid's surface: inner triangles of a scan trap no air
    plan = pouring.pouring_plan(
        sv, sf, design.sides, design.grid, design.params["tilt_deg"], design.params["directions"]
    )
    design.add(pouring=plan)


def stage_parts(design: Design) -> None:
    """The printable and castable parts, and the checks on them (stage 9, vdbmold/parts)."""
    p = design.params
    if not p["parts"]:
        return
    built, report = build.build(design)
    t0 = time.perf_counter()
    chk, det = verify.verify(design, built, report)
    report["timings"]["checks"] = round(time.perf_counter() - t0, 3)
    # the plates are an offer: where one fails its checks (a plate thinner than the grid resolves
    # can have holes), it is left out, and said so
    bad_plates = sorted({n for c in chk if not c["ok"] for n in built if n.endswith("_plate") and n in c["name"]})
    if bad_plates:
        for n in bad_plates:
            del built[n]
            why = "; ".join(c["detail"] for c in chk if not c["ok"] and n in c["name"])
            design.notes.append(
                f"{n} (the material-saving form) left out: {why}; use the block metamold, a finer "
                f"--voxel-size or a thicker --plate-thickness"
            )
        chk = [c for c in chk if not any(n in c["name"] for n in bad_plates)]
        report["plates_left_out"] = bad_plates
    t0 = time.perf_counter()
    pj, fj = describe.describe(design, built, report, chk, det)
    report["timings"]["describe"] = round(time.perf_counter() - t0, 3)
    why = "--slice given: replaced by the slicer's numbers when the folder is written" if p["slice"] else None
    printing = slicing.printing(slicing.mesh_files(built, p["bed"]), p, why or "not sliced: --slice not given")
    design.add(parts=built, parts_report=report, parts_json=pj, fabrication_json=fj, printing=printing)
    for c in chk:
        if not c["ok"]:
            design.notes.append(f"check failed: {c['name']}: {c['detail']}")
    for name, w in det.get("walls", {}).items():
        if w.get("share_below_minimum", 0) > config.WALL_WARN_SHARE:
            design.notes.append(
                f"{name}: {w['share_below_minimum']:.1%} of its surface is thinner than "
                f"{w['minimum_mm']:g} mm (thinnest {w['thinnest_mm']:.2f} mm at "
                f"({', '.join(f'{x:.1f}' for x in w['thinnest_at'])}) mm)"
            )
    for c in report["channels"]:
        if not c["clear"]:
            design.notes.append(
                f"the {c['part']} {c['kind']} at ({', '.join(f'{x:.1f}' for x in c['position'])}) mm "
                "finds no straight way out within 45 degrees of up; drill it by hand"
            )


#: Results no stage from the parts on and no file of the design folder reads, freed before the
#: parts stage (the run's memory peak; memory.FREED_BEFORE_PARTS counts them): Omega, the escape paths (exits and
#: parents, read by the loop test alone) and the cut flags before the release stage's repair.
FREE_BEFORE_PARTS = ("omega", "escape.exit", "escape.parent", "parting_cuts", "loop_test_cuts")

#: Results only the design folder's files read, and the membrane flags, which the parts stage reads
#: once per piece: packed before the parts stage (memory.Packed, about 576 -> 60 MB on the knot at
#: 0.5 mm; memory.PACKED_BEFORE_PARTS counts them).
PACK_BEFORE_PARTS = ("escape.distance", "escape.side", "cuts", "cut_tags", "membrane_cuts")

STAGES = [
    ("load", stage_load),
    ("grid", stage_grid),
    ("solid", stage_solid),
    ("parting", stage_parting),
    ("hull", stage_hull),
    ("escape", stage_escape),
    ("cuts", stage_cuts),
    ("release", stage_release),
    ("membranes", stage_membranes),
    ("smoothing", stage_smoothing),
    ("pouring", stage_pouring),
    ("parts", stage_parts),
]

#: The stages' names, in pipeline order.
STAGE_NAMES = tuple(name for name, _ in STAGES)


def run(
    input_path: str | Path,
    params: dict | None = None,
    size: float | None = None,
    units: str | None = None,
    progress: Progress | None = None,
    stages: Sequence[str] | None = None,
) -> Design:
    """Run the pipeline on a mesh file and return the design state.

    Parameters
    ----------
    input_path : str or Path
    params : dict, optional — {name: value} of the parameters to set (params.PARAMETERS; the
        others take their defaults); validated before anything is read
    size : float, mm, optional — scale so the longest side is this long (the parameter `size`)
    units : str, optional — the file's units, mm, cm, m or in (the parameter `units`)
    progress : callable(stage, event, seconds), optional — event "start" (seconds None) or "done"
    stages : names of the stages to run (default: all, STAGE_NAMES)
    """
    given = dict(params or {})
    if size is not None:
        given["size"] = size
    if units is not None:
        given["units"] = units
    p = params_mod.validate(given)
    design = Design(p)
    design.add(
        input_path=str(input_path),
        size=p["size"],
        units=p["units"],
        stages=tuple(n for n in STAGE_NAMES if stages is None or n in stages),
    )
    for name, fn in STAGES:
        if name not in design.stages:
            continue
        if name == "parts" and p["parts"]:
            design.free(*FREE_BEFORE_PARTS, why="before the parts stage")
            design.pack(*PACK_BEFORE_PARTS)
            memory.return_freed()
        if progress:
            progress(name, "start", None)
        with design.timed(name):
            fn(design)
        if progress:
            progress(name, "done", design.timings[name])
    return design


# --- the design folder ---------------------------------------------------------------------

#: The steps `design` reports to its progress callback: the stages, then the files, the report.
DESIGN_STEPS = (*STAGE_NAMES, "write", "report")


@dataclass
class DesignResult:
    """What `design` made.

    code : 0 the design is complete; 3 a check on the parts failed; 1 the report failed (the
        folder is written in both cases)
    errors : the lines that say why (empty when code is 0)
    failed_checks : the checks on the parts that failed (design.json's fabrication.checks)
    report_error : the exception the report raised, or None
    """

    design: Design
    folder: Path
    code: int = 0
    errors: list[str] = field(default_factory=list)
    failed_checks: list[dict] = field(default_factory=list)
    report_error: BaseException | None = None


def design_to_folder(
    mesh: str | Path,
    out: str | Path,
    params: dict | None = None,
    *,
    size: float | None = None,
    units: str | None = None,
    force: bool = False,
    progress: Progress | None = None,
    log: Callable[[str], None] | None = None,
) -> DesignResult:
    """Design a mold for `mesh` into the folder `out` (`vdbmold design MESH -o OUT`): the
    pipeline, then the design folder written whole or not at all, then its report.

    `out` must be new or empty unless `force`, checked before any work, and no other process may
    be writing it (io.atomic.folder_lock: the second is refused at once). `log(text)` gets the
    notes and repairs as the design makes them. Raises what pipeline.run raises, and then
    nothing is written.
    """
    with atomic.folder_lock(out):
        atomic.check_target(out, force)
        design = run(mesh, params, size=size, units=units, progress=progress or _quiet)
        report_error = _write(design, out, force, progress or _quiet, log)
    return _result(design, Path(out), report_error)


def _write(
    design: Design, out: str | Path, force: bool, step: Progress, log: Callable[[str], None] | None
) -> BaseException | None:
    """The design folder of `design`, written whole into OUT, then its report: the exception the
    report raised, or None."""
    if log:
        for w in design.notes:
            log(f"  note: {w}")
        for rep in design.mesh.repairs:
            log(f"  repair: {rep['what']}: {rep['count']} ({rep['detail']})")
    with atomic.atomic_folder(out, force) as tmp:
        step("write", "start", None)
        with design.timed("write"):
            write_design_files(design, tmp, memory.peak_memory_mb())
        step("write", "done", design.timings["write"])
        if design.params["slice"] and design.has("parts"):
            step("slice", "start", None)
            with design.timed("slice"):
                slicing.slice_folder(tmp, design.params)
            step("slice", "done", design.timings["slice"])
        return _write_report(tmp, step)


def _result(design: Design, out: Path, report_error: BaseException | None) -> DesignResult:
    """What design_to_folder returns: the failed checks and the report's failure, as exit status
    and error lines."""
    result = DesignResult(design, out, report_error=report_error)
    if design.has("fabrication_json"):
        result.failed_checks = [c for c in design.fabrication_json["checks"] if not c["ok"]]
    if result.failed_checks:
        result.code = 3
        result.errors = [f"check failed: {c['name']}: {c['detail']}" for c in result.failed_checks] + [
            f"error: {len(result.failed_checks)} check(s) on the parts failed; the design is in {out}/ for a look, "
            "but do not print it as it is"
        ]
    elif report_error is not None:
        result.code = 1
        result.errors = [
            f"error: the design is complete in {out}/, but its report failed: {one_line(report_error)}; "
            f"'vdbmold report {out} --debug' shows why"
        ]
    return result


def _quiet(step: str, event: str, seconds: float | None) -> None:
    """A progress callback that reports nothing."""


def _write_report(folder: Path, progress: Progress) -> BaseException | None:
    """The report into a finished design folder; returns the exception if it failed (the design is
    kept either way: `vdbmold report` can rebuild its report)."""
    progress("report", "start", None)
    t = time.perf_counter()
    try:
        page.write(folder)
    except Exception as exc:  # a failed report must not throw the design away
        return exc
    finally:
        progress("report", "done", time.perf_counter() - t)
    return None
