"""The README's pictures of a real result: `vdbmold design data/trefoil_tube.stl -o trefoil_mold`
(the README's command), then

    .venv/bin/python tools/readme_pictures.py trefoil_mold

writes docs/images/report_view.png (the report's 3D view in headless Chromium, as a person sees it)
and report_parting.png, report_silicone_1.png, report_resin.png (the report's own figures) and
report_parts.png (the design's parts.png), each
reduced to a 256-colour palette so that the repository stays small. Needs /usr/bin/chromium
(tools/setup_chromium.sh) and playwright (the [test] extra).
"""

import argparse
import sys
from pathlib import Path

from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def small(src: Path, dst: Path) -> None:
    Image.open(src).convert("RGB").quantize(256).save(dst, optimize=True)
    shown = dst.resolve().relative_to(ROOT) if dst.resolve().is_relative_to(ROOT) else dst
    print(f"{shown}: {dst.stat().st_size / 1e3:.0f} kB")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("design", type=Path, help="a folder written by vdbmold design (with its report)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    page_path = (args.design / "report.html").resolve()
    shot = args.out / "report_view.png"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", headless=True, args=FLAGS)
        page = browser.new_page(viewport={"width": 1100, "height": 760})
        page.goto(page_path.as_uri())
        page.wait_for_function("window.vdbmoldViewer && window.vdbmoldViewer.ready", timeout=60000)
        page.locator("main").evaluate("m => window.scrollTo(0, 0)")
        page.screenshot(path=str(shot), clip={"x": 0, "y": 0, "width": 1100, "height": 1120}, full_page=True)
        browser.close()
    small(shot, shot)
    for src, name in (
        ("object_parting.png", "report_parting.png"),
        ("silicone_1.png", "report_silicone_1.png"),
        ("resin.png", "report_resin.png"),
    ):
        small(args.design / "figures" / src, args.out / name)
    small(args.design / "parts.png", args.out / "report_parts.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
