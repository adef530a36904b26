"""The catalog table of docs/fabrication.md (issue 32): each shared model designed at its
suggested size with 1 mm voxels, and the default model, as a user runs `vdbmold design`, and per
design what issue 32 asks of a print-ready mold: the checks, the thinnest printed wall, the
shells' negative draft, the largest part on the bed, filament and print time.

    .venv/bin/python tools/catalog_table.py run --work /tmp/catalog      # the designs, one at a time
    .venv/bin/python tools/catalog_table.py table --work /tmp/catalog \\
        --json docs/catalog_table.json --md docs/fabrication.md          # the table from them

`run` designs each model in its own process (`nice -n 10`, killed after --timeout seconds) into
WORK/<model>/design and writes WORK/<model>/run.json (command, exit status, seconds, the error's
last lines); a model whose run.json exists is skipped unless --again. No --slice: the print
times and filament are the estimate design.json's `printing` holds. `table` reads them back.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from common import CATALOG, MESHES, require_meshes, write_table

from vdbmold import config
from vdbmold.parts.export import read_stl
from vdbmold.parts.shell import pull_direction
from vdbmold.parts.verify import closest_distance

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = ROOT / "data" / "trefoil_tube.stl"
# a single raw range scan: one-sided, refused by design (issue 32 sets it aside)
LEFT_OUT = ("bunny_rangescan_bun000.ply",)
VOXEL_MM = 1.0
DRAFT_DEG = 1.0  # issue 32: no negative draft beyond 1 degree on the shells
# a shell's face lies on H (its inner face, the silicone's outer one) where its centroid is this
# near a silicone piece's surface, mm: the two are cut from the same H, so they meet exactly
ON_H_MM = 0.02
SEAM_MM = 3.0  # negative draft this near the other shell lies along the seam


def cases(models: list[str] | None = None) -> list[tuple[str, Path, float | None]]:
    """(name, path, size in mm or None for the file's own size): the default model first, then
    the catalog's models but LEFT_OUT, smallest suggested size and fewest faces first."""
    catalog = json.loads(CATALOG.read_text())
    entries = sorted(
        (e for e in catalog if e["file"] not in LEFT_OUT), key=lambda e: (e["suggested_size_mm"], e["faces"])
    )
    out: list[tuple[str, Path, float | None]] = [(DEFAULT_MODEL.name, DEFAULT_MODEL, None)]
    out += [(e["file"], MESHES / e["file"], float(e["suggested_size_mm"])) for e in entries]
    if models:
        known = {c[0]: c for c in out}
        out = [known[m] if m in known else (Path(m).name, Path(m), None) for m in models]
    return out


def design_command(path: Path, out: Path, size: float | None) -> list[str]:
    """The `vdbmold design` command line of one case (1 mm voxels, --force, no --slice)."""
    cmd = [sys.executable, "-m", "vdbmold", "design", str(path), "-o", str(out), "--force", "--quiet"]
    if size is not None:
        cmd += ["--size", f"{size:g}"]
    return cmd + ["--voxel-size", f"{VOXEL_MM:g}"]


def run_case(name: str, path: Path, size: float | None, work: Path, timeout: float) -> dict:
    """Design one case in its own niced process group; kill the group after `timeout` s."""
    folder = work / name
    shutil.rmtree(folder, ignore_errors=True)  # a design.json found later is this run's
    folder.mkdir(parents=True)
    cmd = design_command(path, folder / "design", size)
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        ["nice", "-n", "10", *cmd],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    timed_out = False
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        timed_out = True
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
    rec = {
        "model": name,
        "size_mm": size,
        "voxel_size_mm": VOXEL_MM,
        "command": " ".join(["vdbmold", *cmd[3:]]).replace(str(ROOT) + "/", ""),
        "exit_status": proc.returncode,
        "timed_out": timed_out,
        "timeout_s": timeout,
        "wall_s": round(time.perf_counter() - t0, 1),
        "stderr_tail": err.decode(errors="replace").strip().splitlines()[-5:],
    }
    tmp = folder / "run.json.tmp"
    tmp.write_text(json.dumps(rec, indent=1) + "\n")
    tmp.replace(folder / "run.json")
    return rec


def run_all(work: Path, models: list[str] | None, timeout: float, again: bool) -> None:
    """Each case in turn, skipping those with a run.json unless `again`; one line per case."""
    for name, path, size in cases(models):
        if (work / name / "run.json").exists() and not again:
            print(f"{name}: done before, skipped", flush=True)
            continue
        print(f"{name}: designing at {size or 'its own size'} mm ...", flush=True)
        rec = run_case(name, path, size, work, timeout)
        state = "timed out" if rec["timed_out"] else f"exit {rec['exit_status']}"
        print(f"{name}: {state} after {rec['wall_s']:.0f} s", flush=True)


def shell_inner_face(folder: Path, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(outward normals of H, areas, centroids) of shell k's faces that lie on H, read from the design
    folder's shell_k.stl: the faces whose centroids lie within ON_H_MM of a silicone piece (the
    pieces' outer faces are H). A shell face's outward normal points into H: H's is its negative."""
    shell = read_stl(folder / f"shell_{k}.stl")
    c = shell.vertices[shell.faces].mean(axis=1)
    d = np.minimum(*(closest_distance(c, read_stl(folder / f"silicone_{j}.stl"), cap=4 * ON_H_MM) for j in (1, 2)))
    on = d < ON_H_MM
    return -shell.face_normals()[on], shell.face_areas()[on], c[on]


def draft(normals: np.ndarray, areas: np.ndarray, pull: np.ndarray, tol_deg: float) -> dict:
    """The negative draft of faces (H's outward normals, areas) for a part leaving them along
    `pull`: the area whose faces turn more than `tol_deg` against the pull, and the worst angle
    (degrees, negative: against the pull); with the direction shell.pull_direction would pick at
    this tolerance and its area."""
    pull = np.asarray(pull, dtype=np.float64)
    pull = pull / np.linalg.norm(pull)
    dots = normals @ pull
    best, best_area, best_worst = pull_direction(normals, areas, tol_deg=tol_deg)
    return {
        "tolerance_deg": tol_deg,
        "negative_draft_mm2": round(float(areas[dots < -np.sin(np.radians(tol_deg))].sum()), 2),
        "worst_draft_deg": round(float(np.degrees(np.arcsin(np.clip(dots.min(), -1, 1)))), 2) if len(dots) else None,
        "best_direction": [round(float(x), 4) for x in best],
        "best_direction_negative_draft_mm2": round(best_area, 2),
        "best_direction_worst_deg": round(best_worst, 2),
    }


def shell_drafts(folder: Path, doc: dict) -> dict:
    """Per shell: the area of its inner face (on H) and its negative draft beyond DRAFT_DEG and
    beyond config.DRAFT_TOLERANCE_DEG (the latter as a cross-check of design.json's figure),
    along the pull direction design.json holds."""
    out = {}
    for k in (1, 2):
        e = (doc.get("parts") or {}).get(f"shell_{k}")
        if not e or not (folder / f"shell_{k}.stl").exists():
            continue
        n, a, c = shell_inner_face(folder, k)
        out[f"shell_{k}"] = {
            "beyond_1deg_near_seam_mm2": _near_seam(folder, k, n, a, c, e["pull_direction"]),
            "inner_face_mm2": round(float(a.sum()), 1),
            "inner_faces": int(len(a)),
            "beyond_1deg": draft(n, a, e["pull_direction"], DRAFT_DEG),
            "beyond_tolerance": draft(n, a, e["pull_direction"], config.DRAFT_TOLERANCE_DEG),
        }
    return out


def _near_seam(folder: Path, k: int, n: np.ndarray, a: np.ndarray, c: np.ndarray, pull: list) -> float | None:
    """The area of shell k's inner faces beyond DRAFT_DEG that lie within SEAM_MM of the other
    shell (along the seam); None without the other shell's STL."""
    other = folder / f"shell_{3 - k}.stl"
    if not other.exists():
        return None
    pull = np.asarray(pull, dtype=np.float64) / np.linalg.norm(pull)
    bad = n @ pull < -np.sin(np.radians(DRAFT_DEG))
    d = closest_distance(c[bad], read_stl(other), cap=2 * SEAM_MM)
    return round(float(a[bad][d < SEAM_MM].sum()), 2)


def _kind(file: str) -> str:
    """The kind of a print file: shell, metamold (either form) or pins."""
    return "pins" if file.startswith("pins") else file.split("_")[0]


def _shown(command: str) -> str:
    """A run's command as the table shows it: a shared mesh by its name, the output folder OUT."""
    for folder in {str(MESHES), str(MESHES.resolve())}:
        command = command.replace(folder + "/", "")
    return re.sub(r"-o \S+", "-o OUT", command)


def row(doc: dict | None, run: dict, drafts: dict | None = None) -> dict:
    """One model's row from its design.json (`doc`, None where none was written), its run.json
    (`run`) and its shells' drafts (shell_drafts)."""
    r = {
        "model": run["model"],
        "size_mm": run["size_mm"],
        "command": _shown(run["command"]),
        "exit_status": run["exit_status"],
        "timed_out": run["timed_out"],
        "timeout_s": run["timeout_s"],
        "wall_s": run["wall_s"],
    }
    if doc is None:
        r["error"] = run["stderr_tail"][-1] if run["stderr_tail"] else f"no design.json (exit {run['exit_status']})"
        return r
    r["design_s"] = round(sum((doc.get("timings") or {}).values()), 1)
    fab = doc.get("fabrication") or {}
    r["checks"] = len(fab.get("checks", []))
    r["failed_checks"] = [{"name": c["name"], "detail": c["detail"]} for c in fab.get("checks", []) if not c["ok"]]
    parts = doc.get("parts") or {}
    printed = {n: e for n, e in parts.items() if e.get("material") == "printed"}
    minimum = (doc.get("printer") or {}).get("min_wall_mm")
    walls = {n: e["walls"] for n, e in printed.items() if (e.get("walls") or {}).get("thinnest_mm") is not None}
    if walls:
        thin = min(walls, key=lambda n: walls[n]["thinnest_mm"])
        r["thinnest_printed_wall"] = {
            "mm": walls[thin]["thinnest_mm"],
            "part": thin,
            "share_below_minimum": walls[thin]["share_below_minimum"],
            "least_p1_mm": min(w.get("p1_mm", np.inf) for w in walls.values()),
            "minimum_mm": minimum,
            "parts_below_minimum": sorted(n for n, w in walls.items() if w["thinnest_mm"] < minimum),
            "largest_share_below_minimum": max(w["share_below_minimum"] for w in walls.values()),
        }
    r["shells"] = {
        n: {
            "pull_direction": e.get("pull_direction"),
            "negative_draft_mm2": e.get("negative_draft_mm2"),
            "worst_draft_deg": e.get("worst_draft_deg"),
            **((drafts or {}).get(n) or {}),
        }
        for n, e in parts.items()
        if n.startswith("shell_")
    }
    # what is printed: a part whole, or its pieces where it was cut for the bed
    on_bed = {}
    for n, e in printed.items():
        for piece in e.get("pieces") or ([dict(e, name=n, print_file=f"{n}.3mf")] if "bed" in e else []):
            on_bed[piece["name"]] = piece
    if on_bed:
        big = max(on_bed, key=lambda n: float(np.prod(on_bed[n]["print_size_mm"])))
        r["largest_part"] = {"part": big, "size_mm": on_bed[big]["print_size_mm"]}
        r["bed_mm"] = (doc.get("printer") or {}).get("bed_mm")
        r["pieces"] = {n: len(e["pieces"]) for n, e in printed.items() if e.get("pieces")}
        off = [e["print_file"] for e in on_bed.values() if not e["bed"]["fits"]]
        # the pins lie on plates (pins.3mf or pins_K.3mf), which the bed check alone measures
        bed_check = [c for c in fab.get("checks", []) if c["name"].startswith("every printed part fits")]
        if any(not c["ok"] and "pins" in c["detail"] for c in bed_check):
            off.append("the pins' plate")
        r["not_on_bed"] = sorted(off)
    pr = doc.get("printing")
    if pr:
        tot = pr["total"]
        kinds: dict = {}
        for f in tot["files"]:
            k = kinds.setdefault(_kind(f), {"filament_g": 0.0, "time_s": 0.0})
            k["filament_g"] = round(k["filament_g"] + pr["files"][f]["filament_g"], 1)
            k["time_s"] = round(k["time_s"] + pr["files"][f]["time_s"], 1)
        r["printing"] = {
            "estimate": tot["estimate"],
            "filament_g": tot["filament_g"],
            "time_s": tot["time_s"],
            "per_kind": kinds,
            "metamold_form": pr.get("metamold_form"),
        }
    r["silicone_ml"] = round(sum(e.get("silicone_ml") or 0.0 for n, e in parts.items() if n.startswith("silicone_")), 1)
    return r


def collect(work: Path, models: list[str] | None = None) -> list[dict]:
    """The rows of every case with a run.json in `work`, in the order of `cases`."""
    rows = []
    for name, _, _ in cases(models):
        f = work / name / "run.json"
        if not f.exists():
            continue
        run = json.loads(f.read_text())
        folder = work / name / "design"
        doc = json.loads((folder / "design.json").read_text()) if (folder / "design.json").exists() else None
        if run["timed_out"]:  # a design killed halfway
            doc = None
        rows.append(row(doc, run, shell_drafts(folder, doc) if doc else None))
    return rows


HEADER = [
    "| model | size mm | result | checks failed | thinnest printed wall mm (part, its share < 0.8 mm); least 1st percentile "
    "| shells' negative draft > 3 deg mm^2 (worst deg) | > 1 deg mm^2 (worst deg) | largest part on the bed mm "
    "| every part on the bed | filament g | print h: shells + metamolds + pins | silicone ml | seconds |",
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
]


def _hours(s: float) -> str:
    return f"{s / 3600:.1f}"


def _result(r: dict) -> str:
    if r["timed_out"]:
        return f"timed out ({r['timeout_s']:.0f} s)"
    if "error" in r:
        return f"exit {r['exit_status']}: {r['error'][:90]}"
    return f"exit {r['exit_status']}"


def markdown_row(r: dict) -> str:
    """One model's row of the table (HEADER)."""
    size = "own" if r["size_mm"] is None else f"{r['size_mm']:g}"
    if "checks" not in r:
        return f"| {r['model']} | {size} | {_result(r)} |" + " - |" * 9 + f" {r['wall_s']:.0f} |"
    failed = f"{len(r['failed_checks'])} of {r['checks']}"
    t = r.get("thinnest_printed_wall")
    wall = f"{t['mm']:.2f} ({t['part']}, {t['share_below_minimum']:.2%}); p1 {t['least_p1_mm']:.2f}" if t else "-"
    sh = r["shells"]
    d3 = " / ".join(f"{e['negative_draft_mm2']:.0f} ({e['worst_draft_deg']:.1f})" for e in sh.values())
    d1 = " / ".join(
        f"{e['beyond_1deg']['negative_draft_mm2']:.0f} ({e['beyond_1deg']['worst_draft_deg']:.1f})"
        if "beyond_1deg" in e
        else "-"
        for e in sh.values()
    )
    lp = r.get("largest_part")
    big = f"{' x '.join(f'{x:g}' for x in lp['size_mm'])} ({lp['part']})" if lp else "-"
    cut = ", ".join(f"{n} in {k}" for n, k in (r.get("pieces") or {}).items())
    bed = ("yes" if not r["not_on_bed"] else "no: " + ", ".join(r["not_on_bed"])) if lp else "-"
    if lp and cut:
        bed += f" ({cut} pieces)"
    pr = r.get("printing")
    if pr:
        k = pr["per_kind"]
        est = " (est.)" if pr["estimate"] else ""
        fil = f"{pr['filament_g']:.0f}{est}"
        hrs = f"{_hours(pr['time_s'])}{est}: " + " + ".join(
            _hours(k.get(n, {}).get("time_s", 0.0)) for n in ("shell", "metamold", "pins")
        )
    else:
        fil = hrs = "-"
    return (
        f"| {r['model']} | {size} | {_result(r)} | {failed} | {wall} | {d3} | {d1} | {big} | {bed} "
        f"| {fil} | {hrs} | {r['silicone_ml']:.0f} | {r['wall_s']:.0f} |"
    )


def findings(rows: list[dict]) -> list[str]:
    """Markdown lines: per model what fails issue 32's requirements (the failed checks with their
    details, walls below the minimum, negative draft beyond 1 deg, parts off the bed), or that
    nothing does."""
    out = []
    for r in rows:
        bad = []
        if r["timed_out"] or "error" in r:
            bad.append(_result(r))
        for c in r.get("failed_checks", []):
            bad.append(f"check failed: {c['name']}: {c['detail']}")
        t = r.get("thinnest_printed_wall")
        if t and t["parts_below_minimum"]:
            bad.append(f"printed walls below {t['minimum_mm']:g} mm in: {', '.join(t['parts_below_minimum'])}")
        for n, e in r.get("shells", {}).items():
            a = (e.get("beyond_1deg") or {}).get("negative_draft_mm2")
            if a:
                seam = e.get("beyond_1deg_near_seam_mm2")
                near = f" ({seam:.0f} of them within {SEAM_MM:g} mm of the other shell)" if seam is not None else ""
                bad.append(f"{n}: {a:.0f} mm^2 of negative draft beyond 1 deg along its pull direction{near}")
        if r.get("not_on_bed"):
            bed = " x ".join(f"{x:g}" for x in r["bed_mm"])
            bad.append(f"not on the {bed} mm bed: {', '.join(r['not_on_bed'])}")
        out.append(f"- **{r['model']}**: " + ("all of the above pass" if not bad else bad[0]))
        out += [f"  - {b}" for b in bad[1:]]
    return out


def table(work: Path, json_out: Path, md_out: Path, models: list[str] | None = None) -> list[dict]:
    """The rows of `work` written to `json_out` and as a table (and the findings) into `md_out`."""
    rows = collect(work, models)
    doc = {
        "what": "vdbmold design MODEL --size S --voxel-size 1 per model (tools/catalog_table.py); "
        "print times and filament are design.json's estimate (no --slice)",
        "machine_cores": os.cpu_count(),
        "rows": rows,
    }
    tmp = json_out.with_name(json_out.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    tmp.replace(json_out)
    write_table(md_out, "catalog_table", [*HEADER, *map(markdown_row, rows), "", *findings(rows)])
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    r = sub.add_parser("run", help="design each model (skips those done before)")
    r.add_argument("--work", type=Path, required=True, help="folder of the designs and their run.json")
    r.add_argument("--models", nargs="*", help="catalog files or paths (default: the catalog and the default model)")
    r.add_argument("--timeout", type=float, default=900.0, help="seconds per design (default 900)")
    r.add_argument("--again", action="store_true", help="design again those done before")
    t = sub.add_parser("table", help="the table of the designs done")
    t.add_argument("--work", type=Path, required=True, help="the folder `run` wrote")
    t.add_argument("--models", nargs="*", help="as for run (default: every case run)")
    t.add_argument("--json", type=Path, default=Path("catalog_table.json"), help="the rows as JSON")
    t.add_argument("--md", type=Path, default=Path("catalog_table.md"), help="the document to put the table in")
    args = ap.parse_args(argv)
    require_meshes()
    if args.what == "run":
        run_all(args.work, args.models, args.timeout, args.again)
    else:
        for r in table(args.work, args.json, args.md, args.models):
            print(markdown_row(r))


if __name__ == "__main__":
    main()
