"""The summary of a batch: OUT/batch.csv and OUT/batch.html, one row per model (COLUMNS), and
what a row shows of a model's design folder (`folder_summary`).

Both files are written atomically (a temporary name, then a rename).
"""

from __future__ import annotations

import csv
import html
import io
import json
from datetime import UTC, datetime
from pathlib import Path
from urllib.parse import quote

from vdbmold import __version__
from vdbmold.errors import InputError
from vdbmold.io.atomic import write_atomic
from vdbmold.report.design_folder import DesignFolder

#: The summary table's columns (batch.csv; batch.html shows the same).
COLUMNS = (
    "model",
    "status",
    "note",
    "seconds",
    "peak_memory_mb",
    "release_check",
    "membrane_area_mm2",
    "parts",
    "error",
    "input",
    "report",
)

CSS = """body{font:14px/1.45 system-ui,sans-serif;margin:2em auto;max-width:1200px;padding:0 1em;color:#222}
table{border-collapse:collapse;width:100%}th,td{border-bottom:1px solid #ddd;padding:.35em .6em;text-align:left;
vertical-align:top}th{background:#f4f4f4}td.n{text-align:right;font-variant-numeric:tabular-nums}
.ok{color:#1a7f37;font-weight:600}.failed{color:#c62828;font-weight:600}.skipped{color:#666;font-weight:600}
.sub{color:#555}code{font-size:90%}details{margin-top:1.5em}"""


def now() -> str:
    """The time now, UTC, to the second (ISO 8601): the time stamps of the record and the page."""
    return datetime.now(UTC).isoformat(timespec="seconds")


def folder_summary(folder: str | Path) -> dict:
    """What the summary table shows of a design folder, from its design.json: release_check
    ("both balls", or "not balls: piece k Betti (b0, b1, b2)"; None before the release check),
    membrane_area_mm2, parts (the number of entries of design.json `parts`: 0 with --no-parts)
    and report (report.html is there). {} when the folder holds no design."""
    try:
        f = DesignFolder(folder)
    except InputError:
        return {}
    area = f.get("metrics", "membrane_area")
    return {
        "release_check": _release_check(f.pieces()),
        "membrane_area_mm2": round(float(area), 1) if area is not None else None,
        "parts": len(f.parts),
        "report": f.has("report.html"),
    }


def _release_check(pieces: list) -> str | None:
    """The release check in words: are all silicone pieces topological balls (Betti (1, 0, 0))?"""
    if not pieces:
        return None
    bad = [p for p in pieces if p.get("betti") != [1, 0, 0]]
    if not bad:
        return "both balls" if len(pieces) == 2 else f"all {len(pieces)} balls"
    return "not balls: " + ", ".join(
        f"piece {p.get('side')} Betti ({', '.join(str(b) for b in p.get('betti') or [])})" for p in bad
    )


def write_csv(path: Path, rows: list[dict]) -> None:
    """batch.csv: the rows (COLUMNS; None as an empty cell)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: "" if r[k] is None else r[k] for k in COLUMNS})
    write_atomic(path, buf.getvalue())


E = html.escape


def _num(x: float | None, fmt: str) -> str:
    return "" if x is None else fmt.format(x)


def _html_row(r: dict) -> str:
    """One model's row of the table, its name linking its report (relative to OUT)."""
    name = f'<a href="{E(quote(r["report"]))}">{E(r["model"])}</a>' if r["report"] else E(r["model"])
    status = r["status"] + (f" ({r['note']})" if r["note"] else "")
    return (
        f'<tr><td>{name}</td><td class="{E(r["status"])}">{E(status)}</td>'
        f'<td class="n">{_num(r["seconds"], "{:.1f}")}</td><td class="n">{_num(r["peak_memory_mb"], "{:.0f}")}</td>'
        f'<td>{E(r["release_check"] or "")}</td><td class="n">{_num(r["membrane_area_mm2"], "{:.0f}")}</td>'
        f'<td class="n">{_num(r["parts"], "{}")}</td><td>{E(r["error"] or "")}</td>'
        f"<td><code>{E(r['input'])}</code></td></tr>"
    )


def write_html(path: Path, rows: list[dict], out: Path, parameters: dict, seconds: float, engine: str) -> None:
    """batch.html: one self-contained page (no request leaves it) with the summary table, each
    model's name linking its report.html relatively; `seconds` the batch took on `engine` (in
    words), and the parameters every model was designed with."""
    n = {s: sum(r["status"] == s for r in rows) for s in ("ok", "failed", "skipped")}
    body = [_html_row(r) for r in rows]
    params = "".join(
        f"<tr><td><code>{E(str(k))}</code></td><td>{E(json.dumps(v))}</td></tr>" for k, v in sorted(parameters.items())
    )
    title = f"vdbmold batch: {out.name}"
    page = (
        f'<!doctype html><html lang="en"><head><meta charset="utf-8"><title>{E(title)}</title>'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; style-src 'unsafe-inline'\">"
        f"<style>{CSS}</style></head><body><h1>{E(title)}</h1>"
        f'<p class="sub">{len(rows)} model(s): {n["ok"]} ok, {n["failed"]} failed, {n["skipped"]} skipped (done '
        f"earlier, with the same input and parameters); {seconds:.1f} s on {E(engine)}; written {E(now())} by "
        f"vdbmold {E(__version__)}. Seconds and peak memory are those of the process that designed the model "
        "(for a skipped one, of the run that did). A model's name links its report.</p>"
        "<table><thead><tr><th>model</th><th>status</th><th>seconds</th><th>peak memory (MB)</th>"
        "<th>release check</th><th>membrane area (mm<sup>2</sup>)</th><th>parts</th><th>error</th><th>input</th>"
        f"</tr></thead><tbody>{''.join(body)}</tbody></table>"
        f"<details><summary>parameters</summary><table>{params}</table></details>"
        "</body></html>\n"
    )
    write_atomic(path, page)
