"""Print time and filament of the printed parts: sliced by PrusaSlicer, else estimated.

design.json's `printing`: per print file (each shell, each metamold in both forms, the pins'
plate) the infill and perimeters the instructions recommend (config.PRINT_SETTINGS), the print
time and the filament in g, m and cm^3, and the total of what is printed (the shells, the pins
and the faster form of each metamold, which the instructions recommend).

`slice_folder` (`vdbmold design --slice`, `vdbmold slice OUT`) runs PrusaSlicer's command line
(`--slicer PATH`, else `prusa-slicer` on the PATH; tools/install_prusaslicer.sh installs it) on
each 3MF of a design folder in a temporary folder, with a timeout, at 0.2 mm layers, the
printer's nozzle and bed, PLA of 1.75 mm and 1.24 g/cm^3 and PrusaSlicer's built-in defaults
otherwise, and reads the G-code's comments (`; estimated printing time (normal mode) = ...`,
`; filament used [mm] = ...`, `[cm3]`, `[g]`). What the slicer prints besides its progress is
kept as its warnings. Without a slicer, or where it fails or runs out of time, a part gets the
estimate (`estimate`: its surface area x the perimeters x the line width, the infill share of
the rest of its volume, at config.ESTIMATE_FLOW_MM3_S), marked as such with the reason; the
design never fails for it.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from vdbmold import config
from vdbmold.io.atomic import write_atomic
from vdbmold.parts import materials
from vdbmold.parts.bed import pin_files
from vdbmold.parts.export import PIN_GAP, print_pieces, read_stl

#: PrusaSlicer's name on the PATH.
SLICER = "prusa-slicer"
LAYER_HEIGHT = 0.2
#: The filament the numbers are for: PLA, 1.75 mm, 1.24 g/cm^3.
FILAMENT_DIAMETER = 1.75
FILAMENT_DENSITY = 1.24
#: A line is this many nozzle widths wide (PrusaSlicer's default extrusion width).
LINE_WIDTH_NOZZLES = 1.125

_TIME = re.compile(r"^;\s*estimated printing time \(normal mode\)\s*=\s*(.+?)\s*$", re.M)
_USED = re.compile(r"^;\s*filament used \[(mm|cm3|g)\]\s*=\s*(.+?)\s*$", re.M)
_PROGRESS = re.compile(r"^\s*\d+\s*=>|^Slicing result exported|\[(trace|debug|info)\]")


class SliceFailed(Exception):
    """The slicer did not give a G-code with its numbers (the message says why)."""


def parse_duration(text: str) -> float:
    """Seconds of a PrusaSlicer time such as '1d 2h 3m 4s', '35m 13s' or '54s'."""
    parts = re.findall(r"(\d+(?:\.\d+)?)\s*([dhms])", text)
    if not parts:
        raise ValueError(f"not a duration: {text!r}")
    unit = {"d": 86400.0, "h": 3600.0, "m": 60.0, "s": 1.0}
    return sum(float(n) * unit[u] for n, u in parts)


def duration(seconds: float) -> str:
    """'2d 3h 14m', '5h 03m', '35m' (to the minute)."""
    m = int(round(seconds / 60.0))
    d, m = divmod(m, 1440)
    h, m = divmod(m, 60)
    if d:
        return f"{d}d {h}h {m:02d}m"
    return f"{h}h {m:02d}m" if h else f"{m}m"


def parse_gcode(text: str) -> dict:
    """The numbers of a PrusaSlicer G-code's comments: time_s, filament_mm, filament_cm3,
    filament_g (the sum over extruders). Raises SliceFailed when one is missing."""
    t = _TIME.search(text)
    used = dict(_USED.findall(text))
    if t is None or "mm" not in used or "cm3" not in used:
        raise SliceFailed("the G-code has no '; estimated printing time' or '; filament used' comments")
    total = {u: sum(float(x) for x in v.split(",") if x.strip()) for u, v in used.items()}
    cm3 = total["cm3"]
    return {
        "time_s": round(parse_duration(t.group(1)), 1),
        "filament_mm": round(total["mm"], 1),
        "filament_cm3": round(cm3, 2),
        "filament_g": round(total.get("g") or cm3 * FILAMENT_DENSITY, 1),
    }


def settings_for(file: str) -> tuple[int, int]:
    """(perimeters, infill %) the instructions recommend for a print file (config.PRINT_SETTINGS)."""
    kind = "pins" if file.startswith("pins") else file.split("_")[0]
    return config.PRINT_SETTINGS.get(kind, config.PRINT_SETTINGS["metamold"])


def estimate(meshes: list, perimeters: int, infill_pct: float, nozzle: float) -> dict:
    """The print time and filament of parts without a slicer: the walls (surface area x perimeters
    x line width, at most the volume) solid, the infill share of the rest, printed at
    config.ESTIMATE_FLOW_MM3_S."""
    width = LINE_WIDTH_NOZZLES * nozzle
    walls = vol = 0.0
    for m in meshes:
        v, a = m.volume(), m.area()
        walls += min(v, a * perimeters * width)
        vol += v
    mm3 = walls + infill_pct / 100.0 * max(vol - walls, 0.0)
    return {
        "time_s": round(mm3 / config.ESTIMATE_FLOW_MM3_S, 1),
        "filament_mm": round(mm3 / (math.pi * (FILAMENT_DIAMETER / 2) ** 2), 1),
        "filament_cm3": round(mm3 / 1000, 2),
        "filament_g": round(mm3 / 1000 * FILAMENT_DENSITY, 1),
    }


def find_slicer(path: str | None) -> tuple[str | None, str]:
    """(the slicer's program, "") or (None, why there is none)."""
    if path:
        exe = shutil.which(path)
        return (exe, "") if exe else (None, f"the slicer {path} (--slicer) is not an executable program")
    exe = shutil.which(SLICER)
    return (exe, "") if exe else (None, f"{SLICER} is not on the PATH (tools/install_prusaslicer.sh installs it)")


def run(cmd: list, timeout: float, cwd: str | None = None) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of a program, in a process group of its own: on a timeout the
    whole group is killed (a wrapper script's children too) and TimeoutExpired raised."""
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        errors="replace",
        cwd=cwd,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise
    return proc.returncode, out, err


def slicer_version(exe: str) -> str:
    """'PrusaSlicer-2.5.0+...' from its --help (or the program's name when it says nothing)."""
    try:
        _, stdout, _ = run([exe, "--help"], 30.0)
    except (OSError, subprocess.TimeoutExpired):
        return Path(exe).name
    for line in stdout.splitlines():
        if line.startswith(("PrusaSlicer", "Slic3r", "SuperSlicer")):
            return line.split(" ")[0]
    return Path(exe).name


def slice_file(exe: str, file: Path, perimeters: int, infill_pct: float, p: dict, timeout: float) -> dict:
    """Slice one 3MF in a temporary folder: the G-code's numbers and the slicer's warnings.
    Raises SliceFailed (not found, failed, no numbers, out of time)."""
    w, d, h = (float(x) for x in p["bed"])
    with tempfile.TemporaryDirectory(prefix="vdbmold-slice-") as tmp:
        src = Path(tmp) / file.name
        shutil.copyfile(file, src)
        out = Path(tmp) / (file.stem + ".gcode")
        cmd = [
            exe,
            "--export-gcode",
            "--loglevel", "2",
            "--layer-height", f"{LAYER_HEIGHT:g}",
            "--nozzle-diameter", f"{p['nozzle']:g}",
            "--filament-diameter", f"{FILAMENT_DIAMETER:g}",
            "--filament-density", f"{FILAMENT_DENSITY:g}",
            "--perimeters", str(int(perimeters)),
            "--fill-density", f"{infill_pct:g}%",
            "--bed-shape", f"0x0,{w:g}x0,{w:g}x{d:g},0x{d:g}",
            "--max-print-height", f"{h:g}",
            "--output", str(out),
            str(src),
        ]  # fmt: skip
        try:
            code, stdout, stderr = run(cmd, timeout, tmp)
        except subprocess.TimeoutExpired:
            raise SliceFailed(f"the slicer took more than {timeout:g} s") from None
        except OSError as exc:
            raise SliceFailed(f"the slicer could not run: {exc}") from None
        said = [s.strip() for s in (stdout + "\n" + stderr).splitlines() if s.strip() and not _PROGRESS.search(s)]
        if code != 0 or not out.exists():
            raise SliceFailed(f"the slicer failed (exit status {code})" + (f": {said[-1]}" if said else ""))
        numbers = parse_gcode(out.read_text(errors="replace"))
    numbers["warnings"] = said
    return numbers


def groups(parts: dict) -> dict:
    """{print file: [part or piece names]} of design.json's `parts` (the pins share their plates; a
    part cut for the bed prints as its pieces, each with a file of its own)."""
    out = {}
    for name, e in parts.items():
        if e.get("material") != "printed":
            continue
        if e.get("pieces"):
            for piece in e["pieces"]:
                out[piece["print_file"]] = [piece["name"]]
        elif e.get("print_file"):
            out.setdefault(e["print_file"], []).append(name)
    return out


def part_of(file: str) -> str:
    """The part a print file prints: 'shell_1_piece_2.3mf' -> 'shell_1', 'pins.3mf' -> 'pins'."""
    return re.sub(r"_piece_\d+$", "", file.rsplit(".", 1)[0])


def printing(files: dict, p: dict, reason: str, sliced: dict | None = None, slicer: str | None = None) -> dict:
    """design.json's `printing`: per print file in `files` ({file: [TriMesh]}) the slicer's numbers
    (`sliced`: {file: numbers}; a file without them: the estimate, with `reason` or its own)."""
    sliced = sliced or {}
    rows = {}
    for file, meshes in files.items():
        per, infill = settings_for(file)
        got = sliced.get(file)
        if isinstance(got, dict):
            row = dict(got, estimate=False)
        else:
            row = dict(estimate(meshes, per, infill, p["nozzle"]), estimate=True, reason=got or reason)
            row["warnings"] = []
        rows[file] = {"perimeters": per, "infill_pct": infill, **row}
        rows[file]["time"] = duration(rows[file]["time_s"])
        rows[file]["filament_m"] = round(rows[file]["filament_mm"] / 1000, 2)
    chosen, forms, total = _total(rows)
    return {
        "sliced": any(not r["estimate"] for r in rows.values()),
        "slicer": slicer,
        "reason": None if all(not r["estimate"] for r in rows.values()) else reason,
        "settings": {
            "layer_height_mm": LAYER_HEIGHT,
            "nozzle_mm": p["nozzle"],
            "bed_mm": list(p["bed"]),
            "filament": f"PLA, {FILAMENT_DIAMETER:g} mm, {FILAMENT_DENSITY:g} g/cm^3",
            "estimate_flow_mm3_s": config.ESTIMATE_FLOW_MM3_S,
        },
        "files": rows,
        "metamold_form": chosen,
        "forms": forms,
        "total": total,
        "warnings": [f"{f}: {w}" for f, r in rows.items() for w in r.get("warnings", [])],
    }


def _total(rows: dict) -> tuple[dict, dict, dict]:
    """({metamold_k: the faster of its two forms}, {part: its files and their time}, the total of
    what is printed: every part but the slower form of each metamold)."""
    files = {}
    for f in rows:
        files.setdefault(part_of(f), []).append(f)
    forms = {}
    for part, fs in files.items():
        t = sum(rows[f]["time_s"] for f in fs)
        forms[part] = {"files": fs, "time_s": round(t, 1), "time": duration(t)}
    chosen = {}
    for k in (1, 2):
        have = [n for n in (f"metamold_{k}", f"metamold_{k}_plate") if n in forms]
        if have:
            chosen[f"metamold_{k}"] = min(have, key=lambda n: forms[n]["time_s"])
    counted = [f for f in rows if not part_of(f).startswith("metamold_")]
    counted += [f for n in chosen.values() for f in forms[n]["files"]]
    t = sum(rows[f]["time_s"] for f in counted)
    return (
        chosen,
        forms,
        {
            "files": counted,
            "time_s": round(t, 1),
            "time": duration(t),
            "filament_g": round(sum(rows[f]["filament_g"] for f in counted), 1),
            "filament_m": round(sum(rows[f]["filament_mm"] for f in counted) / 1000, 2),
            "filament_cm3": round(sum(rows[f]["filament_cm3"] for f in counted), 2),
            "estimate": any(rows[f]["estimate"] for f in counted),
        },
    )


def slice_folder(folder: str | Path, p: dict, log: Callable[[str, object], None] | None = None) -> dict:
    """Slice every print file of a design folder (design.json's parts) and write design.json's
    `printing` (in place, atomically); a file the slicer cannot do gets the estimate with why.
    `p`: the parameters (nozzle, bed, slicer). Returns `printing`."""
    folder = Path(folder)
    doc = json.loads((folder / "design.json").read_text())
    by_file = groups(doc.get("parts") or {})
    files = {f: [read_stl(folder / f"{n}.stl") for n in names] for f, names in by_file.items()}
    exe, why = find_slicer(p.get("slicer"))
    sliced = {}
    version = slicer_version(exe) if exe else None
    for f in files:
        if exe is None:
            break
        t0 = time.perf_counter()
        per, infill = settings_for(f)
        try:
            sliced[f] = slice_file(exe, folder / f, per, infill, p, config.SLICER_TIMEOUT_S)
            sliced[f]["slice_s"] = round(time.perf_counter() - t0, 1)
        except SliceFailed as exc:
            sliced[f] = f"not sliced: {exc}"
        if log:
            log(f, sliced[f])
    out = printing(files, p, f"not sliced: {why}" if exe is None else "", sliced, version)
    doc["printing"] = out
    if doc.get("materials"):
        doc["materials"] = materials.with_filament(doc["materials"], out["total"], p)
    write_atomic(folder / "design.json", json.dumps(doc, indent=1) + "\n")
    return out


def mesh_files(parts: dict, bed: tuple | None = None) -> dict:
    """{print file: [TriMesh]} of built parts (name -> Part): what `printing` estimates (a part
    cut for the bed: each piece's file; the pins: their plates on `bed`)."""
    out = {}
    pins = [n for n, pt in parts.items() if n.startswith("pin_") and pt.material == "printed"]
    plates = pin_files(pins, [parts[n].mesh for n in pins], PIN_GAP, bed) if pins else {}
    for name, pt in parts.items():
        if pt.material != "printed":
            continue
        if name.startswith("pin_"):
            out.setdefault(plates[name], []).append(pt.mesh)
            continue
        for piece, mesh in print_pieces(name, pt.mesh, pt.plan):
            out.setdefault(f"{piece}.3mf", []).append(mesh)
    return out
