"""Stage 9, fabrication: every part a maker prints and casts (the paper's section 5, figures 9-10).

It reads the analysis (side labels, cut mesh C, directions, vents) and never the other way round.
`build` runs the steps defined below, in their order, over one `Stage`, which holds what they
share; the modules they use are listed in the package's docstring.

Booleans (`--booleans auto|exact|voxel`). *exact*: manifold3d on closed meshes, the input's own
mesh among them, so the cavity keeps every detail of the input. *voxel*: the object enters as its
signed distance phi_M, combined with the hull and the side field by min/max on the fabrication
grid, and the surface is extracted (marching cubes); the slits, channels and holes, thinner than
the grid resolves, are then cut exactly from that surface. Only the silicone pieces touch the
input; the shells and metamolds are made from the pieces and other closed meshes, exactly. *auto*
takes the exact path where the input is a closed manifold and the piece passes its checks, and
the voxel path where not (a scan, a self-intersecting input, a failed or invalid exact result);
design.json says per part which path made it and why.

The steps make their closed meshes in a fixed order: manifold3d numbers each new mesh, and the
faces of a boolean's result come out in the order of those numbers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from vdbmold import config
from vdbmold.errors import StageError
from vdbmold.grid import Grid
from vdbmold.params import fab_voxel_size, min_wall
from vdbmold.parts import channels, fields, metamold, prism, shell, silicone, verify
from vdbmold.parts import split as print_split
from vdbmold.parts.meshes import (
    NUDGE,
    MeshCounts,
    NotManifold,
    TriMesh,
    _manifold3d,
    bounding_cube,
    cropped_manifold,
    field_manifold,
    from_manifold,
    nudged,
    slicer_mesh,
    to_manifold,
    union,
)
from vdbmold.parts.part import Part, object_mesh
from vdbmold.state import Design

if TYPE_CHECKING:  # manifold3d is imported late (meshes._manifold3d): for the annotations only
    from manifold3d import Manifold


class _Clock:
    """Seconds per named step, summed over the blocks timed under one name."""

    def __init__(self):
        self.t = {}

    def __call__(self, name):
        clock = self

        class _T:
            def __enter__(self):
                self.t0 = time.perf_counter()

            def __exit__(self, *a):
                clock.t[name] = round(clock.t.get(name, 0.0) + time.perf_counter() - self.t0, 3)

        return _T()


@dataclass
class Stage:
    """What the steps of stage 9 share: the analysis they read, what each step makes for the
    later ones (in the order they make it), the parts and the report. The side field is dropped
    once piece 2's fields hold their own copy of it; the rest lives until build returns."""

    design: Design
    params: dict
    grid: Grid  # the analysis grid
    h: float  # its voxel, mm
    hf: float  # the fabrication grid's voxel, mm
    phi_m: np.ndarray  # the object's signed distance on the analysis grid, mm
    phi_h: np.ndarray  # H's
    separation: np.ndarray  # (3,) the direction piece 2 leaves piece 1 along
    flange: float  # the flange's width W, mm
    crumb: float  # mm^3: a silicone piece's bodies smaller than this are dropped
    sliver: float  # mm^3: a printed part's bodies smaller than this are dropped
    clock: _Clock
    report: dict
    parts: dict = field(default_factory=dict)  # name -> Part, in the order of design.json
    # the object as an exact mesh
    M: Manifold | None = None  # manifold3d.Manifold of the input, None where the object is its voxels
    m_why: str = ""  # why it is None
    # the side field
    gk: np.ndarray | None = None  # the side field with the registration noise (analysis grid)
    # hull, prism and fabrication grid
    H: Manifold | None = None  # the outer boundary as an exact convex manifold
    Hmesh: TriMesh | None = None
    P: prism.Prism | None = None
    sg: Grid | None = None  # the fabrication grid, over P and the flange
    # fields, flange and fasteners
    G: np.ndarray | None = None  # the split field on the fabrication grid
    sdf_p: np.ndarray | None = None  # P's signed distance on it
    far: float = 0.0  # the largest |phi_M|: the object's distance outside the analysis grid
    clip: float = 0.0  # mm: the fields are cut at sdf_p - clip (a float32)
    F: Manifold | None = None  # the flange
    P_fl: Manifold | None = None  # P with the flange
    pulls: dict = field(default_factory=dict)  # k -> shell half k's (direction, negative draft mm^2, worst draft)
    shell_sep: np.ndarray | None = None  # the direction shell 2 leaves shell 1 along
    fast: list = field(default_factory=list)  # the flange's bolts and alignment pins (shell.Fastener)
    # resin channels
    outer: Manifold | None = None  # P with the flange as one evaluated manifold, for the channels' rays
    resin: list = field(default_factory=list)  # the resin pour hole and vents (channels.Channel)
    r_pin: list = field(default_factory=list)  # the radius of each one's pin
    resin_cut: Manifold | None = None  # the resin channels bored through the pieces
    # silicone pieces
    plugged: dict = field(default_factory=dict)  # k -> piece k's MeshCounts with its channels plugged
    bigs: dict = field(default_factory=dict)  # k -> piece k's region beyond H less the resin channels
    # fastener holes
    B: Manifold | None = None  # the bolt holes
    pins: Manifold | None = None  # the alignment pins (shell 1)
    sockets: Manifold | None = None  # their sockets (shell 2)
    resin_holes: Manifold | None = None  # the resin channels' holes through the shells
    # silicone channels
    sil: dict = field(default_factory=dict)  # k -> piece k's pour hole and vents
    sil_holes: dict = field(default_factory=dict)  # k -> their holes through shell k and metamold k
    sil_shell_holes: dict = field(default_factory=dict)  # k -> the same through shell k, from inside H
    # shells
    beyond: dict = field(default_factory=dict)  # k -> shell half k's place beyond H
    shells: dict = field(default_factory=dict)  # k -> shell half k before its membrane walls


def build(design: Design) -> tuple[dict, dict]:
    """Every part of the mold from the analysis on `design`, step by step. Returns (parts: dict
    name -> Part, report: dict)."""
    s = _stage(design)
    _object_as_exact_mesh(s)
    _side_field_with_registration(s)
    _hull_prism_and_fabrication_grid(s)
    _fields_flange_and_fasteners(s)
    _resin_channels(s)
    _silicone_pieces(s)
    _fastener_holes(s)
    _silicone_channels(s)
    _shells(s)
    _metamolds_and_plates(s)
    _channel_pins(s)
    _print_plans(s)
    return s.parts, _report(s)


def _stage(design: Design) -> Stage:
    """The Stage of `design`, before any step."""
    _manifold3d()  # (raises EnvironmentProblem now, before any work, where manifold3d is missing)
    p = design.params
    h = design.grid.voxel_size
    hf = fab_voxel_size(p, h)
    d1, d2 = np.asarray(design.parting.d1, float), np.asarray(design.parting.d2, float)
    return Stage(
        design=design,
        params=p,
        grid=design.grid,
        h=h,
        hf=hf,
        phi_m=design.object_sdf,
        phi_h=design.hull_sdf,
        separation=_unit(d2 - d1) if np.linalg.norm(d2 - d1) > 1e-6 else _unit(d2),
        flange=p["flange_width"],
        crumb=config.CRUMB_VOXELS * hf**3,
        sliver=config.SLIVER_VOXELS * hf**3,
        clock=_Clock(),
        report={"booleans": p["booleans"]},
    )


def _object_as_exact_mesh(s: Stage) -> None:
    """M, the input's own mesh as a manifold, where the booleans may use it; else why not."""
    p, mesh = s.params, s.design.mesh
    if p["booleans"] == "voxel":
        s.m_why = "--booleans voxel"
    elif not mesh.clean and p["booleans"] == "auto":
        s.m_why = "the input needed repairs that change its surface (a scan): the object is its solid's voxels"
    else:
        try:
            s.M = to_manifold(TriMesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)))
        except NotManifold as exc:
            s.m_why = f"the input mesh is not a closed manifold ({exc})"
            if p["booleans"] == "exact":
                raise StageError(f"--booleans exact: {s.m_why}; use --booleans voxel or auto") from None


def _side_field_with_registration(s: Stage) -> None:
    """The side field g (fields.side_distance), with the registration noise where it is asked for."""
    p = s.params
    with s.clock("side field"):
        g0 = fields.side_distance(s.design.sides, s.grid)
        if p["registration"] and p["registration_amplitude"] > 0:
            s.gk, reg = fields.registration(
                g0,
                s.phi_m,
                s.phi_h,
                s.grid,
                s.separation,
                p["registration_amplitude"],
                p["registration_feature"],
                p["seed"],
            )
        else:
            s.gk, reg = g0, {"off": True}
        s.report["registration"] = reg


def _hull_prism_and_fabrication_grid(s: Stage) -> None:
    """H as an exact convex manifold, the prism P along the resin direction, and the fabrication
    grid over P and the flange."""
    p, W = s.params, s.flange
    with s.clock("hull and prism"):
        s.H = prism.hull_manifold(s.design.mesh.vertices, p["silicone_thickness"], 0.1 * s.hf)
        s.Hmesh = from_manifold(s.H)
        u = _unit(s.design.pouring["resin"]["up"])
        s.P = prism.prism(s.Hmesh.vertices, u, p["shell_thickness"])
        corners = s.P.corners()
        s.sg = fields.extend_grid(s.grid, corners.min(axis=0) - W, corners.max(axis=0) + W, s.hf)
        s.report["fab_grid"] = s.sg.to_dict()


def _fields_flange_and_fasteners(s: Stage) -> None:
    """The split field G and P's distance on the fabrication grid, the flange F and P with it,
    the shells' pull directions, and the flange's bolts and alignment pins."""
    p, sg, hf, W = s.params, s.sg, s.hf, s.flange
    with s.clock("fields"):
        s.G = fields.split_field(s.gk, s.phi_h, s.grid, sg, p["shell_thickness"])
        s.sdf_p = s.P.sdf_grid(sg)
        s.far = float(np.abs(s.phi_m).max())
        s.clip = np.float32(W + 2 * hf)  # fields are cut at sdf_p - clip, computed where used (one grid less alive)
        gnorm = shell.gradient_norm(s.G, hf)  # the flange's and the fasteners'
        flange = shell.flange_field(s.sdf_p, s.G, sg, W, p["shell_thickness"], gnorm)
        s.F = nudged(cropped_manifold(flange, sg, "dual", overwrite=True), hf, 2)
        del flange
        s.P_fl = s.P.manifold + s.F
        # the shells' pull directions and the flange's fasteners, now that |grad G| is at hand
        s.pulls = _pull_directions(s)
        s.shell_sep = _unit(s.pulls[2][0] - s.pulls[1][0])
        s.fast = shell.fasteners(s.sdf_p, s.G, sg, W, p["shell_thickness"], s.shell_sep, p, gnorm)


def _pull_directions(s: Stage) -> dict:
    """k -> the direction shell half k leaves its part of dH along (shell.pull_direction), the
    faces of H told apart by the sign of G at their centres."""
    c = s.Hmesh.vertices[s.Hmesh.faces].mean(axis=1)
    side_h = ndimage.map_coordinates(s.G, s.sg.world_to_index(c).T, order=1, mode="nearest")
    hn, ha = s.Hmesh.face_normals(), s.Hmesh.face_areas()
    return {k: shell.pull_direction(hn[(side_h < 0) == (k == 1)], ha[(side_h < 0) == (k == 1)]) for k in (1, 2)}


def _resin_channels(s: Stage) -> None:
    """The resin pour hole and vents (channels.resin_channels), routed clear of the object, the
    radius of the pin that forms each, and the channels as bored through the pieces."""
    with s.clock("channels"):

        def object_inside(pts, radius):
            val = ndimage.map_coordinates(s.phi_m, s.grid.world_to_index(pts).T, order=1, mode="constant", cval=s.far)
            return val < radius

        s.outer = to_manifold(from_manifold(s.P_fl))  # evaluated once: rays are cheap on it
        obj = object_mesh(s.design)
        s.resin = channels.resin_channels(
            obj.vertices,
            s.design.pouring,
            s.P,
            object_inside,
            s.params,
            0.5 * s.h,
            s.outer,
            s.flange + 2 * s.hf,
            object_faces=obj.faces,
        )
        s.r_pin = [c.diameter / 2 - s.params["clearance"] for c in s.resin]
        s.resin_cut = union([channels.channel_hole(c, r, below=config.SOCKET_DEPTH) for c, r in zip(s.resin, s.r_pin)])


@dataclass
class _Piece:
    """A silicone piece as one boolean path made it."""

    path: str  # "exact" | "voxel"
    why: str
    region: Manifold  # the piece's region, reaching beyond H (the metamold is cut with it)
    base: Manifold | None  # the region within H: the piece with its resin channels plugged
    piece: Manifold  # the base less the resin channels
    mesh: TriMesh | None = None  # the piece's mesh as a slicer reads it, where its checks made it
    plugged: MeshCounts | None = None  # the base's counts (verify.plugged_counts)


def _silicone_pieces(s: Stage) -> None:
    """The two silicone pieces (silicone.py): piece k's fields on its box of the doubled analysis
    lattice, made when its turn comes and dropped after it; the exact path where the object is
    an exact mesh and the piece passes its checks there, the voxel path where not."""
    d = s.design
    s.report["unreached_voxels"] = int(np.count_nonzero((d.sides == 0) & (s.phi_h < 0) & (s.phi_m > 0)))
    s.report["ambiguous_points"], s.report["complex_reach"] = {}, {}
    with s.clock("pieces"):
        for k in (1, 2):
            pf = silicone.piece_fields(
                k, s.gk, s.phi_m, s.phi_h, d.sides, d.membrane_cuts, s.grid, s.params["membrane_wall"]
            )
            if k == 2:
                s.gk = None  # (piece 2's fields hold their own copy of its box: the side field is done with)
            made, why = _exact_piece(s, pf) if s.M is not None else (None, s.m_why)
            if made is None:
                made = _piece_on(s, pf, "voxel")
                made.why = why
            if made.plugged is None:
                with s.clock("piece checks"):
                    made.plugged = verify.plugged_counts(slicer_mesh(made.base), s.h)
            del pf
            made.base = None  # (the piece's release proof is counted: its base is done with)
            s.plugged[k] = made.plugged
            s.bigs[k] = made.region - s.resin_cut
            s.parts[f"silicone_{k}"] = Part(
                f"silicone_{k}", f"silicone piece {k}", "silicone", None, None, made.path, made.why
            ).finish(made.piece, s.crumb, made.mesh)


def _exact_piece(s: Stage, pf: silicone.PieceFields) -> tuple[_Piece | None, str]:
    """Piece k on the exact path: its region split first (silicone.split, config.PIECE_SPLIT),
    whole on the doubled lattice where the split one fails. Returns (the piece, or None where the
    voxel path must make it; why)."""
    made, why = None, ""
    for split in (True, False) if config.PIECE_SPLIT else (False,):
        made, why, again = _exact_try(s, pf, split)
        if not again:
            break
    return made, why


def _exact_try(s: Stage, pf: silicone.PieceFields, split: bool) -> tuple[_Piece | None, str, bool]:
    """One try of the exact path, its region split or not. Returns (the piece or None, why,
    whether a failed split region is to be tried again whole)."""
    try:
        made = _piece_on(s, pf, "exact", split)
        with s.clock("piece checks"):
            problems, made.mesh, made.plugged = verify.piece_problems(made.base, made.piece, s.crumb, s.h)
    except NotManifold as exc:
        why = f"the exact booleans failed ({exc})"
        return None, why, _split_failed(s, pf.k, split, why)
    except _NotABall as exc:
        return None, f"the exact region is not a ball ({exc})", False
    if problems and _split_failed(s, pf.k, split, "; ".join(problems)):
        return None, "", True
    if problems and s.params["booleans"] == "auto":
        return None, "the exact result failed its checks (" + "; ".join(problems) + ")", False
    made.why = "the input is a closed manifold" + (
        "; it failed its checks (" + "; ".join(problems) + ")" if problems else ""
    )
    return made, made.why, False


def _split_failed(s: Stage, k: int, split: bool, why: str) -> bool:
    """Whether piece k's region was split (silicone.split) in a try that failed: then the report
    says why, and the region is made again whole."""
    if not (split and "split" in s.report["complex_reach"].get(k, {})):
        return False
    s.report.setdefault("split_failed", {})[k] = why
    return True


def _piece_on(s: Stage, pf: silicone.PieceFields, path: str, split: bool = False) -> _Piece:
    """Piece k's region on `path`, the piece within H and the piece less the resin channels."""
    region = _piece_region(s, pf, path, split)
    base = region ^ s.H
    return _Piece(path, "", region, base, base - s.resin_cut)


def _piece_region(s: Stage, pf: silicone.PieceFields, path: str, split: bool) -> Manifold:
    """Piece k reaching PIECE_OVERLAP beyond H (its voxels' signs kept): the metamold is cut with
    it, and the piece is it within H's own mesh (the exact offset hull, within a tenth of a fab
    voxel of phi_H's zero), whose faces it shares with the shells. The zone round the membranes
    where the field takes the complex's signs is the first of COMPLEX_REACH for which the doubled
    voxels are a ball (each count a second, before the seconds of meshing); on the exact path,
    none is a _NotABall (auto booleans). `split` (exact path): meshed fine near the parting
    surface and the slits only, and coarse through the object and beyond H elsewhere
    (silicone.split)."""
    k = pf.k
    with s.clock("piece regions"):
        if path == "voxel":
            D, left = silicone.find_reach(pf)
        else:
            D, left = silicone.find_reach(pf, exact=True)
            if left and s.params["booleans"] == "auto":
                raise _NotABall(f"its doubled voxels have {left} tunnels")
        reach = {"voxels": pf.reach, "places": pf.places, "tunnels_left": int(left), "path": path}
        s.report["complex_reach"][k] = reach
        zones = silicone.split(pf) if split else None
        if zones is not None:
            reach["split"] = zones.report()
        # off the lattice: the shells' split is meshed on a lattice that shares these points
        held = [D]
        del D  # silicone.region frees it once meshed
        out, s.report["ambiguous_points"][f"{k} {path}"] = silicone.region(pf, held, zones)
        out = nudged(out, s.h, 1)
        return out - s.M if path == "exact" else out


class _NotABall(Exception):
    """The exact path's piece region fails the release check before it is meshed."""


def _fastener_holes(s: Stage) -> None:
    """The bolt holes, the alignment pins and their sockets, and the resin channels' holes
    through the shells."""
    with s.clock("shells"):
        s.B = shell.bolt_holes(s.fast, s.params["clearance"])
        s.pins, s.sockets = shell.pins_and_sockets(s.fast, s.params["clearance"])
        s.resin_holes = union([channels.channel_hole(c, c.diameter / 2) for c in s.resin])


def _silicone_channels(s: Stage) -> None:
    """Each piece's pour hole and vents while it is cast (channels.silicone_channels), routed
    clear of the piece, and their holes through shell k and metamold k."""
    pouring = s.design.pouring
    with s.clock("silicone channels"):
        for k in (1, 2):
            pockets = [
                v["position"]
                for v in pouring.get("vents", [])
                if v.get("part") == f"silicone_{k}" and v.get("kind") == "vent"
            ]
            s.sil[k] = channels.silicone_channels(
                k,
                s.parts[f"silicone_{k}"].mesh.vertices,
                pouring["silicone"][k - 1]["up"],
                pockets,
                s.P,
                channels.piece_inside(s.design.sides, k, s.grid),
                s.params,
                0.5 * s.h,
                s.outer,
                s.flange + 2 * s.hf,
            )
        s.sil_holes = {k: union([channels.channel_hole(c, c.diameter / 2) for c in s.sil[k]]) for k in (1, 2)}
        # through the shell each starts a radius below its start, inside H where the shell is not:
        # started on H, its end disc left a lens of shell under it where H curves away from it
        # or the channel leans (down to 0.01 mm thick on the default design)
        s.sil_shell_holes = {
            k: union([channels.channel_hole(c, c.diameter / 2, below=c.diameter / 2) for c in s.sil[k]]) for k in (1, 2)
        }


def _shells(s: Stage) -> None:
    """The two shell halves: P with the flange, each half's place beyond H (split by G), with the
    alignment pins (1) or sockets (2), less the bolt holes and the channels' holes. Their parts
    are finished with the metamolds, which may give them membrane walls."""
    with s.clock("shells"):
        Q1 = field_manifold(np.maximum(s.G, s.sdf_p - s.clip), s.sg, method="mc")
        s.beyond = {1: Q1 - s.H, 2: (bounding_cube(s.sg) - Q1) - s.H}
        s.shells = {
            1: (((s.P_fl ^ s.beyond[1]) + s.pins) - s.B - s.sil_shell_holes[1]) - s.resin_holes,
            2: (((s.P_fl ^ s.beyond[2]) - s.sockets) - s.B - s.sil_shell_holes[2]) - s.resin_holes,
        }
        for k in (1, 2):
            s.parts[f"shell_{k}"] = None  # (its place in the order of the parts)


def _metamolds_and_plates(s: Stage) -> None:
    """Each metamold block (metamold.metamold) with its membrane walls standing on dH given to
    its shell half, which is finished then, and the block's material-saving plate."""
    mf = _manifold3d()
    with s.clock("metamolds"):
        sockets_in_object = union(
            [channels.channel_hole(c, c.diameter / 2, below=config.SOCKET_DEPTH) for c in s.resin]
        )
        for k in (1, 2):
            # metamold k stands in for the other shell half: its sockets (k = 1) or pins (k = 2)
            holes = s.B + sockets_in_object + s.sil_holes[k] + (s.sockets if k == 1 else mf.Manifold())
            block = metamold.metamold(s.P_fl, s.beyond[k], s.bigs[k], holes, s.pins if k == 2 else mf.Manifold())
            block, walls, slivers, crumbs = metamold.walls_at_the_hull(
                block, s.phi_h, s.grid, s.h, config.CRUMB_VOXELS * s.h**3
            )
            _shell_half(s, k, walls)
            _block_metamold(s, k, block, slivers, crumbs)
            _plate(s, k, block)


def _shell_half(s: Stage, k: int, walls: Manifold | None) -> None:
    """Shell half k as a part, with the membrane walls that stand on dH (None: none)."""
    if walls is not None:
        s.shells[k] = s.shells[k] + walls
    why = "made of closed meshes (prism, H, split, flange)"
    part = _printed(s, f"shell_{k}", f"shell half {k}", why, s.shells[k])
    if walls is not None:
        part.info["membrane_walls"] = len(walls.decompose())


def _block_metamold(s: Stage, k: int, block: Manifold, slivers: int, crumbs: list) -> None:
    """Metamold k (the block) as a part; the crumbs left out of it are named in a note."""
    part = _printed(s, f"metamold_{k}", f"metamold {k}", "the prism less shell half and silicone piece", block)
    if slivers:
        part.info["dropped_slivers"] = slivers
    if crumbs:
        part.info["dropped_crumbs"] = len(crumbs)
        for c, v in crumbs:
            at = ", ".join(f"{x:.1f}" for x in c)
            s.design.notes.append(
                f"metamold_{k}: a membrane wall's tip of {v:.2f} mm^3 at ({at}) mm, cut off by a channel hole, "
                f"is left out; silicone piece {k} has a bridge that thin across its slit there: cut it when "
                "demoulding"
            )


def _plate(s: Stage, k: int, block: Manifold) -> None:
    """Metamold k's material-saving plate (metamold.plate) as a part."""
    nudge = (config.LATTICE_NUDGE * s.hf * NUDGE[3]).tolist()
    pl = metamold.plate(block, s.G, k, s.sdf_p, s.clip, s.sg, s.params["plate_thickness"], nudge)
    why = "the block metamold within the plate thickness of its piece's side"
    _printed(s, f"metamold_{k}_plate", f"metamold {k}, material-saving plate", why, pl)


def _channel_pins(s: Stage) -> None:
    """The pins that form the resin channels: from their sockets in the metamold's object to a
    handle beyond the channel's end."""
    with s.clock("pins"):
        for i, (c, r) in enumerate(zip(s.resin, s.r_pin), start=1):
            pin = channels.cylinder(
                c.start - config.SOCKET_DEPTH * c.direction, c.end + config.PIN_HANDLE * c.direction, r
            )
            _printed(s, f"pin_{i}", f"channel pin {i} (resin {c.kind})", "a cylinder", pin)


def _print_plans(s: Stage) -> None:
    """Each printed part whole on the bed, or cut into pieces that fit it (parts/split.py)."""
    with s.clock("pieces for the bed"):
        print_split.plan_parts(s.parts, s.params["bed"], s.params["clearance"], min_wall(s.params))


def _printed(s: Stage, name: str, role: str, why: str, m: Manifold) -> Part:
    """A printed part made of closed meshes (the exact path), finished (Part.finish) and added."""
    s.parts[name] = Part(name, role, "printed", None, None, "exact", why).finish(m, s.sliver)
    return s.parts[name]


def _report(s: Stage) -> dict:
    """The stage's report: the channels, fasteners, pull directions and prism, what verify reads
    (`_internal`) and the timings."""
    report, P = s.report, s.P
    report["channels"] = [c.to_dict() for c in s.resin] + [c.to_dict() for k in (1, 2) for c in s.sil[k]]
    report["fasteners"] = [f.to_dict() for f in s.fast]
    report["pull"] = {
        f"shell_{k}": {
            "direction": s.pulls[k][0].tolist(),
            "negative_draft_mm2": round(s.pulls[k][1], 2),
            "worst_draft_deg": round(s.pulls[k][2], 2),
        }
        for k in (1, 2)
    }
    report["shell_separation"] = s.shell_sep.tolist()
    report["prism"] = {
        "up": P.up.tolist(),
        "low_mm": P.low,
        "high_mm": P.high,
        "height_mm": round(P.high - P.low, 2),
        "base_vertices": int(len(P.base)),
    }
    report["_internal"] = {
        "H": s.H,
        "M": s.M,
        "plugged": s.plugged,
        "resin": s.resin,
        "cut_mesh": s.design.cut_mesh,
        "P_fl": s.P_fl,
        "resin_cut": s.resin_cut,
    }
    report["timings"] = s.clock.t
    return report


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    return v / n if n > 0 else v
