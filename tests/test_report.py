"""The design report (report.html), the casting instructions (INSTRUCTIONS.md), `vdbmold report`,
and the page itself in headless Chromium."""

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh
from conftest import run_cli

from vdbmold import params
from vdbmold.report import instructions, viewer
from vdbmold.report import page as report
from vdbmold.report.design_folder import DesignFolder

CHROMIUM = Path("/usr/bin/chromium")
#: CI must run the browser test: .ci/run installs Chromium (tools/setup_chromium.sh) and sets CI.
IN_CI = bool(os.environ.get("CI") or os.environ.get("VDBMOLD_CI"))
#: How Chromium is started here (as root, no display, no network but the registries).
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _copy(src, dst):
    shutil.copytree(src, dst)
    return dst


def test_design_writes_the_report_and_the_instructions(default_design):
    out, r = default_design
    page = (out / "report.html").read_text()
    assert 1e6 < len(page) < 8e6  # self-contained (the scene and pictures inlined), a few MB
    for section in (
        "3D view",
        "Casting instructions",
        "Pictures",
        "Release proof",
        "Metrics",
        "Parts",
        "Time per stage",
        "Parameters",
        "Files",
    ):
        assert f">{section}</h2>" in page, section
    assert "Parts not built" not in page  # the fabrication stage ran: its parts are in the page
    for name in doc_parts(out):
        assert f"<code>{name}</code>" in page, name
    # nothing to fetch: every src is inline, no address anywhere in an attribute
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//|file:)""", page)
    srcs = re.findall(r"""<img src="([^"]{0,30})""", page)
    assert len(srcs) >= 6 and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert 'id="vdbmold-glb"' in page and "VDBMOLD_THREE" in page
    doc = json.loads((out / "design.json").read_text())
    for k, v in doc["parameters"].items():  # every effective parameter, with its value
        shown = "null (not set)" if v is None else str(v).lower() if isinstance(v, bool) else str(v)
        if isinstance(v, list) and params.table()[k].kind == "ratio":  # [A, B], shown A:B
            shown = ":".join(f"{x:g}" for x in v)
        elif isinstance(v, list):  # the bed: 250 x 210 x 220
            shown = " x ".join(f"{x:g}" for x in v)
        assert f"<code>{k}</code></td><td>{shown}</td>" in page, k
    for f in ("object_parting.png", "silicone_1.png", "silicone_2.png", "resin.png", "direction_maps.png"):
        assert (out / "figures" / f).stat().st_size > 10000
    # the resin pour hole is bored through the silicone: the release proof says what the cast mesh's
    # Euler characteristic is with the bores plugged (a ball's 2)
    pieces = [doc["parts"][f"silicone_{k}"] for k in (1, 2)]
    assert sum(e["bores"] for e in pieces) >= 1
    for k, e in enumerate(pieces, start=1):
        if e["bores"]:
            assert (
                f"silicone_{k}.stl: Euler characteristic {e['euler']} (a ball&#x27;s surface: 2), 1 body(ies), "
                f"closed; with its {e['bores']} channel bore(s) plugged, 2"
            ) in page
    maps = doc["pouring_maps"]  # the direction maps come from design.json alone
    assert (
        len(maps["silicone"]) == 2 and len(maps["resin"]) == len(maps["directions"]) == doc["directions"]["candidates"]
    )
    assert any(ln.split()[:1] == ["report"] for ln in r.stderr.splitlines())


def test_instructions_have_the_numbered_steps_and_the_volumes_of_design_json(default_design):
    out, _ = default_design
    md = (out / "INSTRUCTIONS.md").read_text()
    doc = json.loads((out / "design.json").read_text())
    steps = re.findall(r"^(\d+)\. \*\*(.+?)\.\*\*$", md, re.M)
    assert [int(n) for n, _ in steps] == list(range(1, len(steps) + 1))
    titles = [t for _, t in steps]
    order = [
        "Print the parts",
        "Assemble shell half 1 with metamold 1",
        "Mix and pour silicone piece 1",
        "Assemble shell half 2 with metamold 2",
        "Mix and pour silicone piece 2",
        "Let the silicone cure",
        "Demould the silicone pieces",
        "Put both silicone pieces in their shells",
        "Close the mold",
        "Mix and pour the resin",
        "Demould the cast",
    ]
    assert titles == order
    for k in (1, 2):  # the volumes and masses of the parts as built
        part = doc["parts"][f"silicone_{k}"]
        assert (
            f"Silicone piece {k}: {part['silicone_ml']:.0f} ml = {part['silicone_g']:.0f} g at "
            f"{doc['fabrication']['silicone_density_g_ml']:.2f} g/ml (from silicone_{k}.stl)"
        ) in md
    assert f"Resin: {doc['fabrication']['resin_ml']:.0f} ml (from design.json fabrication)" in md
    for s in doc["directions"]["silicone"]:
        assert f"up = {instructions.vec(s['up'])}" in md
    assert f"up = {instructions.vec(doc['directions']['resin']['up'])}" in md
    for c in doc["fabrication"]["pour_holes"] + doc["fabrication"]["vents"]:  # the channels as built
        assert instructions.pos(c["position"]) in md
    assert "Parts not built" not in md
    for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (out / link).is_file(), link
    # the report shows the same steps
    page = (out / "report.html").read_text()
    for t in order:
        assert f"<b>{t}.</b>" in page


def doc_parts(out):
    return json.loads((out / "design.json").read_text())["parts"]


def test_a_folder_without_parts_says_so_and_uses_the_voxel_volumes(default_design, tmp_path):
    out = _copy(default_design[0], tmp_path / "analysis_only")
    doc = json.loads((out / "design.json").read_text())
    doc.pop("parts"), doc.pop("fabrication")
    (out / "design.json").write_text(json.dumps(doc))
    for f in [*out.glob("*.stl"), *out.glob("*.3mf"), out / "assembly.glb", out / "parts.png"]:
        f.unlink()  # what `vdbmold design --no-parts` leaves
    report.write(out)
    md, page = (out / "INSTRUCTIONS.md").read_text(), (out / "report.html").read_text()
    assert "Parts not built" in md and "Parts not built" in page
    for p in doc["metrics"]["pieces"]:
        ml = p["volume"] / 1000
        assert f"Silicone piece {p['side']}: {ml:.0f} ml = {ml * 1.1:.0f} g at 1.10 g/ml (from the voxel design)" in md
    assert f"Resin: {doc['solid']['volume_mm3'] / 1000:.0f} ml" in md


def test_direction_words():
    assert instructions.direction_words([0, 0, 1]) == "+z straight up"
    assert instructions.direction_words([0, -1, 0], up=False) == "-y"
    a = np.radians(35)
    assert instructions.direction_words([0, np.cos(a), np.sin(a)]) == "+y up, tilted 35 deg towards +z"


def test_decimate_keeps_the_shape_within_the_face_budget():
    m = trimesh.creation.icosphere(5, radius=50.0)
    v, f = viewer.decimate(m.vertices, m.faces, 3000)
    assert 1000 < len(f) <= 3000
    r = np.linalg.norm(v, axis=1)
    assert r.max() <= 50.0 + 1e-9 and r.min() > 45.0  # cluster means sit just inside the sphere
    assert viewer.decimate(m.vertices, m.faces, 10**6)[1] is not None


def test_report_command_rebuilds_the_report_from_the_folder_alone(default_design, tmp_path):
    out = _copy(default_design[0], tmp_path / "copy")
    for name in ("report.html", "INSTRUCTIONS.md"):
        (out / name).unlink()
    shutil.rmtree(out / "figures")
    r = run_cli("report", out)
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout + r.stderr
    assert (out / "report.html").stat().st_size > 1e6 and (out / "INSTRUCTIONS.md").exists()
    assert sorted(p.name for p in (out / "figures").iterdir()) == [
        "direction_maps.png",
        "object_parting.png",
        "resin.png",
        "silicone_1.png",
        "silicone_2.png",
    ]
    assert (out / "INSTRUCTIONS.md").read_text() == (default_design[0] / "INSTRUCTIONS.md").read_text()


@pytest.mark.parametrize("make", ["empty", "no folder", "bad json", "not a design"])
def test_report_on_a_folder_that_is_not_a_design_is_one_clear_line(tmp_path, make):
    out = tmp_path / "x"
    if make != "no folder":
        out.mkdir()
    if make == "bad json":
        (out / "design.json").write_text("{not json")
    if make == "not a design":
        (out / "design.json").write_text('{"hello": 1}')
    r = run_cli("report", out)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and r.stderr.strip().count("\n") == 0
    assert r.stderr.startswith("vdbmold: error: ") and str(out) in r.stderr
    assert not (out / "report.html").exists()


def _fake_parts(out):
    """Add printable parts to a design folder as the fabrication stage will (design.json `parts`
    and `fabrication`, silicone_k.stl, shell_k.3mf, assembly.glb): the report must use them."""
    doc = json.loads((out / "design.json").read_text())
    d = DesignFolder(out)
    ov, of = d.object_mesh
    c = ov.mean(axis=0)
    parts, scene = {}, trimesh.Scene()
    scene.add_geometry(trimesh.Trimesh(ov, of), node_name="object", geom_name="object")
    for k, sgn in ((1, 1.0), (2, -1.0)):
        ball = trimesh.creation.icosphere(3, radius=30.0)
        ball.apply_translation(c + [0, 0, sgn * 40.0])
        ball.export(out / f"silicone_{k}.stl")
        scene.add_geometry(ball, node_name=f"silicone_{k}", geom_name=f"silicone_{k}")
        shell = trimesh.creation.box(extents=(120, 120, 40))
        shell.apply_translation(c + [0, 0, sgn * 60.0])
        scene.add_geometry(shell, node_name=f"shell_{k}", geom_name=f"shell_{k}")
        (out / f"shell_{k}.3mf").write_bytes(b"3mf")
        parts[f"silicone_{k}"] = {
            "file": f"silicone_{k}.stl",
            "role": f"silicone piece {k}",
            "material": "silicone",
            "volume_cm3": 111.0 * k,
            "silicone_ml": 111.0 * k,
            "silicone_g": 122.0 * k,
            "boolean": {"path": "exact", "why": "manifold inputs"},
            "checks": {"closed": True, "manifold": True, "euler": 2, "bodies": 1},
        }
        parts[f"shell_{k}"] = {
            "file": f"shell_{k}.stl",
            "role": f"shell half {k}",
            "material": "printed",
            "volume_cm3": 50.0,
            "print_file": f"shell_{k}.3mf",
            "print_volume_cm3": 77.0 * k,
            "print_orientation": {"up": [0, 0, sgn]},
            "pull_direction": [0, 0, sgn],
            "boolean": {"path": "voxel", "why": "the exact boolean failed"},
            "negative_draft_mm2": 12.0,
        }
    scene.export(out / "assembly.glb")
    doc["parts"] = parts
    doc["fabrication"] = {
        "silicone_density_g_ml": 1.2,
        "resin_ml": 333.0,
        "resin_up": [0, 0, 1],
        "pour_holes": [{"part": "resin", "position": [1.0, 2.0, 3.0], "direction": [0, 0, 1], "diameter_mm": 8.0}],
        "vents": [{"part": "resin", "position": [4.0, 5.0, 6.0], "diameter_mm": 3.0}],
        "closure": {
            "kind": "bolts",
            "bolts": [{"position": [10.0, 0.0, 0.0], "diameter_mm": 4.0}],
            "pins": [{"position": [0.0, 10.0, 0.0], "diameter_mm": 5.0}],
        },
        "thinnest": {"silicone_mm": 4.5, "silicone_at": [1, 1, 1], "printed_mm": 1.6, "printed_at": [2, 2, 2]},
        "fidelity": {"max_mm": 0.4, "mean_mm": 0.1},
        "checks": [{"name": "shells close", "ok": True, "detail": "gap 0.0 mm"}],
    }
    (out / "design.json").write_text(json.dumps(doc))
    return out


@pytest.fixture(scope="module")
def parts_design(default_design, tmp_path_factory):
    out = _fake_parts(_copy(default_design[0], tmp_path_factory.mktemp("parts") / "trefoil"))
    report.write(out)
    return out


def test_report_and_instructions_use_the_parts_when_they_are_there(parts_design):
    out = parts_design
    md = (out / "INSTRUCTIONS.md").read_text()
    assert "Parts not built" not in md
    assert "`shell_1.3mf`" in md and "`shell_2.3mf`" in md and "154 cm^3" in md  # print file, print volume
    assert "Silicone piece 1: 111 ml = 122 g at 1.20 g/ml (from silicone_1.stl)" in md
    assert "Silicone piece 2: 222 ml = 244 g at 1.20 g/ml" in md
    assert "Resin: 333 ml (from design.json fabrication)" in md
    assert "pour hole at (1.0, 2.0, 3.0) mm, 8 mm across" in md and "Vent at (4.0, 5.0, 6.0) mm, 3 mm across" in md
    assert "Take shell half 2 off silicone piece 2 by pulling it along (+0.00, +0.00, -1.00) (-z)" in md
    assert "Bolt them with 1 bolt(s): M4 at (10.0, 0.0, 0.0) mm" in md and "1 pin(s)" in md
    page = (out / "report.html").read_text()
    assert "Parts not built" not in page and "not built" not in page.split('id="view"')[0]
    assert "silicone_1.stl: Euler characteristic 2 (a ball&#x27;s surface: 2), 1 body(ies), closed" in page
    assert "voxel: the exact boolean failed" in page and "12 mm^2" in page
    assert "max 0.40 mm, mean 0.10 mm" in page and "4.50 mm at (1.0, 1.0, 1.0) mm" in page  # to 0.01 mm
    assert "assembly.glb (decimated for the page)" in page


def _page_checks(browser, path, shot):
    """Open a report in Chromium: (requests other than the page, console errors, images,
    viewer parts, drawn share of the canvas, share with every part hidden)."""
    page = browser.new_page(viewport={"width": 1200, "height": 900})
    url = path.as_uri()
    requests, errors = [], []
    page.on("request", lambda r: requests.append(r.url))
    page.on("websocket", lambda w: requests.append(w.url))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url, wait_until="load")
    page.wait_for_function("window.vdbmoldViewer && window.vdbmoldViewer.ready", timeout=60000)
    images = page.evaluate("Array.from(document.images).map(i => [i.alt, i.complete && i.naturalWidth > 0])")
    drawn = """() => { const c = document.querySelector('#viewer canvas');
        const t = document.createElement('canvas'); t.width = c.width; t.height = c.height;
        const g = t.getContext('2d'); g.drawImage(c, 0, 0);
        const d = g.getImageData(0, 0, t.width, t.height).data; let n = 0;
        for (let i = 0; i < d.length; i += 4)
            if (Math.abs(d[i] - d[0]) + Math.abs(d[i + 1] - d[1]) + Math.abs(d[i + 2] - d[2]) > 24) n++;
        return n / (t.width * t.height); }"""
    share = page.evaluate(drawn)
    page.locator("#viewer").scroll_into_view_if_needed()
    page.screenshot(path=str(shot))
    parts = page.evaluate("window.vdbmoldViewer.parts")
    for box in page.locator("#viewer .parts input").all():
        box.uncheck()
    hidden = page.evaluate(drawn)
    page.close()
    others = [u for u in requests if u != url and not u.startswith(("data:", "blob:"))]
    return others, errors, images, parts, share, hidden


def test_report_in_headless_chromium(default_design, parts_design, tmp_path):
    """The page as a person opens it: every picture loads, the 3D view draws and its check boxes
    hide the parts, no request leaves the page, nothing is logged as an error; a screenshot of the
    3D view is saved (to $VDBMOLD_TEST_OUTPUT when set)."""
    if not CHROMIUM.exists():
        if IN_CI:
            pytest.fail(f"{CHROMIUM} is missing in CI: .ci/run must install it (tools/setup_chromium.sh)")
        pytest.skip(f"no {CHROMIUM} on this machine (bash tools/setup_chromium.sh installs it)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        if IN_CI:
            pytest.fail("the Python package playwright is missing in CI (pip install -e '.[test]')")
        pytest.skip("the Python package playwright is missing (pip install -e '.[test]')")
    shots = Path(os.environ.get("VDBMOLD_TEST_OUTPUT", tmp_path))
    shots.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        # playwright gives every launch a fresh, empty profile (--user-data-dir) of its own
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS)
        try:
            built = ["object"] + [n for n in doc_parts(default_design[0]) if not n.endswith("_plate")]
            for folder, name, want_parts in (
                (default_design[0], "report_screenshot.png", built),
                (
                    parts_design,
                    "report_parts_screenshot.png",
                    ["object", "silicone_1", "silicone_2", "shell_1", "shell_2"],
                ),
            ):
                others, errors, images, parts, share, hidden = _page_checks(
                    browser, folder / "report.html", shots / name
                )
                assert others == [], others
                assert errors == [], errors
                assert len(images) >= 6 and all(ok for _, ok in images), images
                assert parts == want_parts  # in the order a maker meets them
                assert share > 0.05, f"the 3D view drew {share:.1%} of its canvas"
                assert hidden == 0.0, f"with every part hidden the canvas still has {hidden:.1%} drawn"
                assert (shots / name).stat().st_size > 20000
        finally:
            browser.close()
