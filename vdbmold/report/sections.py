"""The sections of the report page, each as HTML: the casting steps, the pictures, the
directions, the bodies and the gaps between them, the release proof, the metrics, the parts, the
time per stage, the parameters and the files of the folder, and the 3D view; the summary at the
top of the page.

Every number carries its unit; a figure of the run (seconds, memory) rather than of the design is
marked (`_run`), so that two runs of the same design compare equal without it.
"""

from __future__ import annotations

import base64
import html

from vdbmold import params
from vdbmold.report import instructions, shopping, viewer
from vdbmold.report.design_folder import DesignFolder
from vdbmold.report.figures import FIGURES
from vdbmold.report.instructions import Instructions
from vdbmold.report.numbers import RUN_METRICS, divided, metric_rows, release_rows, with_unit

E = html.escape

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
                with_unit(p.get("volume_cm3"), "{:.1f}", "cm^3"),
                with_unit(p.get("print_volume_cm3"), "{:.1f}", "cm^3")
                if p.get("print_volume_cm3") is not None
                else "-",
                E(f"{b.get('path', 'n/a')}" + (f": {b['why']}" if b.get("why") else "")),
                E(checks),
                E(instructions.vec(pull)) if pull is not None else "-",
                with_unit(p.get("negative_draft_mm2"), "{:.0f}", "mm^2")
                if p.get("negative_draft_mm2") is not None
                else "-",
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
                with_unit(r["volume_ml"], "{:.0f}", "ml"),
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
                ["file", "part", "material", "orientation", "print volume", "print time", "filament"],
                [
                    [
                        f"<code>{E(r['file'])}</code>",
                        E(r["role"]),
                        E(r["material"]),
                        E(r["orientation"]),
                        with_unit(r["print_volume_cm3"], "{:.0f}", "cm^3") if r["print_volume_cm3"] else "-",
                        E(r.get("print_time") or "-"),
                        E(r.get("filament") or "-"),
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
    if ins.shopping:
        out.append("<h3>What to buy</h3><ul>" + "".join(f"<li>{E(x)}</li>" for x in ins.shopping) + "</ul>")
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


def _run(text: str) -> str:
    """A figure of this run (seconds, memory), not of the design: marked, so that two runs of the
    same design compare equal without it (tests/test_determinism.py)."""
    return f'<span class="run">{text}</span>'


def _timings_section(folder):
    t = folder.get("timings", default={}) or {}
    rows = [[E(k), _run(with_unit(v, "{:.2f}", "s"))] for k, v in t.items()]
    total = sum(float(v) for v in t.values() if isinstance(v, (int, float)))
    rows.append(["<b>total</b>", f"<b>{_run(f'{total:.1f} s')}</b>"])
    sub = folder.get("parts_timings", default={}) or {}
    text = ""
    if sub:
        text = (
            "<p>Of the parts stage: "
            + ", ".join(f"{E(k)} {_run(with_unit(v, '{:.2f}', 's'))}" for k, v in sub.items())
            + ".</p>"
        )
    return (
        _table(["stage", "time"], rows, num=(1,))
        + text
        + f"<p>Peak memory {_run(with_unit(folder.get('peak_memory_mb'), '{:.0f}', 'MB'))}.</p>"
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


def summary(folder: DesignFolder, ins: Instructions) -> str:
    """The boxes at the top of the page: release, membranes, silicone and resin, parts, time."""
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
            f"{with_unit(divided(folder.get('metrics', 'membrane_area'), 100), '{:.1f}', 'cm^2')}",
        ),
    ]
    for k in (1, 2):
        s = fx["silicone"][k]
        cells.append((f"silicone {k}", f"{with_unit(s['ml'], '{:.0f}', 'ml')}, {with_unit(s['g'], '{:.0f}', 'g')}"))
    cells.append(("resin", with_unit(fx["resin_ml"], "{:.0f}", "ml")))
    cost = fx["materials"]["cost"]
    if cost.get("mold") is not None or cost.get("cast_resin") is not None:
        cells.append(
            (
                "cost",
                f"mold {shopping.money(cost.get('mold'))}, cast {shopping.money(cost.get('cast_resin'))}",
            )
        )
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


def parameter_rows(parameters: dict) -> list[list[str]]:
    """The report's parameter table: per effective value its name, value, unit and meaning (the
    unit and meaning from the parameter table, params.PARAMETERS)."""
    rows = []
    for k, v in parameters.items():
        unit, what = params.describe(k)
        val = "null (not set)" if v is None else (str(v).lower() if isinstance(v, bool) else str(v))
        spec = params.table().get(k)
        if spec is not None and spec.kind == "ratio" and isinstance(v, list):
            val = params.ratio_text(v)
        elif isinstance(v, (list, tuple)) and v and all(isinstance(x, (int, float)) for x in v):
            val = " x ".join(f"{x:g}" for x in v)  # the bed: 250 x 210 x 220
        rows.append([k, val, unit, what])
    return rows


def _params_section(folder: DesignFolder) -> str:
    rows = [
        [f"<code>{E(k)}</code>", E(v), E(u), E(w)]
        for k, v, u, w in parameter_rows(folder.get("parameters", default={}))
    ]
    return (
        "<p>Every effective value of this design; <code>vdbmold design MESH --config design.json</code> "
        "reads them back and makes the same design.</p>" + _table(["parameter", "value", "unit", "meaning"], rows)
    )


def _directions_section(folder):
    d = folder.get("directions", default={}) or {}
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
    return _table(["what", "unit vector (model axes)", "in words"], dirs)


def _pictures_section(folder, figures):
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
    return "".join(pics)


def _gaps_section(folder: DesignFolder) -> str:
    """The bodies of the input and the gaps between them, measured before the grid (design.json's
    input.gaps): the narrowest, what --gaps fuse bridged, the finer voxel a gap made the grid take,
    and the slots inside one body."""
    g = (folder.doc.get("input") or {}).get("gaps")
    if not g:
        return "<p>Not measured (a design folder written before the gaps were).</p>"
    if not g.get("measured"):
        return f"<p>Not measured: {E(g.get('why', ''))}.</p>"
    ms = g["min_silicone_mm"]
    out = [
        f"<p>{g['bodies']} bod{'y' if g['bodies'] == 1 else 'ies'} ({g['parts']} connected parts), measured on the "
        f"input's triangles before the grid; silicone thinner than {ms:g} mm (--min-silicone) cannot be cast or "
        "demolded, and a gap needs about three voxels.</p>"
    ]

    def at(x):
        return f"({x[0]:.1f}, {x[1]:.1f}, {x[2]:.1f})"

    bridged = g.get("bridged") or []
    if bridged:
        filled = g.get("pockets_filled") or {}
        out.append(
            f"<p><b>--gaps fuse</b> bridged {len(bridged)} gap(s) thinner than {ms:g} mm, "
            f"{g['bridged_area_mm2'] / 100:.2f} cm² in all"
            + (
                f", and filled {filled['pockets']} pocket(s) they closed off ({filled['volume_mm3'] / 1000:.1f} cm³)"
                if filled.get("pockets")
                else ""
            )
            + f": those bodies cast as one piece, and the cast parts will not move (before: {g['before']['bodies']} bodies).</p>"
        )
        rows = [
            [
                E(f"{b['bodies'][0]} and {b['bodies'][1]}"),
                f"{b['gap_mm']:.2f}",
                at(b["at_mm"]),
                f"{b['area_mm2'] / 100:.2f}",
                str(b["bridges"]),
            ]
            for b in bridged
        ]
        out.append(_table(["bodies", "gap (mm)", "at (mm)", "bridged (cm²)", "bridges"], rows, num=(1, 3, 4)))
    between = g.get("between_bodies") or []
    if between:
        rows = [
            [E(f"{b['bodies'][0]} and {b['bodies'][1]}"), f"{b['gap_mm']:.2f}", at(b["at_mm"])] for b in between[:10]
        ]
        out.append(f"<p>The narrowest gaps between bodies (closer than {g['reach_mm']:.3g} mm):</p>")
        out.append(_table(["bodies", "gap (mm)", "at (mm)"], rows, num=(1,)))
    elif g["bodies"] > 1:
        out.append(f"<p>No two bodies are closer than {g['reach_mm']:.3g} mm.</p>")
    v = g.get("voxel")
    if v:
        out.append(
            f"<p>The narrowest gap, {v['gap']['gap_mm']:.2f} mm, needs voxels of {v['voxel_size_mm']:g} mm (three "
            f"across it): the grid took them instead of {v['instead_of_mm']:.3g} mm.</p>"
        )
    slots = g.get("slots") or []
    if slots:
        rows = [[str(x["body"]), f"{x['width_mm']:.2f}", at(x["at_mm"])] for x in slots]
        out.append(
            "<p>Narrow slots inside one body (reported, not refused: where the grid closes one, the cast has it filled):</p>"
        )
        out.append(_table(["body", "width (mm)", "at (mm)"], rows, num=(1,)))
    return "".join(out)


def _metrics_section(folder, ins):
    return _table(
        ["quantity", "value", "from"],
        [[E(a), _run(E(b)) if a in RUN_METRICS else E(b), E(c)] for a, b, c in metric_rows(folder, ins)],
    )


def page_sections(
    folder: DesignFolder, figures: dict, ins: Instructions, glb: bytes, source: str
) -> list[tuple[str, str, str]]:
    """The page's sections in order, each (anchor, title, HTML): `figures` the report's own
    pictures (figures.make_figures), `ins` the casting instructions, `glb` the 3D view's scene
    and `source` what it shows, in words."""
    return [
        ("view", "3D view", _viewer_section(glb, source)),
        ("instructions", "Casting instructions", _steps_html(folder, ins)),
        ("pictures", "Pictures", _pictures_section(folder, figures)),
        ("directions", "Directions", _directions_section(folder)),
        ("gaps", "Bodies and gaps", _gaps_section(folder)),
        ("release", "Release proof", _release_section(folder)),
        ("metrics", "Metrics", _metrics_section(folder, ins)),
        ("parts", "Parts", _parts_section(folder)),
        ("timings", "Time per stage", _timings_section(folder)),
        ("parameters", "Parameters", _params_section(folder)),
        ("files", "Files", _files_section(folder)),
    ]
