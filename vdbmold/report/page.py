"""The design report: OUT/report.html, one self-contained page, and OUT/INSTRUCTIONS.md.

`write(out)` reads a design folder (folder.DesignFolder: design.json, the grids, the meshes; never
the input mesh) and writes

- ``figures/*.png``: the pictures the folder does not have yet — the object with its parting line,
  each silicone piece alone with its slits and as poured, the cast as poured;
- ``INSTRUCTIONS.md``: the casting instructions (instructions.py), pictures linked from figures/;
- ``report.html``: the pictures (embedded as data URIs), the casting instructions, the release
  proof per piece, the metrics with their units, the parts, the time per stage, every effective
  parameter, and an interactive 3D view (three.js, inlined with the scene as a base64 GLB:
  viewer/). The page works offline from file:// and makes no network request.

Everything present is shown; what a later stage adds (the printable parts, design.json `parts` and
`fabrication`) is shown when it is there, and a "parts not built" note says so when it is not.
"""

from __future__ import annotations

import base64
import html
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from vdbmold.analysis.cut_mesh import TAG_MEMBRANE
from vdbmold.io.folder import DesignFolder, face_sides
from vdbmold.report import instructions, pictures, viewer

FIGURES = "figures"

#: Unit and meaning of each design parameter, for the parameter table (units everywhere).
PARAMETERS = {
    "silicone_thickness": ("mm", "minimum silicone thickness r: the outer boundary is the convex hull offset by r"),
    "shell_thickness": ("mm", "rigid shell wall"),
    "resolution": ("voxels", "voxels across the mold's longest side (unless voxel_size is given)"),
    "voxel_size": ("mm", "voxel size h (overrides resolution)"),
    "epsilon": ("mm^2", "escape cost density 1 / (d^2 + epsilon)"),
    "seam_zone": ("of the hull diagonal", "no escape targets this close to the seam of the hull split"),
    "directions": ("directions", "candidate parting and pouring directions on the sphere"),
    "tilt_deg": ("deg", "tilt alpha allowed while pouring (air-trap score)"),
    "max_hole": ("of the diagonal", "largest hole filled in the input mesh"),
    "flat_hole": ("rms / diameter", "a larger hole is still filled when it is this flat"),
    "debris": ("of the largest part", "solid parts smaller than this are dropped"),
    "samples": ("points", "surface samples for the visibility of parting directions"),
    "hull_split": ("", "how the outer boundary is split in two"),
    "escape_bias": ("", "start escape paths at 0 or at the offset bias lambda_w"),
    "escape_solver": ("", "escape distance solver"),
    "smoothing_iterations": ("iterations", "smoothing of the cut mesh C"),
    "membranes": ("", "additional membranes (false: the parting cut alone)"),
    "refine": (
        "x",
        "multiresolution: sides, loop test and release on a grid this many times coarser, the parting "
        "surface solved again on this grid in a band round it (1: off)",
    ),
    "size": ("mm", "the input was scaled so that its longest side is this long"),
    "units": ("", "the input file's units"),
}

#: The files of a design folder and what each is for (the README's "what you get" list).
FILES = {
    "report.html": "this report: open it in a browser (works offline)",
    "INSTRUCTIONS.md": "the casting instructions, as text",
    "design.json": "everything in numbers: directions, metrics, parts, timings, every parameter",
    "silicone_1.stl": "silicone piece 1 (the cast silicone, for checking; not printed)",
    "silicone_2.stl": "silicone piece 2",
    "shell_1.stl": "rigid shell half 1",
    "shell_2.stl": "rigid shell half 2",
    "metamold_1.stl": "metamold 1: with shell half 1, the container silicone piece 1 is poured into",
    "metamold_2.stl": "metamold 2",
    "metamold_1_plate.stl": "metamold 1 as a plate (less material)",
    "metamold_2_plate.stl": "metamold 2 as a plate",
    "shell_1.3mf": "shell half 1 placed on its flat base, for the slicer",
    "shell_2.3mf": "shell half 2, for the slicer",
    "metamold_1.3mf": "metamold 1, for the slicer",
    "metamold_2.3mf": "metamold 2, for the slicer",
    "assembly.glb": "every part in place (glTF), for a 3D viewer or Blender",
    "parts.png": "every part, exploded",
    "membranes.ply": "the cut mesh C: parting surface (face tag 1) and membranes (tag 2)",
    "parting.ply": "the parting surface alone",
    "object_sdf.vdb": "the object's signed distance (mm, negative inside), OpenVDB",
    "escape.vdb": "escape distance per silicone voxel, OpenVDB",
    "sides.vdb": "the silicone piece of each voxel (1 or 2), OpenVDB",
    "cuts.vdb": "the cut grid edges (parting and membranes), OpenVDB",
    "sides.png": "slices through the two silicone halves",
    "membranes.png": "the parting surface and membranes over the object",
    "pouring.png": "air traps of the resin pour and the trapped area over all directions",
}


# --- pictures ----------------------------------------------------------------------------------------


def _sizes(folder):
    ov = folder.object_mesh
    pts = ov[0] if ov is not None else np.zeros((2, 3))
    diag = float(np.linalg.norm(np.ptp(pts, axis=0))) or 100.0
    h = float(folder.get("grid", "voxel_size", default=diag / 100))
    return diag, max(0.6 * h, 0.004 * diag), max(1.5 * h, 0.014 * diag)


def _markers(folder, part, radius):
    holes, vents = instructions.openings(folder, part)
    hp = [h["position"] for h in holes if h.get("position") is not None]
    vp = [v["position"] for v in vents if v.get("position") is not None]
    empty = (np.zeros((0, 3)), np.zeros((0, 3), np.int64), (0, 0, 0))
    return (
        (*pictures.balls(hp, radius), (0.05, 0.05, 0.05)) if hp else empty,
        (*pictures.balls(vp, radius), (0.9, 0.1, 0.1)) if vp else empty,
    )


def make_figures(folder: DesignFolder, dest: Path) -> dict:
    """Render the report's own pictures into `dest`; returns {key: path relative to the folder}."""
    dest.mkdir(exist_ok=True)
    out = {}
    obj = folder.object_mesh
    if obj is None:
        return out
    diag, line_r, mark_r = _sizes(folder)
    grey = (*obj, pictures.OBJECT_RGB)
    d1 = folder.parting_direction(1)
    if d1 is not None:
        a, b = folder.parting_line()
        scene = pictures.combine(grey, (*pictures.tubes(a, b, line_r), pictures.LINE_RGB))
        s = pictures.side_view(d1)
        pictures.panels_figure(
            dest / "object_parting.png",
            [
                dict(mesh=scene, direction=s, up=d1, title="parting direction 1 up"),
                dict(mesh=scene, direction=-(d1 - 0.3 * s), up=-s, title="seen from side 1"),
                dict(mesh=scene, direction=d1 + 0.3 * s, up=-s, title="seen from side 2"),
            ],
            "the object with its parting line (red): where silicone pieces 1 and 2 meet",
        )
        out["object_parting"] = f"{FIGURES}/object_parting.png"
    c = folder.cut_mesh
    for k in (1, 2):
        pm = folder.piece_mesh(k)
        dk = folder.parting_direction(k)
        if pm is None or dk is None:
            continue
        pv, pf, src = pm
        rgb = pictures.PIECE_RGB[k]
        sa, sb = folder.slits(k)
        piece = pictures.combine((pv, pf, rgb), (*pictures.tubes(sa, sb, 1.5 * line_r), pictures.LINE_RGB))
        s = pictures.side_view(dk)
        panels = [
            dict(mesh=piece, direction=-dk + 0.3 * s, up=-s, title="outside"),
            dict(mesh=piece, direction=dk + 0.3 * s, up=-s, title="its parting face: slit rims red"),
        ]
        if c is not None and len(sa):
            mem = np.flatnonzero(c.tags == TAG_MEMBRANE)
            sides = face_sides(c.vertices[c.faces[mem]].mean(axis=1), *folder.sides)
            mf = c.faces[mem[sides == k]]
            if len(mf):
                slits = pictures.combine(grey, (c.vertices, mf, pictures.LINE_RGB))
                n = pictures.principal_normal(c.vertices, mf)  # see the slits face on, a little from the side
                view = -(n + 0.35 * pictures.side_view(n))
                panels.append(
                    dict(
                        mesh=slits,
                        direction=view,
                        up=pictures.side_view(n),
                        title="its slits (red), close up",
                        bounds=pictures.frame_bounds(
                            c.vertices[np.unique(mf)], view, pictures.side_view(n), 0.12 * diag
                        ),
                    )
                )
        up = folder.get("directions", "silicone", k - 1, "up")
        if up is not None:
            holes, vents = _markers(folder, f"silicone_{k}", mark_r)
            poured = pictures.combine((pv, pf, rgb), holes, vents)
            panels.append(
                dict(
                    mesh=poured,
                    direction=pictures.side_view(up),
                    up=up,
                    arrow="up while pouring",
                    title="as poured: pour hole black, vents red",
                )
            )
        what = f"silicone_{k}.stl" if src != "voxels" else "voxel surface: the parts are not built"
        pictures.panels_figure(dest / f"silicone_{k}.png", panels, f"silicone piece {k} ({what})")
        out[f"silicone_{k}"] = f"{FIGURES}/silicone_{k}.png"
    up = folder.get("directions", "resin", "up")
    if up is not None:
        holes, vents = _markers(folder, "resin", mark_r)
        cast = pictures.combine(grey, holes, vents)
        pictures.panels_figure(
            dest / "resin.png",
            [
                dict(
                    mesh=cast,
                    direction=pictures.side_view(up),
                    up=up,
                    arrow="up while pouring",
                    title="the cast as poured",
                ),
                dict(
                    mesh=cast,
                    direction=pictures.side_view(up, turn_deg=90),
                    up=up,
                    arrow="up while pouring",
                    title="walked a quarter round",
                ),
            ],
            "the resin pour: pour hole black, vents red (the air pockets of the cavity)",
        )
        out["resin"] = f"{FIGURES}/resin.png"
    pm = folder.get("pouring_maps", default={})
    if isinstance(pm, dict) and pm.get("directions"):
        maps = [
            (f"silicone piece {k}", sc, folder.get("directions", "silicone", k - 1, "up"))
            for k, sc in enumerate(pm.get("silicone") or [], 1)
        ]
        maps.append(("the resin", pm.get("resin"), folder.get("directions", "resin", "up")))
        maps = [m for m in maps if m[1] is not None and m[2] is not None and len(m[1]) == len(pm["directions"])]
        if maps:
            pictures.direction_maps_figure(
                dest / "direction_maps.png",
                pm["directions"],
                maps,
                pm.get("tilt_deg", folder.get("parameters", "tilt_deg", default=10.0)),
            )
            out["direction_maps"] = f"{FIGURES}/direction_maps.png"
    return out


# --- numbers -----------------------------------------------------------------------------------------


def _f(x, fmt="{:.1f}", unit=""):
    try:
        x = float(x)
    except (TypeError, ValueError):
        return "n/a"
    if not np.isfinite(x):
        return "n/a"
    return fmt.format(x) + (f" {unit}" if unit else "")


def euler_of(path):
    """(Euler characteristic V - E + F, bodies, closed) of a mesh file, vertices merged."""
    import trimesh

    m = trimesh.load(path, force="mesh")
    return int(m.euler_number), int(len(m.split(only_watertight=False))), bool(m.is_watertight)


def release_rows(folder):
    """Per silicone piece: Betti numbers of the voxel piece with its cuts, and the cast mesh's
    Euler characteristic where silicone_k.stl exists (a closed ball's surface has 2). Read once
    per folder (the summary and the release section both show them)."""
    cached = getattr(folder, "_release_rows", None)
    if cached is not None:
        return cached
    rows = []
    for p in folder.pieces():
        k = p.get("side")
        b = p.get("betti") or []
        row = {
            "piece": k,
            "betti": b,
            "ball": list(b) == [1, 0, 0],
            "euler_voxels": (b[0] - b[1] + b[2]) if len(b) == 3 else None,
            "volume_ml": _ml(p.get("volume")),
        }
        part = folder.parts.get(f"silicone_{k}", {})
        checks = part.get("checks") if isinstance(part.get("checks"), dict) else {}
        if folder.has(f"silicone_{k}.stl"):
            e, bodies, closed = euler_of(folder.path / f"silicone_{k}.stl")
            row["mesh"] = {
                "euler": e,
                "bodies": bodies,
                "closed": closed,
                "file": f"silicone_{k}.stl",
                "recorded_euler": checks.get("euler"),
                "bores": part.get("bores"),
                "euler_plugged": part.get("euler_channels_plugged"),
            }
        rows.append(row)
    folder._release_rows = rows
    return rows


def _ml(v):
    try:
        return float(v) / 1000.0
    except (TypeError, ValueError):
        return None


def metric_rows(folder, ins):
    """(quantity, value with unit, where it comes from) for the metrics table."""
    g = folder.get
    rows = []
    obj = folder.object_mesh
    area = None
    if obj is not None:
        tri = obj[0][obj[1]]
        area = float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum() / 2)
    hid = g("directions", "hidden_area_fraction")
    rows.append(
        (
            "surface hidden from both parting directions",
            _f(hid * 100 if hid is not None else None, "{:.1f}", "%")
            + (f" (about {hid * area / 100:.1f} cm^2 of {area / 100:.0f} cm^2)" if hid is not None and area else ""),
            "parting stage",
        )
    )
    bs = g("directions", "best_single", "hidden_area_fraction")
    if bs is not None:
        rows.append(("hidden from the best single direction", _f(bs * 100, "{:.1f}", "%"), "parting stage"))
    rows.append(("parting surface area", _f(_div(g("metrics", "parting_area"), 100), "{:.1f}", "cm^2"), "cut mesh C"))
    rows.append(("membrane area", _f(_div(g("metrics", "membrane_area"), 100), "{:.1f}", "cm^2"), "cut mesh C"))
    rows.append(("membranes", f"{g('metrics', 'membrane_count', default='n/a')} patch(es)", "cut mesh C"))
    fx = ins.facts
    for k in (1, 2):
        s = fx["silicone"][k]
        rows.append(
            (
                f"silicone piece {k}",
                _f(s["ml"], "{:.0f}", "ml") + f" = {_f(s['g'], '{:.0f}', 'g')} at {fx['density_g_ml']:.2f} g/ml",
                s["source"] or "n/a",
            )
        )
    rows.append(("density of the silicone", f"{fx['density_g_ml']:.2f} g/ml", fx["density_source"]))
    rows.append(("resin (the cast)", _f(fx["resin_ml"], "{:.0f}", "ml"), fx["resin_source"] or "n/a"))
    for k in (1, 2):
        rows.append(
            (
                f"trapped area pouring silicone {k}",
                _f(g("directions", "silicone", k - 1, "score"), "{:.0f}", "mm^2"),
                "pouring stage",
            )
        )
    rows.append(
        (
            "trapped area pouring the resin (before vents)",
            _f(g("directions", "resin", "score"), "{:.0f}", "mm^2"),
            "pouring stage",
        )
    )
    nvents = len([v for v in g("vents", default=[]) or [] if isinstance(v, dict) and v.get("kind") == "vent"])
    rows.append(("vents", f"{nvents}", "pouring stage"))
    for r in ins.prints:
        rows.append((f"print volume of {r['part']}", _f(r["print_volume_cm3"], "{:.0f}", "cm^3"), "parts"))
    if not ins.prints:
        rows.append(("print volume per part", "parts not built", "fabrication stage"))
    th = folder.fabrication.get("thinnest") if isinstance(folder.fabrication.get("thinnest"), dict) else None
    if th:
        for key, what in (("silicone", "thinnest silicone"), ("printed", "thinnest printed wall")):
            at = th.get(f"{key}_at")
            rows.append(
                (
                    what,
                    _f(th.get(f"{key}_mm"), "{:.1f}", "mm") + (f" at {instructions.pos(at)}" if at is not None else ""),
                    "fabrication",
                )
            )
    else:
        rows.append(("thinnest walls", "parts not built", "fabrication stage"))
    fi = folder.fabrication.get("fidelity") if isinstance(folder.fabrication.get("fidelity"), dict) else None
    rows.append(
        (
            "fidelity of the cavity (distance to the object)",
            f"max {_f(fi.get('max_mm'), '{:.2f}', 'mm')}, mean {_f(fi.get('mean_mm'), '{:.2f}', 'mm')}"
            if fi
            else "parts not built",
            "fabrication" if fi else "fabrication stage",
        )
    )
    rows.append(
        (
            "voxel size",
            _f(g("grid", "voxel_size"), "{:.3g}", "mm"),
            "grid " + "x".join(str(n) for n in g("grid", "shape", default=[])),
        )
    )
    rows.append(("silicone voxels", f"{g('hull', 'omega_voxels', default='n/a')}", "hull stage"))
    rows.append(("peak memory", _f(g("peak_memory_mb"), "{:.0f}", "MB"), "design run"))
    return rows


def _div(x, d):
    try:
        return float(x) / d
    except (TypeError, ValueError):
        return None


# --- HTML ---------------------------------------------------------------------------------------------

E = html.escape

CSS = """
body{font:15px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;color:#222;margin:0;background:#fafafa}
main{max-width:1120px;margin:0 auto;padding:12px 22px 60px;background:#fff}
h1{font-size:26px;margin:10px 0 2px}h2{border-bottom:2px solid #e5e5e5;padding-bottom:3px;margin-top:38px}
h3{margin:22px 0 6px}.sub{color:#666;margin:0 0 12px}
nav a{margin-right:14px}table{border-collapse:collapse;margin:8px 0 14px;font-size:14px}
td,th{border:1px solid #ddd;padding:4px 8px;text-align:left;vertical-align:top}th{background:#f3f3f3}
td.num{text-align:right;white-space:nowrap}img{max-width:100%;height:auto;border:1px solid #eee}
.note{background:#fff7e0;border-left:4px solid #e0a800;padding:8px 12px;margin:10px 0}
.ok{color:#17803a;font-weight:600}.bad{color:#c0182b;font-weight:600}
.summary{display:flex;flex-wrap:wrap;gap:10px;margin:12px 0}
.summary div{background:#f4f6fa;border-radius:6px;padding:8px 12px;min-width:150px}
.summary b{display:block;font-size:19px}
ol.steps>li{margin:0 0 18px}ol.steps>li>b{font-size:16px}ol.steps img{display:block;margin-top:6px}
#viewer{border:1px solid #ddd;border-radius:6px;padding:2px}#viewer canvas{display:block;cursor:grab}
#viewer .bar{padding:6px 8px;display:flex;flex-wrap:wrap;gap:14px;align-items:center;font-size:14px}
#viewer .parts label{margin-right:10px;white-space:nowrap}.swatch{display:inline-block;width:11px;height:11px;
border-radius:2px;margin-left:3px;vertical-align:middle}
figure{margin:8px 0 20px}figcaption{color:#555;font-size:14px}code{background:#f3f3f3;padding:0 3px}
"""


def _img(folder, rel, alt):
    p = folder.path / rel
    data = base64.b64encode(p.read_bytes()).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{E(alt)}">'


def _figure(folder, rel, caption):
    if rel is None or not (folder.path / rel).is_file():
        return ""
    return f"<figure>{_img(folder, rel, caption)}<figcaption>{E(caption)}</figcaption></figure>"


def _table(head, rows, num=()):
    out = ["<table><tr>" + "".join(f"<th>{E(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        out.append(
            "<tr>"
            + "".join(f'<td class="num">{c}</td>' if i in num else f"<td>{c}</td>" for i, c in enumerate(r))
            + "</tr>"
        )
    return "".join(out) + "</table>"


def _yes(b):
    return '<span class="ok">yes</span>' if b else '<span class="bad">no</span>'


def _parts_section(folder):
    parts = folder.parts
    if not parts:
        return (
            '<p class="note">Parts not built: this design folder has the analysis (parting, membranes, '
            "pouring) but not the printable parts yet (shells, metamolds, silicone pieces as meshes). They "
            "appear here, with their volumes, checks and boolean paths, once the fabrication stage has made "
            "them.</p>"
        )
    rows = []
    for name, p in parts.items():
        b = p.get("boolean") if isinstance(p.get("boolean"), dict) else {}
        ch = p.get("checks") if isinstance(p.get("checks"), dict) else {}
        checks = (
            ", ".join(f"{k} {('yes' if v else 'NO') if isinstance(v, bool) else v}" for k, v in ch.items())
            if ch
            else "n/a"
        )
        pull = p.get("pull_direction")
        rows.append(
            [
                f"<code>{E(name)}</code>",
                E(str(p.get("role", ""))),
                E(str(p.get("file", ""))),
                E(str(p.get("material", ""))),
                _f(p.get("volume_cm3"), "{:.1f}", "cm^3"),
                _f(p.get("print_volume_cm3"), "{:.1f}", "cm^3") if p.get("print_volume_cm3") is not None else "-",
                E(f"{b.get('path', 'n/a')}" + (f": {b['why']}" if b.get("why") else "")),
                E(checks),
                E(instructions.vec(pull)) if pull is not None else "-",
                _f(p.get("negative_draft_mm2"), "{:.0f}", "mm^2") if p.get("negative_draft_mm2") is not None else "-",
            ]
        )
    out = _table(
        [
            "part",
            "role",
            "file",
            "material",
            "volume",
            "print volume",
            "boolean path",
            "checks",
            "pull direction",
            "negative draft",
        ],
        rows,
        num=(4, 5, 9),
    )
    fchecks = folder.fabrication.get("checks")
    if isinstance(fchecks, list) and fchecks:
        out += "<h3>Fabrication checks</h3>" + _table(
            ["check", "ok", "detail"],
            [
                [E(str(c.get("name", ""))), _yes(c.get("ok")), E(str(c.get("detail", "")))]
                for c in fchecks
                if isinstance(c, dict)
            ],
        )
    return out


def _release_section(folder):
    rows = []
    for r in release_rows(folder):
        m = r.get("mesh")
        mesh = (
            f"{m['file']}: Euler characteristic {m['euler']} (a ball's surface: 2), {m['bodies']} body(ies), "
            f"{'closed' if m['closed'] else 'NOT closed'}"
            # each channel bored through the piece is a handle of the mesh, not of the cast
            + (
                f"; with its {m['bores']} channel bore(s) plugged, {m['euler_plugged']}"
                if m.get("bores") and m.get("euler_plugged") is not None
                else ""
            )
            + (f"; design.json records {m['recorded_euler']}" if m.get("recorded_euler") is not None else "")
            if m
            else "the cast mesh is not built yet (parts not built)"
        )
        b = r["betti"]
        rows.append(
            [
                f"silicone piece {r['piece']}",
                E(str(tuple(b))),
                _yes(r["ball"]),
                str(r["euler_voxels"]) if r["euler_voxels"] is not None else "n/a",
                _f(r["volume_ml"], "{:.0f}", "ml"),
                E(mesh),
            ]
        )
    out = (
        "<p>A silicone piece comes off the cast when it is a topological ball: one component, no tunnel, no "
        "cavity, Betti numbers (1, 0, 0), so Euler characteristic b0 - b1 + b2 = 1 for the solid and 2 for its "
        "surface. The voxel check counts the membranes as cuts.</p>"
    )
    out += _table(
        [
            "piece",
            "Betti numbers (b0, b1, b2)",
            "a ball",
            "Euler characteristic (voxels, with cuts)",
            "volume",
            "cast mesh",
        ],
        rows,
        num=(3, 4),
    )
    steps = folder.get("release", "steps", default=[]) or []
    if steps:
        srows = []
        for st in steps:
            if not isinstance(st, dict):
                continue
            cuts = st.get("cuts") or []
            srows.append(
                [
                    E(str(st.get("step", ""))),
                    E(str(st.get("betti", ""))),
                    E(str(st.get("tunnels_closed") if st.get("tunnels_closed") is not None else "-")),
                    E(f"{len(cuts)} cut(s), {sum(c.get('area_mm2', 0) for c in cuts) / 100:.1f} cm^2") if cuts else "-",
                ]
            )
        out += "<h3>Release steps</h3>" + _table(["step", "Betti numbers per piece", "tunnels closed", "cuts"], srows)
    return out


def _steps_html(folder, ins):
    out = []
    if ins.prints:
        out.append("<h3>What to print</h3>")
        out.append(
            _table(
                ["file", "part", "material", "orientation", "print volume"],
                [
                    [
                        f"<code>{E(r['file'])}</code>",
                        E(r["role"]),
                        E(r["material"]),
                        E(r["orientation"]),
                        _f(r["print_volume_cm3"], "{:.0f}", "cm^3") if r["print_volume_cm3"] else "-",
                    ]
                    for r in ins.prints
                ],
                num=(4,),
            )
        )
    else:
        out.append(
            '<p class="note">Parts not built: there is nothing to print in this folder yet. The steps below '
            "are the whole process; the files, pull directions and closure fill in with the parts.</p>"
        )
    out.append('<ol class="steps">')
    for s in ins.steps:
        out.append(
            f"<li><b>{E(s.title)}.</b><ul>"
            + "".join(f"<li>{E(x)}</li>" for x in s.items)
            + "</ul>"
            + (_figure(folder, s.figure, s.caption) if s.figure else "")
            + "</li>"
        )
    out.append("</ol>")
    return "".join(out)


def _params_section(folder):
    p = folder.get("parameters", default={})
    rows = []
    for k, v in p.items():
        unit, what = PARAMETERS.get(k, ("", ""))
        val = "null (not set)" if v is None else (str(v).lower() if isinstance(v, bool) else str(v))
        rows.append([f"<code>{E(k)}</code>", E(val), E(unit), E(what)])
    return (
        "<p>Every effective value of this design; <code>vdbmold design MESH --config design.json</code> "
        "reads them back and makes the same design.</p>" + _table(["parameter", "value", "unit", "meaning"], rows)
    )


#: metric rows that measure the run, not the design (marked as such: the determinism test skips them)
RUN_METRICS = ("peak memory",)


def _run(text: str) -> str:
    """A figure of this run (seconds, memory), not of the design: marked, so that two runs of the
    same design compare equal without it (tests/test_determinism.py)."""
    return f'<span class="run">{text}</span>'


def _timings_section(folder):
    t = folder.get("timings", default={}) or {}
    rows = [[E(k), _run(_f(v, "{:.2f}", "s"))] for k, v in t.items()]
    total = sum(float(v) for v in t.values() if isinstance(v, (int, float)))
    rows.append(["<b>total</b>", f"<b>{_run(f'{total:.1f} s')}</b>"])
    sub = folder.get("parts_timings", default={}) or {}
    text = ""
    if sub:
        text = (
            "<p>Of the parts stage: "
            + ", ".join(f"{E(k)} {_run(_f(v, '{:.2f}', 's'))}" for k, v in sub.items())
            + ".</p>"
        )
    return (
        _table(["stage", "time"], rows, num=(1,))
        + text
        + f"<p>Peak memory {_run(_f(folder.get('peak_memory_mb'), '{:.0f}', 'MB'))}.</p>"
    )


def _files_section(folder):
    rows = []
    for f in sorted(p.name for p in folder.path.iterdir() if p.is_file()):
        size = (folder.path / f).stat().st_size
        rows.append(
            [
                f"<code>{E(f)}</code>",
                E(FILES.get(f, "")),
                "-" if f == "report.html" else f"{size / 1e6:.2f} MB" if size > 1e5 else f"{size / 1e3:.0f} kB",
            ]
        )
    if (folder.path / FIGURES).is_dir():
        rows.append([f"<code>{FIGURES}/</code>", "the pictures of this report and of INSTRUCTIONS.md", ""])
    return _table(["file", "what it is", "size"], rows, num=(2,))


def _summary(folder, ins):
    pieces = release_rows(folder)
    balls = pieces and all(r["ball"] for r in pieces)
    fx = ins.facts
    cells = [
        (
            "release",
            (
                '<span class="ok">both pieces are balls</span>'
                if balls
                else '<span class="bad">a piece is NOT a ball</span>'
            )
            if pieces
            else "n/a",
        ),
        (
            "membranes",
            f"{folder.get('metrics', 'membrane_count', default='n/a')} patch(es), "
            f"{_f(_div(folder.get('metrics', 'membrane_area'), 100), '{:.1f}', 'cm^2')}",
        ),
    ]
    for k in (1, 2):
        s = fx["silicone"][k]
        cells.append((f"silicone {k}", f"{_f(s['ml'], '{:.0f}', 'ml')}, {_f(s['g'], '{:.0f}', 'g')}"))
    cells.append(("resin", _f(fx["resin_ml"], "{:.0f}", "ml")))
    cells.append(("parts", "built" if folder.parts_built else '<span class="bad">not built</span>'))
    t = folder.get("timings", default={}) or {}
    cells.append(("design time", _run(f"{sum(float(v) for v in t.values() if isinstance(v, (int, float))):.1f} s")))
    return '<div class="summary">' + "".join(f"<div>{E(k)}<b>{v}</b></div>" for k, v in cells) + "</div>"


def _viewer_section(glb: bytes, source: str):
    data = base64.b64encode(glb).decode("ascii")
    three = viewer.asset("three-bundle.min.js").replace("</script", "<\\/script")
    code = viewer.asset("viewer.js").replace("</script", "<\\/script")
    return (
        f"<p>Drag to rotate, scroll to zoom, right-drag to pan. Showing {E(source)}. All lengths in mm.</p>"
        '<div id="viewer"><canvas width="800" height="480"></canvas><div class="bar">'
        '<span class="parts"></span>'
        '<label>explode <input class="explode" type="range" min="0" max="1" step="0.01" value="0.3"></label>'
        '<button class="reset" type="button">reset view</button><span class="status">loading the 3D view...</span>'
        "</div></div>"
        f'<script type="application/octet-stream" id="vdbmold-glb">{data}</script>'
        f"<script>{three}</script><script>{code}</script>"
    )


def render_html(folder: DesignFolder, figures: dict, ins, glb: bytes, source: str) -> str:
    g = folder.get
    inp = g("input", default={}) or {}
    title = f"vdbmold design report: {folder.name}"
    sub = (
        f"vdbmold {E(str(g('vdbmold', default='?')))}, OpenVDB {E(str(g('openvdb', default='?')))}; input "
        f"{E(str(inp.get('path', '?')))} ({inp.get('triangles', '?')} triangles, "
        f"{'closed' if inp.get('closed') else 'not closed'}, genus {inp.get('genus', '?')}); "
        f"voxel size {_f(g('grid', 'voxel_size'), '{:.3g}', 'mm')}. Lengths in mm, areas in cm^2 or mm^2, "
        "volumes in ml = cm^3, masses in g, times in s."
    )
    d = g("directions", default={}) or {}
    dirs = []
    for k in (1, 2):
        v = folder.parting_direction(k)
        if v is not None:
            dirs.append(
                [
                    f"parting direction {k} (silicone piece {k} comes off the object this way)",
                    E(instructions.vec(v)),
                    E(instructions.direction_words(v, up=False)),
                ]
            )
    for k, s in enumerate(d.get("silicone") or [], 1):
        dirs.append(
            [
                f"silicone {k} poured with up",
                E(instructions.vec(s.get("up"))),
                E(instructions.direction_words(s.get("up"))),
            ]
        )
    if d.get("resin"):
        dirs.append(
            [
                "resin poured with up",
                E(instructions.vec(d["resin"]["up"])),
                E(instructions.direction_words(d["resin"]["up"])),
            ]
        )
    notes = "".join(f'<p class="note">{E(n)}</p>' for n in (g("notes", default=[]) or []))
    pics = [
        _figure(folder, figures.get("object_parting"), "The object with its parting line (red)."),
        _figure(
            folder,
            "membranes.png" if folder.has("membranes.png") else None,
            "The membranes over the object: parting surface orange, membranes red.",
        ),
        _figure(folder, "parts.png" if folder.has("parts.png") else None, "Every part, exploded.")
        or '<p class="note">Exploded view of the parts: parts not built.</p>',
        _figure(folder, figures.get("silicone_1"), "Silicone piece 1 alone, with its slits, and as poured."),
        _figure(folder, figures.get("silicone_2"), "Silicone piece 2 alone, with its slits, and as poured."),
        _figure(
            folder,
            "sides.png" if folder.has("sides.png") else None,
            "The two silicone pieces on three slices: orange piece 1, blue piece 2, grey the object.",
        ),
        _figure(
            folder,
            "pouring.png" if folder.has("pouring.png") else None,
            "Air traps: the pockets of the cavity with the resin's up direction (left) and the trapped area "
            "for every direction (right, mm^2).",
        ),
        _figure(
            folder,
            figures.get("direction_maps"),
            "Direction maps: the air trapped (mm^2) with each up direction, for each silicone piece and the "
            "resin; the star is the direction chosen.",
        ),
        _figure(folder, figures.get("resin"), "The resin pour: pour hole and vents."),
    ]
    sections = [
        ("view", "3D view", _viewer_section(glb, source)),
        ("instructions", "Casting instructions", _steps_html(folder, ins)),
        ("pictures", "Pictures", "".join(pics)),
        ("directions", "Directions", _table(["what", "unit vector (model axes)", "in words"], dirs)),
        ("release", "Release proof", _release_section(folder)),
        (
            "metrics",
            "Metrics",
            _table(
                ["quantity", "value", "from"],
                [[E(a), _run(E(b)) if a in RUN_METRICS else E(b), E(c)] for a, b, c in metric_rows(folder, ins)],
            ),
        ),
        ("parts", "Parts", _parts_section(folder)),
        ("timings", "Time per stage", _timings_section(folder)),
        ("parameters", "Parameters", _params_section(folder)),
        ("files", "Files", _files_section(folder)),
    ]
    nav = "<nav>" + "".join(f'<a href="#{k}">{E(t)}</a>' for k, t, _ in sections) + "</nav>"
    body = "".join(f'<h2 id="{k}">{E(t)}</h2>{s}' for k, t, s in sections)
    foot = (
        f'<p class="sub">3D view: three.js r{viewer.THREE_VERSION.split(".")[1]} ({E(viewer.THREE_SOURCE)}), '
        "MIT licence, Copyright 2010-2026 three.js authors. Made by <code>vdbmold report</code> from the files of "
        "this folder.</p>"
    )
    return (
        f'<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{E(title)}</title>'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        # nothing may be fetched: a page that tried would be blocked here, and the report's test would see it
        '<meta http-equiv="Content-Security-Policy" content="default-src \'none\'; img-src data:; '
        "style-src 'unsafe-inline'; script-src 'unsafe-inline'\">"
        f'<style>{CSS}</style></head><body><main><h1>{E(title)}</h1><p class="sub">{sub}</p>'
        f"{_summary(folder, ins)}{notes}{nav}{body}{foot}</main></body></html>\n"
    )


def _write_atomic(path: Path, data) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write(out) -> dict:
    """Write figures/, INSTRUCTIONS.md and report.html into the design folder `out`.

    Returns {"report": path, "instructions": path, "figures": [paths], "seconds": float, "bytes": int}.
    Raises InputError when `out` is not a design folder.
    """
    t0 = time.perf_counter()
    folder = DesignFolder(out)
    figures = make_figures(folder, folder.path / FIGURES)
    ins = instructions.build(folder, figures)
    _write_atomic(folder.path / "INSTRUCTIONS.md", instructions.markdown(folder, ins))
    glb, source = viewer.design_scene(folder)
    page = render_html(folder, figures, ins, glb, source)
    _write_atomic(folder.path / "report.html", page)
    return {
        "report": folder.path / "report.html",
        "instructions": folder.path / "INSTRUCTIONS.md",
        "figures": [folder.path / f for f in figures.values()],
        "seconds": time.perf_counter() - t0,
        "bytes": len(page.encode("utf-8")),
    }
