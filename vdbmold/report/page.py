"""The design report: OUT/report.html, one self-contained page, and OUT/INSTRUCTIONS.md.

`write(out)` reads a design folder (report.design_folder.DesignFolder: design.json, the grids, the meshes; never
the input mesh) and writes

- ``figures/*.png``: the pictures the folder does not have yet (report.figures) — the object with
  its parting line, each silicone piece alone with its slits and as poured, the cast as poured;
- ``INSTRUCTIONS.md``: the casting instructions (report.instructions), pictures linked from figures/;
- ``report.html`` (its sections: report.sections): the pictures (embedded as data URIs), the casting instructions, the release
  proof per piece, the metrics with their units, the parts, the time per stage, every effective
  parameter, and an interactive 3D view (three.js, inlined with the scene as a base64 GLB:
  viewer/). The page works offline from file:// and makes no network request.

Everything present is shown; what a later stage adds (the printable parts, design.json `parts` and
`fabrication`) is shown when it is there, and a "parts not built" note says so when it is not.
"""

from __future__ import annotations

import time
from pathlib import Path

from vdbmold.io.atomic import write_atomic
from vdbmold.report import instructions, viewer
from vdbmold.report.design_folder import DesignFolder
from vdbmold.report.figures import FIGURES, make_figures
from vdbmold.report.instructions import Instructions
from vdbmold.report.numbers import with_unit
from vdbmold.report.sections import E, page_sections, summary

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


def _subtitle(folder: DesignFolder) -> str:
    """The line under the title: the versions, the input, the voxel size, the units."""
    g = folder.get
    inp = g("input", default={}) or {}
    return (
        f"vdbmold {E(str(g('vdbmold', default='?')))}, OpenVDB {E(str(g('openvdb', default='?')))}; input "
        f"{E(str(inp.get('path', '?')))} ({inp.get('triangles', '?')} triangles, "
        f"{'closed' if inp.get('closed') else 'not closed'}, genus {inp.get('genus', '?')}); "
        f"voxel size {with_unit(g('grid', 'voxel_size'), '{:.3g}', 'mm')}. Lengths in mm, areas in cm^2 or mm^2, "
        "volumes in ml = cm^3, masses in g, times in s."
    )


def render_html(folder: DesignFolder, figures: dict, ins: Instructions, glb: bytes, source: str) -> str:
    """report.html: the title, the summary, the design's notes, then the sections (page_sections)
    with a link to each; `glb` is the 3D view's scene, `source` what it shows."""
    title = f"vdbmold design report: {folder.name}"
    sub = _subtitle(folder)
    notes = "".join(f'<p class="note">{E(n)}</p>' for n in (folder.get("notes", default=[]) or []))
    sections = page_sections(folder, figures, ins, glb, source)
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
        f"{summary(folder, ins)}{notes}{nav}{body}{foot}</main></body></html>\n"
    )


def write(out: str | Path) -> dict:
    """Write figures/, INSTRUCTIONS.md and report.html into the design folder `out`.

    Returns {"report": path, "instructions": path, "figures": [paths], "seconds": float, "bytes": int}.
    Raises InputError when `out` is not a design folder.
    """
    t0 = time.perf_counter()
    folder = DesignFolder(out)
    figures = make_figures(folder, folder.path / FIGURES)
    ins = instructions.build(folder, figures)
    write_atomic(folder.path / "INSTRUCTIONS.md", instructions.markdown(folder, ins))
    glb, source = viewer.design_scene(folder)
    page = render_html(folder, figures, ins, glb, source)
    write_atomic(folder.path / "report.html", page)
    return {
        "report": folder.path / "report.html",
        "instructions": folder.path / "INSTRUCTIONS.md",
        "figures": [folder.path / f for f in figures.values()],
        "seconds": time.perf_counter() - t0,
        "bytes": len(page.encode("utf-8")),
    }
