"""Stage 9, fabrication: every part a maker prints and casts (the paper's section 5, figures 9-10).

It reads the analysis (side labels, cut mesh C, directions, vents) and never the other way round.

    fields.py    the side field G that cuts everything (parting surface + registration noise,
                 extended through the object and out to the prism), the fabrication grid
    prism.py     the outer boundary H as an exact convex mesh; the prism P along the resin direction
    silicone.py  the two silicone pieces, with the membranes as slits
    channels.py  resin pour hole and vents (and the pins that form them), silicone pour holes and vents
    shell.py     the two shell halves: flange, bolts, alignment pins, pull directions
    metamold.py  the two metamolds (a block, and a material-saving plate)
    checks.py    the checks on the parts themselves (also run by `vdbmold check`)
    export.py    STL, 3MF, GLB
    meshes.py    manifold3d glue, marching cubes, the counts a slicer checks

Booleans (`--booleans auto|exact|voxel`). *exact*: manifold3d on closed meshes, the input's own
mesh among them, so the cavity keeps every detail of the input. *voxel*: the object enters as its
signed distance phi_M, combined with the hull and the side field by min/max on the fabrication
grid, and the surface is extracted (marching cubes); the slits, channels and holes, thinner than
the grid resolves, are then cut exactly from that surface. Only the silicone pieces touch the
input; the shells and metamolds are made from the pieces and other closed meshes, exactly. *auto*
takes the exact path where the input is a closed manifold and the piece passes its checks, and
the voxel path where not (a scan, a self-intersecting input, a failed or invalid exact result);
design.json says per part which path made it and why.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from vdbmold import config
from vdbmold.analysis.cut_mesh import TAG_MEMBRANE, trilinear
from vdbmold.errors import StageError
from vdbmold.grid import Grid, mask_box
from vdbmold.params import fab_voxel_size
from vdbmold.parts import channels as ch_mod
from vdbmold.parts import checks, fields, metamold, prism, shell, silicone
from vdbmold.parts.meshes import (
    NotManifold,
    TriMesh,
    _manifold3d,
    counts,
    drop_small_bodies,
    face_components,
    field_manifold,
    from_manifold,
    slicer_mesh,
    to_manifold,
)

COLOURS = {
    "object": (0.85, 0.85, 0.82, 1.0),
    "silicone_1": (0.95, 0.55, 0.20, 1.0),
    "silicone_2": (0.25, 0.50, 0.90, 1.0),
    "shell_1": (0.70, 0.70, 0.72, 0.55),
    "shell_2": (0.55, 0.58, 0.62, 0.55),
    "metamold_1": (0.45, 0.75, 0.45, 1.0),
    "metamold_2": (0.75, 0.45, 0.75, 1.0),
    "pin": (0.95, 0.85, 0.20, 1.0),
}


@dataclass
class Part:
    """One physical part."""

    name: str
    role: str
    material: str  # "silicone" | "printed"
    mesh: TriMesh
    manifold: object = None
    path: str = "exact"  # which boolean path made it
    why: str = ""
    info: dict = field(default_factory=dict)


class _Clock:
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


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def _union(ms):
    mf = _manifold3d()
    ms = [m for m in ms if m is not None and not m.is_empty()]
    return mf.Manifold.batch_boolean(ms, mf.OpType.Add) if ms else mf.Manifold()


def object_mesh(design) -> TriMesh:
    """The object as the parts see it: the input's own mesh when it is clean (closed, consistent,
    nothing repaired but welds), else the surface of its solid (phi_M's zero level)."""
    m = design.mesh
    v, f = (m.vertices, m.faces) if m.clean or not design.has("object_surface") else design.object_surface
    return TriMesh(np.asarray(v, np.float64), np.asarray(f, np.int64))


def build(design):
    """Every part of the mold from the analysis on `design`. Returns (parts: dict name -> Part,
    report: dict)."""
    p = design.params
    g = design.grid
    h = g.voxel_size
    mf = _manifold3d()
    clock = _Clock()
    mesh = design.mesh
    phi_m, phi_h = design.object_sdf, design.hull_sdf
    report = {"booleans": p["booleans"]}
    hf = fab_voxel_size(p, h)
    pd = design.parting
    d1, d2 = np.asarray(pd.d1, float), np.asarray(pd.d2, float)
    sep = _unit(d2 - d1) if np.linalg.norm(d2 - d1) > 1e-6 else _unit(d2)
    W = p["flange_width"]
    crumb = config.CRUMB_VOXELS * hf**3
    sliver = config.SLIVER_VOXELS * hf**3

    # --- the object as an exact mesh, where it is one
    M, m_why = None, ""
    if p["booleans"] == "voxel":
        m_why = "--booleans voxel"
    elif not mesh.clean and p["booleans"] == "auto":
        m_why = "the input needed repairs that change its surface (a scan): the object is its solid's voxels"
    else:
        try:
            M = to_manifold(TriMesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)))
        except NotManifold as exc:
            m_why = f"the input mesh is not a closed manifold ({exc})"
            if p["booleans"] == "exact":
                raise StageError(f"--booleans exact: {m_why}; use --booleans voxel or auto") from None

    # --- the side field, with the registration noise
    with clock("side field"):
        g0 = fields.side_distance(design.sides, g)
        if p["registration"] and p["registration_amplitude"] > 0:
            gk, reg = fields.registration(
                g0, phi_m, phi_h, g, sep, p["registration_amplitude"], p["registration_feature"], p["seed"]
            )
        else:
            gk, reg = g0, {"off": True}
        del g0  # (gk is a copy of it with the noise, or it)
        report["registration"] = reg

    # --- H, the prism along the resin direction, and the fabrication grid over both
    with clock("hull and prism"):
        H = prism.hull_manifold(mesh.vertices, p["silicone_thickness"], 0.1 * hf)
        Hmesh = from_manifold(H)
        u = _unit(design.pouring["resin"]["up"])
        P = prism.prism(Hmesh.vertices, u, p["shell_thickness"])
        corners = P.corners()
        sg = fields.extend_grid(g, corners.min(axis=0) - W, corners.max(axis=0) + W, hf)
        report["fab_grid"] = sg.to_dict()
    with clock("fields"):
        G = fields.split_field(gk, phi_h, g, sg, p["shell_thickness"])
        sdf_p = P.sdf_grid(sg)
        big = float(np.abs(phi_m).max())
        clip = np.float32(W + 2 * hf)  # fields are cut at sdf_p - clip, computed where used (one grid less alive)
        gnorm = shell.gradient_norm(G, hf)  # the flange's and the fasteners'
        F = _nudged(
            _cropped_manifold(
                shell.flange_field(sdf_p, G, sg, W, p["shell_thickness"], gnorm), sg, "dual", overwrite=True
            ),
            hf,
            2,
        )
        P_fl = P.manifold + F
        # the shells' pull directions and the flange's fasteners, now that |grad G| is at hand
        from scipy import ndimage

        c = Hmesh.vertices[Hmesh.faces].mean(axis=1)
        side_h = ndimage.map_coordinates(G, sg.world_to_index(c).T, order=1, mode="nearest")
        hn, ha = Hmesh.face_normals(), Hmesh.face_areas()
        pulls = {k: shell.pull_direction(hn[(side_h < 0) == (k == 1)], ha[(side_h < 0) == (k == 1)]) for k in (1, 2)}
        shell_sep = _unit(pulls[2][0] - pulls[1][0])
        fast = shell.fasteners(sdf_p, G, sg, W, p["shell_thickness"], shell_sep, p, gnorm)
        del gnorm

    # --- resin channels, formed by pins
    with clock("channels"):

        def object_inside(pts, radius):
            from scipy import ndimage

            val = ndimage.map_coordinates(phi_m, g.world_to_index(pts).T, order=1, mode="constant", cval=big)
            return val < radius

        outer = to_manifold(from_manifold(P_fl))  # evaluated once: rays are cheap on it
        resin = ch_mod.resin_channels(
            object_mesh(design).vertices, design.pouring, P, object_inside, p, 0.5 * h, outer, W + 2 * hf
        )
        r_pin = [c.diameter / 2 - config.CHANNEL_PIN_CLEARANCE for c in resin]
        resin_cut = _union([ch_mod.channel_hole(c, r, below=config.SOCKET_DEPTH) for c, r in zip(resin, r_pin)])

    # --- the pieces (silicone.py): one field each on the doubled analysis lattice, membranes cut in
    report["unreached_voxels"] = int(np.count_nonzero((design.sides == 0) & (phi_h < 0) & (phi_m > 0)))
    parts, plugged, bigs = {}, {}, {}
    report["ambiguous_points"], report["complex_reach"] = {}, {}
    with clock("pieces"):
        pfs = {}  # each piece's fields, made when its turn comes and dropped after it

        def region(k, path, split=False):
            """Piece k reaching PIECE_OVERLAP beyond H (its voxels' signs kept): the metamold is
            cut with it, and the piece is it within H's own mesh (the exact offset hull, within a
            tenth of a fab voxel of phi_H's zero), whose faces it shares with the shells.
            The zone round the membranes where the field takes the complex's signs is the first
            of COMPLEX_REACH for which the doubled voxels are a ball (each count a second, before
            the seconds of meshing); on the exact path, none is a _NotABall (auto booleans).
            `split` (exact path): meshed fine near the parting surface and the slits only, and
            coarse through the object and beyond H elsewhere (silicone.split)."""
            with clock("piece regions"):
                pf = pfs[k]
                if path == "voxel":
                    D, left = silicone.find_reach(pf)
                else:
                    D, left = silicone.find_reach(pf, exact=True)
                    if left and p["booleans"] == "auto":
                        raise _NotABall(f"its doubled voxels have {left} tunnels")
                report["complex_reach"][k] = {
                    "voxels": pf.reach,
                    "places": pf.places,
                    "tunnels_left": int(left),
                    "path": path,
                }
                zones = silicone.split(pf) if split else None
                if zones is not None:
                    report["complex_reach"][k]["split"] = zones.report()
                # off the lattice: the shells' split is meshed on a lattice that shares these points
                held = [D]
                del D  # silicone.region frees it once meshed
                out, report["ambiguous_points"][f"{k} {path}"] = silicone.region(pf, held, zones)
                out = _nudged(out, h, 1)
                return out - M if path == "exact" else out

        for k in (1, 2):
            pfs[k] = silicone.piece_fields(
                k, gk, phi_m, phi_h, design.sides, design.membrane_cuts, g, p["membrane_wall"]
            )
            if k == 2:
                del gk  # (piece 2's fields hold their own copy of its box: the side field is done with)
            piece = None
            path, why = "exact", ""
            if M is not None:
                # split first (silicone.split); where that fails, the whole region on the doubled lattice
                for split in (True, False) if config.PIECE_SPLIT else (False,):
                    try:
                        big = region(k, "exact", split)
                        base = big ^ H
                        piece = _clean_cut(base, resin_cut, h)
                        with clock("piece checks"):
                            problems, pmesh, plugged[k] = _piece_problems(base, piece, crumb, h)
                        if problems and split and "split" in report["complex_reach"][k]:
                            report.setdefault("split_failed", {})[k] = "; ".join(problems)
                            piece = None
                            continue
                        if problems and p["booleans"] == "auto":
                            why = "the exact result failed its checks (" + "; ".join(problems) + ")"
                            piece = None
                        else:
                            why = "the input is a closed manifold" + (
                                "; it failed its checks (" + "; ".join(problems) + ")" if problems else ""
                            )
                    except NotManifold as exc:
                        why, piece = f"the exact booleans failed ({exc})", None
                        if split and "split" in report["complex_reach"].get(k, {}):
                            report.setdefault("split_failed", {})[k] = why
                            continue
                    except _NotABall as exc:
                        why, piece = f"the exact region is not a ball ({exc})", None
                    break
            else:
                why = m_why
            if piece is None:
                path = "voxel"
                big = region(k, "voxel")
                base = big ^ H
                piece = _clean_cut(base, resin_cut, h)
                pmesh = plugged[k] = None
            if plugged[k] is None:
                with clock("piece checks"):
                    plugged[k] = _plugged(slicer_mesh(base), h)
            del pfs[k], base  # (the piece's release proof is counted: its base is done with)
            bigs[k] = big - resin_cut
            parts[f"silicone_{k}"] = _finish(
                Part(f"silicone_{k}", f"silicone piece {k}", "silicone", None, None, path, why), piece, crumb, pmesh
            )

    # --- shells: bolts, alignment pins, the split
    with clock("shells"):
        B = shell.bolt_holes(fast, config.FIT_CLEARANCE)
        pins, sockets = shell.pins_and_sockets(fast, config.FIT_CLEARANCE)
        resin_holes = _union([ch_mod.channel_hole(c, c.diameter / 2) for c in resin])
    with clock("silicone channels"):
        sil = {}
        for k in (1, 2):
            up = design.pouring["silicone"][k - 1]["up"]
            pockets = [
                v["position"]
                for v in design.pouring.get("vents", [])
                if v.get("part") == f"silicone_{k}" and v.get("kind") == "vent"
            ]

            def piece_inside(pts, radius, k=k):
                q = np.rint(g.world_to_index(pts)).astype(np.int64)
                ok = np.all((q >= 0) & (q < np.asarray(g.shape)), axis=1)
                out = np.zeros(len(pts), dtype=bool)
                out[ok] = design.sides[tuple(q[ok].T)] == k
                return out

            sil[k] = ch_mod.silicone_channels(
                k, parts[f"silicone_{k}"].mesh.vertices, up, pockets, P, piece_inside, p, 0.5 * h, outer, W + 2 * hf
            )
        sil_holes = {k: _union([ch_mod.channel_hole(c, c.diameter / 2) for c in sil[k]]) for k in (1, 2)}
    with clock("shells"):
        Q1 = field_manifold(np.maximum(G, sdf_p - clip), sg, method="mc")
        outer = {1: Q1 - H, 2: (_box(sg) - Q1) - H}  # each half's place beyond H
        shells = {
            1: _clean_cut(((P_fl ^ outer[1]) + pins) - B - sil_holes[1], resin_holes, h),
            2: _clean_cut(((P_fl ^ outer[2]) - sockets) - B - sil_holes[2], resin_holes, h),
        }
        for k in (1, 2):
            parts[f"shell_{k}"] = None  # finished with the metamolds, which may give it membrane walls
    with clock("metamolds"):
        sockets_in_object = _union([ch_mod.channel_hole(c, c.diameter / 2, below=config.SOCKET_DEPTH) for c in resin])
        for k in (1, 2):
            # metamold k stands in for the other shell half: its sockets (k = 1) or pins (k = 2)
            holes = B + sockets_in_object + sil_holes[k] + (sockets if k == 1 else mf.Manifold())
            mm = metamold.metamold(P_fl, outer[k], bigs[k], holes, pins if k == 2 else mf.Manifold())
            mm, walls, slivers, crumbs = _walls_at_the_hull(mm, phi_h, g, h, config.CRUMB_VOXELS * h**3)
            if walls is not None:  # membrane walls standing on dH belong to the shell half there
                shells[k] = shells[k] + walls
            parts[f"shell_{k}"] = _finish(
                Part(
                    f"shell_{k}",
                    f"shell half {k}",
                    "printed",
                    None,
                    None,
                    "exact",
                    "made of closed meshes (prism, H, split, flange)",
                ),
                shells[k],
                sliver,
            )
            if walls is not None:
                parts[f"shell_{k}"].info["membrane_walls"] = len(walls.decompose())
            parts[f"metamold_{k}"] = _finish(
                Part(
                    f"metamold_{k}",
                    f"metamold {k}",
                    "printed",
                    None,
                    None,
                    "exact",
                    "the prism less shell half and silicone piece",
                ),
                mm,
                sliver,
            )
            if slivers:
                parts[f"metamold_{k}"].info["dropped_slivers"] = slivers
            if crumbs:
                parts[f"metamold_{k}"].info["dropped_crumbs"] = len(crumbs)
                for c, v in crumbs:
                    at = ", ".join(f"{x:.1f}" for x in c)
                    design.notes.append(
                        f"metamold_{k}: a membrane wall's tip of {v:.2f} mm^3 at ({at}) mm, cut off by a channel hole, "
                        f"is left out; silicone piece {k} has a bridge that thin across its slit there: cut it when "
                        "demoulding"
                    )
            pl = metamold.plate(
                mm, G, k, sdf_p, clip, sg, p["plate_thickness"], (config.LATTICE_NUDGE * hf * _NUDGE[3]).tolist()
            )
            parts[f"metamold_{k}_plate"] = _finish(
                Part(
                    f"metamold_{k}_plate",
                    f"metamold {k}, material-saving plate",
                    "printed",
                    None,
                    None,
                    "exact",
                    "the block metamold within the plate thickness of its piece's side",
                ),
                pl,
                sliver,
            )
    with clock("pins"):
        for i, (c, r) in enumerate(zip(resin, r_pin), start=1):
            pin = ch_mod.cylinder(
                c.start - config.SOCKET_DEPTH * c.direction, c.end + config.PIN_HANDLE * c.direction, r
            )
            parts[f"pin_{i}"] = _finish(
                Part(f"pin_{i}", f"channel pin {i} (resin {c.kind})", "printed", None, None, "exact", "a cylinder"),
                pin,
                sliver,
            )

    report["channels"] = [c.to_dict() for c in resin] + [c.to_dict() for k in (1, 2) for c in sil[k]]
    report["fasteners"] = [f.to_dict() for f in fast]
    report["pull"] = {
        f"shell_{k}": {
            "direction": pulls[k][0].tolist(),
            "negative_draft_mm2": round(pulls[k][1], 2),
            "worst_draft_deg": round(pulls[k][2], 2),
        }
        for k in (1, 2)
    }
    report["shell_separation"] = shell_sep.tolist()
    report["prism"] = {
        "up": P.up.tolist(),
        "low_mm": P.low,
        "high_mm": P.high,
        "height_mm": round(P.high - P.low, 2),
        "base_vertices": int(len(P.base)),
    }
    report["_internal"] = {
        "H": H,
        "M": M,
        "plugged": plugged,
        "resin": resin,
        "sil": sil,
        "cut_mesh": design.cut_mesh,
        "resin_holes": resin_holes,
        "sil_holes": sil_holes,
        "P_fl": P_fl,
        "resin_cut": resin_cut,
        "bigs": bigs,
        "F": F,
        "P": P,
        "B": B,
        "pins": pins,
        "sockets": sockets,
    }
    report["timings"] = clock.t
    return parts, report


class _NotABall(Exception):
    """The exact path's piece region fails the release check before it is meshed."""


#: Directions of the nudges that move each field surface off the lattice of E_1 (and of each other).
_NUDGE = np.array(
    [[0.0, 0.0, 0.0], [1.0, 1.618, 2.414], [-2.236, 1.0, 1.732], [1.414, -2.646, 1.0], [2.828, 1.0, -1.618]]
)


def _box(grid):
    """A cube strictly containing the grid (two voxels beyond it)."""
    mf = _manifold3d()
    lo = np.asarray(grid.origin) - 2 * grid.voxel_size
    size = grid.voxel_size * (np.asarray(grid.shape) + 3)
    return mf.Manifold.cube(size.tolist()).translate(lo.tolist())


def _nudged(m, h, which: int):
    """A field surface moved by LATTICE_NUDGE voxels off the lattice: two surfaces extracted on
    one lattice meet in degenerate ways (vertices on the same grid edges, edges in the same grid
    faces), which leaves touching slivers in a boolean; a thousandth of a voxel is enough."""
    return m.translate((config.LATTICE_NUDGE * h * _NUDGE[which]).tolist())


def _cropped_manifold(field, grid, method, overwrite=False):
    """field_manifold over the box of the field's negative voxels (plus two), not the whole grid
    (`overwrite`: the field may be changed, field_surface's)."""
    box = mask_box(field < 0)
    if box is None:
        return _manifold3d().Manifold()
    lo = np.maximum(box[0] - 2, 0)
    hi = np.minimum(box[1] + 2, np.asarray(grid.shape))
    sub = Grid(
        grid.voxel_size, tuple(float(x) for x in grid.index_to_world(lo[None])[0]), tuple(int(x) for x in hi - lo)
    )
    box = field[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    return field_manifold(np.ascontiguousarray(box) if overwrite else box, sub, method=method, overwrite=overwrite)


def _walls_at_the_hull(block, phi_h, grid, h, crumb=0.0):
    """A membrane that reaches dH (a slit through to the piece's outer face) has its wall standing
    on the shell's inner face, not on the metamold: such walls come out of the block as bodies of
    their own. So do slivers of the cut where the piece's face and the shell's place meet along
    the seam (thinner than a tenth of a voxel: dropped), and crumbs away from dH smaller than
    `crumb` mm^3: where a channel hole crosses a membrane wall near its end, it cuts the wall's
    tip off the block (the bunny scan at 0.5 mm: 0.1 mm^3 beside the resin pour hole), a body no
    printer makes; it is dropped, and the silicone fills its place, a bridge across the slit that
    thin (the maker cuts it). Returns (the block without them, the walls grown a little into the
    shell's place to join it, or None, the slivers dropped, the crumbs dropped: (centre, mm^3)).

    The bodies are told apart on the block's mesh (manifold3d's decompose took 4 s for the
    knot's 450 slivers)."""
    from scipy import ndimage

    mesh = from_manifold(block)
    n, lab = face_components(mesh.faces)
    if n < 2:
        return block, None, 0, []
    t = mesh.vertices[mesh.faces]
    vol = np.bincount(lab, weights=np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])) / 6.0, minlength=n)
    area = np.bincount(lab, weights=mesh.face_areas(), minlength=n)
    main = int(np.argmax(vol))
    kind = np.zeros(n, np.int8)  # 0 keep, 1 sliver, 2 wall
    kind[vol < 0.1 * h * area / 2] = 1  # mean thickness below a tenth of a voxel (or a void's skin)
    kind[main] = 0
    ph = ndimage.map_coordinates(phi_h, grid.world_to_index(mesh.vertices).T, order=1, mode="nearest")
    near = np.zeros(n, bool)
    np.maximum.at(near, lab, ph[mesh.faces].max(axis=1) > -2 * h)
    kind[(kind == 0) & near & (np.arange(n) != main)] = 2
    kind[(kind == 0) & ~near & (vol < crumb) & (np.arange(n) != main)] = 3

    # the faces of each body, grouped once: a body's mesh is cut from its own faces (a design
    # with a thousand small walls took minutes when each one was cut from the whole block)
    order = np.argsort(lab, kind="stable")
    start = np.concatenate([[0], np.cumsum(np.bincount(lab, minlength=n))])

    def sub_faces(f):
        used, f = np.unique(f, return_inverse=True)
        return TriMesh(mesh.vertices[used], f.reshape(-1, 3))

    slivers = int((kind == 1).sum())
    crumbs = [
        (mesh.vertices[np.unique(mesh.faces[order[start[b] : start[b + 1]]])].mean(axis=0), float(vol[b]))
        for b in np.flatnonzero(kind == 3)
    ]
    if not (kind == 2).any():
        kept = to_manifold(sub_faces(mesh.faces[kind[lab] == 0])) if slivers or crumbs else block
        return kept, None, slivers, crumbs
    walls = []
    for b in np.flatnonzero(kind == 2):
        w = sub_faces(mesh.faces[order[start[b] : start[b + 1]]])
        _, grad = trilinear(phi_h, grid, w.vertices)
        g = grad.mean(axis=0)
        g = g / max(np.linalg.norm(g), 1e-12)
        shift = (config.PIECE_OVERLAP + 0.3) * h  # into the shell, past the band the piece reaches beyond H
        w = to_manifold(w)
        walls.append(w + w.translate((shift * g).tolist()))
    mf = _manifold3d()
    return (
        to_manifold(sub_faces(mesh.faces[kind[lab] == 0])),
        mf.Manifold.batch_boolean(walls, mf.OpType.Add),
        slivers,
        crumbs,
    )


def _clean_cut(a, b, h):
    """a - b (kept as a function: the place to mend a degenerate cut, should one show)."""
    return a - b


def _finish(part, m, min_volume, mesh=None):
    """Set a part's manifold and its mesh (as a slicer reads it, meshes.slicer_mesh), the mesh
    without bodies below `min_volume` (reported); `mesh` when it was made already."""
    if mesh is None:
        mesh = slicer_mesh(m.simplify(config.PART_TOLERANCE))
    mesh, n, vol = drop_small_bodies(mesh, min_volume)
    if n:
        part.info["dropped_bodies"] = n
        part.info["dropped_volume_mm3"] = round(vol, 4)
    part.mesh, part.manifold = mesh, m
    return part


def _plugged(base_mesh, h):
    """The counts of a piece with its channels plugged (its base, as a slicer reads it) for the
    release proof's check (verify): without the bodies below CRUMB_VOXELS analysis voxels."""
    return counts(drop_small_bodies(base_mesh, config.CRUMB_VOXELS * h**3)[0])


def _piece_problems(base, piece, crumb, h):
    """Why a piece is not acceptable: not one closed manifold body, or (channels plugged) not a
    ball. Returns (problems, the piece's mesh as a slicer reads it, the counts of its base for
    verify (_plugged); None for both when it is empty)."""
    out = []
    if base.is_empty() or piece.is_empty():
        return ["empty"], None, None
    base_mesh = slicer_mesh(base)
    bm = drop_small_bodies(base_mesh, crumb)[0]
    c = counts(bm, welded=True)
    if c.bodies != 1:
        out.append(f"{c.bodies} bodies")
    if c.euler != 2:
        out.append(f"Euler characteristic {c.euler} with the channels plugged, not 2")
    pm = slicer_mesh(piece.simplify(config.PART_TOLERANCE))
    fc, fp = checks.part_problems(drop_small_bodies(pm, crumb)[0])
    out += fp
    return out, pm, _plugged(base_mesh, h)


def _exclusion(report, wall, h):
    """A function telling which points lie near a slit or a channel (left out of the fidelity)."""
    from scipy.spatial import cKDTree

    I = report["_internal"]
    c = I["cut_mesh"]
    mem = c.vertices[np.unique(c.faces[c.tags == TAG_MEMBRANE])] if len(c.faces) else np.zeros((0, 3))
    tree = cKDTree(mem) if len(mem) else None
    chans = [(c.start, c.direction, c.diameter / 2) for c in I["resin"]]

    def exclude(x):
        out = np.zeros(len(x), dtype=bool)
        if tree is not None:
            d, _ = tree.query(x, distance_upper_bound=wall + 2 * h)
            out |= np.isfinite(d)
        for a, u, r in chans:
            v = x - a
            t = v @ u
            perp = np.linalg.norm(v - t[:, None] * u, axis=1)
            out |= (perp < r + 2 * h) & (t > -r - 2 * h)
        return out

    return exclude


def verify(design, parts, report):
    """Every check of the parts (checks.py) and the measures reported with them.
    Returns (checks list, details dict)."""
    p = design.params
    g = design.grid
    h = g.voxel_size
    I = report["_internal"]
    meshes = {n: pt.mesh for n, pt in parts.items()}
    channels = report["channels"]
    obj = object_mesh(design)
    # the release proof on the pieces as built: channels plugged, one body, Euler 2; each channel
    # through a piece (a straight bore) takes 2 from it with them open
    plugged, bores_of = I["plugged"], {}
    for k in (1, 2):
        bores_of[f"silicone_{k}"] = max((plugged[k].euler - counts(parts[f"silicone_{k}"].mesh).euler) // 2, 0)
    # the walls and the fidelity (rays and point-triangle distances) on a thread of their own
    # beside the voxel checks, which leave a core idle while they read and write whole grids
    with ThreadPoolExecutor(1) as pool:
        later = pool.submit(
            _measures,
            parts,
            obj,
            [parts[f"silicone_{k}"].mesh for k in (1, 2)],
            g,
            _exclusion(report, p["membrane_wall"], h),
        )
        chk, det = checks.fabrication_checks(
            meshes,
            channels,
            obj,
            checks.check_voxel(h, p["pour_diameter"]),
            {n: pt.path for n, pt in parts.items()},
            bores_of,
        )
        det["walls"], det["fidelity"] = later.result()
    for k in (1, 2):
        c = plugged[k]
        det.setdefault(f"silicone_{k}", {})["euler_channels_plugged"] = c.euler
        chk.append(
            {
                "name": f"silicone_{k} with its channels plugged is one body with Euler characteristic 2",
                "ok": c.bodies == 1 and c.euler == 2,
                "detail": f"{c.bodies} body(ies), Euler characteristic {c.euler}",
            }
        )
    # the pieces, the object, the slits and the channels fill H
    H = I["H"]
    vH = H.volume()
    s = parts["silicone_1"].manifold.volume() + parts["silicone_2"].manifold.volume()
    M = I["M"] if I["M"] is not None else _cropped_manifold(design.object_sdf, design.grid, "mc")  # voxel path
    rest = (H ^ _union([M, I["resin_cut"]])).volume()
    gap = vH - s - rest  # the slits, and any gap between the pieces
    det["fill"] = {
        "hull_cm3": round(vH / 1000, 3),
        "silicone_cm3": round(s / 1000, 3),
        "object_channels_cm3": round(rest / 1000, 3),
        "slits_and_gaps_cm3": round(gap / 1000, 3),
        "unfilled_share": round(gap / vH, 5),
    }
    chk.append(
        {
            "name": "the silicone pieces, the object, the channels and the slits fill H",
            "ok": abs(gap) <= config.FILL_TOLERANCE * vH,
            "detail": f"the slits and any gaps are {gap / vH:+.3%} of H's {vH / 1000:.1f} cm^3",
        }
    )
    det["fidelity"]["paths"] = sorted({parts[f"silicone_{k}"].path for k in (1, 2)})
    return chk, det


def _measures(parts, obj, pieces, grid, exclude):
    """(walls, fidelity) of verify: each part's thickness (not the pins') and the distance from
    the input surface to the pieces."""
    walls = {}
    for name, pt in parts.items():
        if name.startswith("pin_"):
            continue
        th, pts = checks.thickness(pt.mesh, config.THICKNESS_SAMPLES)
        minimum = config.MIN_SILICONE_WALL if pt.material == "silicone" else config.MIN_PRINTED_WALL
        walls[name] = checks.wall_report(th, pts, minimum)
    return walls, checks.fidelity(obj, pieces, grid, exclude, config.FIDELITY_SAMPLES)


PRINTED_ORDER = ("shell_1", "shell_2", "metamold_1", "metamold_2", "metamold_1_plate", "metamold_2_plate")


def describe(design, parts, report, chk, det):
    """design.json's `parts` and `fabrication` (DESIGN.md, "The design folder")."""
    from vdbmold.parts.export import print_pose

    p = design.params
    out = {}
    for name, pt in parts.items():
        m = pt.mesh
        c = counts(m)
        bb = m.bounds()
        e = {
            "file": f"{name}.stl",
            "role": pt.role,
            "material": pt.material,
            "volume_cm3": round(c.volume / 1000, 3),
            "bbox_mm": [[round(x, 2) for x in bb[0]], [round(x, 2) for x in bb[1]]],
            "faces": int(len(m.faces)),
            "boolean": {"path": pt.path, "why": pt.why},
            "checks": c.to_dict(),
        }
        e.update(pt.info)
        if pt.material == "silicone":
            ml = c.volume / 1000
            e["silicone_ml"] = round(ml, 2)
            e["silicone_g"] = round(ml * p["silicone_density"], 1)
            k = int(name[-1])
            e["pour_up"] = list(design.pouring["silicone"][k - 1]["up"])
            e["pull_direction"] = list(design.parting.d1 if k == 1 else design.parting.d2)
            e.update(det.get(name, {}))
        else:
            placed, _, down = print_pose(m)
            size = np.ptp(placed.vertices, axis=0)
            e["print_file"] = "pins.3mf" if name.startswith("pin_") else f"{name}.3mf"
            e["print_volume_cm3"] = round(c.volume / 1000, 3)
            e["print_size_mm"] = [round(float(x), 1) for x in size]
            e["print_orientation"] = {
                "base_normal": [round(float(x), 4) for x in down],
                "note": "the part lies on this face of its own (outward normal, design frame)",
            }
        if name.startswith("shell_"):
            pull = report["pull"][name]
            e["pull_direction"] = pull["direction"]
            e["negative_draft_mm2"] = pull["negative_draft_mm2"]
            e["worst_draft_deg"] = pull["worst_draft_deg"]
        if name.startswith("metamold_"):
            k = int(name.split("_")[1])
            e["pull_direction"] = list(-np.asarray(design.parting.d1 if k == 1 else design.parting.d2, float))
            e["demould"] = (
                f"pull the channel pins, unbolt and lift shell {k} off, then peel silicone piece {k} off "
                "this metamold the way it will come off the cast: it opens along its slits and the "
                "membrane walls slide out"
            )
        if "walls" in det and name in det["walls"]:
            e["walls"] = det["walls"][name]
        out[name] = e
    obj_cm3 = (
        counts(object_mesh(design)).volume / 1000 if design.mesh.clean else design.solid_report["volume_mm3"] / 1000
    )
    channels_cm3 = (
        sum(np.pi * (c["diameter_mm"] / 2) ** 2 * c["length_mm"] for c in report["channels"] if c["part"] == "resin")
        / 1000
    )
    walls = det.get("walls", {})
    sil = [w for n, w in walls.items() if n.startswith("silicone") and w.get("thinnest_mm") is not None]
    prn = [w for n, w in walls.items() if not n.startswith("silicone") and w.get("thinnest_mm") is not None]
    thin_s = min(sil, key=lambda w: w["thinnest_mm"]) if sil else {}
    thin_p = min(prn, key=lambda w: w["thinnest_mm"]) if prn else {}
    fab = {
        "silicone_density_g_ml": p["silicone_density"],
        "resin_density_g_ml": p["resin_density"],
        "resin_ml": round(obj_cm3, 2),
        "resin_with_channels_ml": round(obj_cm3 + channels_cm3, 2),
        "resin_g": round(obj_cm3 * p["resin_density"], 1),
        "resin_up": list(design.pouring["resin"]["up"]),
        "pour_holes": [c for c in report["channels"] if c["kind"] == "pour hole"],
        "vents": [c for c in report["channels"] if c["kind"] == "vent"],
        "closure": {
            "kind": "bolts",
            "bolt_diameter_mm": p["bolt_diameter"],
            "flange_width_mm": p["flange_width"],
            "bolts": [f for f in report["fasteners"] if f["kind"] == "bolt"],
            "pins": [f for f in report["fasteners"] if f["kind"] == "pin"],
            "bolt_length_mm": round(2 * p["shell_thickness"] + 10, 1),
        },
        "shell_separation": report["shell_separation"],
        "prism": report["prism"],
        "registration": report["registration"],
        "membrane_wall_mm": p["membrane_wall"],
        "thinnest": {
            "silicone_mm": thin_s.get("thinnest_mm"),
            "silicone_at": thin_s.get("thinnest_at"),
            "silicone_p1_mm": thin_s.get("p1_mm"),
            "printed_mm": thin_p.get("thinnest_mm"),
            "printed_at": thin_p.get("thinnest_at"),
            "printed_p1_mm": thin_p.get("p1_mm"),
        },
        "fidelity": det.get("fidelity"),
        "fill": det.get("fill"),
        "overlaps_mm3": det.get("overlaps_mm3"),
        "containers": det.get("containers"),
        "assembly": det.get("assembly"),
        "checks": chk,
        "ok": all(c["ok"] for c in chk),
        "grid": report["fab_grid"],
    }
    return out, fab
