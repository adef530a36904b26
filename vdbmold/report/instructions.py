"""The casting instructions of a design: what to print, then the numbered steps to make the cast.

Built from a design folder alone (`folder.DesignFolder`), as text a maker can follow: every
number carries its unit (mm, ml, g, cm^3), every direction is given in the model's own axes (the
x, y, z of the input file) both as a vector and in words. `markdown` writes INSTRUCTIONS.md; the
report shows the same steps (report.sections), so the two never disagree.

Before the printable parts exist (the fabrication stage), the steps are the same but what only
the parts can say (the files to print, the pull directions of the printed parts, the closure) is
marked as coming with the parts, and the volumes come from the voxel design.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from vdbmold import config
from vdbmold.params import defaults
from vdbmold.parts import materials
from vdbmold.report.design_folder import DesignFolder
from vdbmold.report.printing_notes import (
    fit_text,
    joining_lines,
    piece_rows,
    printer_lines,
    printing_lines,
    supports,
    time_and_filament,
)
from vdbmold.report.shopping import shopping, weigh_line

#: What a printed part is for, by name prefix; the suggested material and settings.
PRINT_ADVICE = {
    "shell": "PLA or PETG, {0} or more perimeters, {1} % infill or more (the shell must not flex under the resin)",
    "metamold": "PLA or PETG, {0} perimeters, {1} % infill; sand the faces the silicone touches if you want them glossy",
    "pins": "PLA or PETG, {0} perimeters, {1} % infill",
}
FALLBACK_ADVICE = "PLA or PETG"
#: The order of the printed parts in the list (then any others, alphabetically).
PRINT_ORDER = ("shell_1", "metamold_1", "metamold_1_plate", "shell_2", "metamold_2", "metamold_2_plate")
#: What stands where a fact only the parts can give is missing.
LATER = "(comes with the parts: not built in this design yet)"


@dataclass
class Step:
    """One numbered step: a title, its lines (plain text with units), an optional picture."""

    title: str
    items: list = field(default_factory=list)
    figure: str | None = None  # path of a PNG relative to the design folder
    caption: str = ""


@dataclass
class Instructions:
    prints: list  # rows {part, file, role, material, orientation, print_volume_cm3}
    steps: list  # [Step]
    facts: dict  # the numbers the steps use (silicone_ml, silicone_g, resin_ml, density, materials)
    notes: list  # what is missing or estimated
    shopping: list = field(default_factory=list)  # what to buy: grams of A and B, filament, costs


# --- numbers and directions in words ---------------------------------------------------------------


def vec(v: ArrayLike, digits: int = 2) -> str:
    """(+0.12, -0.99, +0.00)"""
    return "(" + ", ".join(f"{x:+.{digits}f}" for x in np.asarray(v, dtype=np.float64)) + ")"


def pos(p: ArrayLike) -> str:
    """(12.3, -4.5, 67.0) mm"""
    return "(" + ", ".join(f"{x:.1f}" for x in np.asarray(p, dtype=np.float64)) + ") mm"


def direction_words(v: ArrayLike, up: bool = True) -> str:
    """A unit vector in the model's axes, in words: '+y up, tilted 35 deg towards +z' (or, with
    `up` false, '+y, tilted 35 deg towards +z')."""
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    if not n > 0:
        return "no direction"
    v = v / n
    a = int(np.argmax(np.abs(v)))
    main = f"{'+' if v[a] > 0 else '-'}{'xyz'[a]}"
    tilt = float(np.degrees(np.arccos(min(1.0, abs(v[a])))))
    if tilt < 3:
        return f"{main} straight up" if up else main
    rest = v.copy()
    rest[a] = 0
    b = int(np.argmax(np.abs(rest)))
    return f"{main}{' up' if up else ''}, tilted {tilt:.0f} deg towards {'+' if rest[b] > 0 else '-'}{'xyz'[b]}"


def along(v: ArrayLike) -> str:
    """'along (+0.00, +0.00, -1.00) (-z)'"""
    return f"along {vec(v)} ({direction_words(v, up=False)})"


def up_phrase(v: ArrayLike) -> str:
    """'up = (+0.00, +1.00, +0.00) in the model's axes (+y straight up)'"""
    return f"up = {vec(v)} in the model's axes ({direction_words(v)})"


def _num(x: object) -> float | None:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if np.isfinite(x) else None


# --- what the folder says ---------------------------------------------------------------------------


def facts(folder: DesignFolder) -> dict:
    """Volumes, masses and densities the instructions state, each with where it came from."""
    fab = folder.fabrication
    density = _num(fab.get("silicone_density_g_ml")) or config.SILICONE_DENSITY_G_ML
    out = {
        "density_g_ml": density,
        "density_source": "design.json fabrication"
        if _num(fab.get("silicone_density_g_ml"))
        else "a typical platinum-cure silicone (use your silicone's datasheet)",
        "silicone": {},
    }
    pieces = {p.get("side"): p for p in folder.pieces()}
    for k in (1, 2):
        part = folder.parts.get(f"silicone_{k}", {})
        ml = _num(part.get("silicone_ml")) or _num(part.get("volume_cm3"))
        src = f"silicone_{k}.stl" if ml is not None else None
        if ml is None and _num(pieces.get(k, {}).get("volume")) is not None:
            ml = pieces[k]["volume"] / 1000.0
            src = "the voxel design"
        g = _num(part.get("silicone_g"))
        out["silicone"][k] = {
            "ml": ml,
            "g": g if g is not None else (ml * density if ml is not None else None),
            "source": src,
        }
    resin = _num(fab.get("resin_ml"))
    src = "design.json fabrication"
    if resin is None and _num(folder.get("solid", "volume_mm3")) is not None:
        resin = folder.get("solid", "volume_mm3") / 1000.0
        src = "the object's volume (the pour channels add a little)"
    out["resin_ml"], out["resin_source"] = resin, src if resin is not None else None
    out["materials"] = _materials(folder, out)
    return out


def _materials(folder: DesignFolder, fx: dict) -> dict:
    """design.json's `materials` (materials.summary), or the same made from the volumes stated here
    and the folder's parameters for a folder written before it existed."""
    doc = folder.get("materials")
    if isinstance(doc, dict) and isinstance(doc.get("silicone"), dict):
        return doc
    pm = dict(folder.get("parameters", default={}) or {})
    pm["silicone_density"] = fx["density_g_ml"]
    known = {k: v for k, v in pm.items() if k in ("mix_ratio", "resin_mix_ratio") and isinstance(v, list)}
    pm = {k: v for k, v in pm.items() if k not in ("mix_ratio", "resin_mix_ratio")} | known
    vols = {r["part"]: r["print_volume_cm3"] for r in printed_parts(folder)}
    d = _num(pm.get("filament_density")) or defaults()["filament_density"]
    ml = {k: fx["silicone"][k]["ml"] for k in (1, 2)}
    g = materials.filament_grams(vols, d)
    return materials.rounded(
        materials.summary(ml, fx["resin_ml"], g, pm, filament_plates_g=materials.filament_grams(vols, d, True))
    )


def openings(folder: DesignFolder, part: str) -> tuple[list[dict], list[dict]]:
    """Pour holes and vents of `part` ('silicone_1', 'silicone_2', 'resin'): two lists of
    {position, direction?, diameter_mm?}. From the fabrication (the real holes) where it has
    them, else from the pouring stage's design.json `vents` (the points where they belong)."""
    fab = folder.fabrication
    holes = [h for h in fab.get("pour_holes") or [] if isinstance(h, dict) and h.get("part") == part]
    vents = [h for h in fab.get("vents") or [] if isinstance(h, dict) and h.get("part") == part]
    if holes or vents:
        return holes, vents
    vs = [v for v in folder.get("vents", default=[]) or [] if isinstance(v, dict) and v.get("part") == part]
    return ([v for v in vs if v.get("kind") == "pour hole"], [v for v in vs if v.get("kind") == "vent"])


def _opening(h: dict) -> str:
    s = f"at {pos(h['position'])}" if h.get("position") is not None else ""
    if _num(h.get("diameter_mm")):
        s += f", {h['diameter_mm']:.0f} mm across"
    return s


def printed_parts(folder: DesignFolder) -> list[dict]:
    """Rows of the print list: every printed part in the folder (design.json parts, or files)."""
    parts = folder.parts
    names = [
        n
        for n, p in parts.items()
        if (p.get("material") == "printed" or n.startswith(("shell", "metamold"))) and not n.startswith("pin_")
    ]
    for n in PRINT_ORDER:  # files present without an entry
        if n not in names and (folder.has(f"{n}.stl") or folder.has(f"{n}.3mf")):
            names.append(n)
    names.sort(key=lambda n: (PRINT_ORDER.index(n) if n in PRINT_ORDER else len(PRINT_ORDER), n))
    rows = []
    for n in names:
        p = parts.get(n, {})
        if p.get("pieces"):
            rows += piece_rows(n, p, folder, _advice(n.split("_")[0]))
            continue
        f = p.get("print_file") or (f"{n}.3mf" if folder.has(f"{n}.3mf") else p.get("file") or f"{n}.stl")
        up = (p.get("print_orientation") or {}).get("up") if isinstance(p.get("print_orientation"), dict) else None
        orient = (
            "flat base on the bed, as placed in the file" + (f"; {up_phrase(up)}" if up is not None else "")
            if f.endswith(".3mf") or up is not None
            else "flat base on the bed"
        )
        kind = n.split("_")[0]
        role = p.get("role") or n.replace("_", " ")
        if n.endswith("_plate"):
            role += f" (uses less material than {n[:-6]}: print one or the other)"
        rows.append(
            {
                "part": n,
                "file": f,
                "role": role,
                "material": p.get("print_material") or _advice(kind),
                "orientation": orient
                + fit_text(p.get("bed"), folder.get("printer", "bed_mm"))
                + supports(p.get("bed")),
                "print_volume_cm3": _num(p.get("print_volume_cm3")),
                **time_and_filament((folder.get("printing", "files") or {}).get(f)),
            }
        )
    plates = {}  # the pins: a row per plate
    for n, p in parts.items():
        if n.startswith("pin_"):
            plates.setdefault(p.get("print_file") or "pins.3mf", []).append(p)
    for f, pins in sorted(plates.items()):
        where = "all on one plate" if len(plates) == 1 else f"on plate {f} of {len(plates)}"
        rows.append(
            {
                "part": f.rsplit(".", 1)[0],
                "file": f,
                "role": f"{len(pins)} channel pin(s), {where} (they plug the pour hole and vents)",
                "material": _advice("pins"),
                "orientation": "lying on the bed, as placed in the file",
                "print_volume_cm3": sum(_num(p.get("print_volume_cm3")) or 0 for p in pins),
                **time_and_filament((folder.get("printing", "files") or {}).get(f)),
            }
        )
    return rows


def _advice(kind: str) -> str:
    """The material, perimeters and infill advised for a kind of printed part (shell, metamold,
    pins), the slicer's settings too (config.PRINT_SETTINGS)."""
    if kind not in PRINT_ADVICE:
        return FALLBACK_ADVICE
    return PRINT_ADVICE[kind].format(*config.PRINT_SETTINGS[kind])


def _pull(folder: DesignFolder, name: str) -> np.ndarray | None:
    p = folder.parts.get(name, {}).get("pull_direction")
    return np.asarray(p, dtype=np.float64) if p is not None else None


def _ml(x: float | None) -> str:
    return f"{x:.0f} ml" if x is not None else "(unknown volume)"


def build(folder: DesignFolder, figures: dict | None = None) -> Instructions:
    """The instructions of a design folder. `figures` maps picture keys to paths relative to the
    folder ('silicone_1', 'silicone_2', 'resin', 'object_parting', 'parts'); a step shows its
    picture only when it is there."""
    figures = dict(figures or {})
    if folder.has("parts.png"):
        figures.setdefault("parts", "parts.png")
    fx = facts(folder)
    notes = []
    if not folder.parts_built:
        notes.append(
            "The printable parts (shells, metamolds) are not built in this design folder yet: the steps "
            "below say what to do with them, and the volumes come from the voxel design."
        )
    rows = printed_parts(folder)
    steps = [_print_step(rows, figures, folder)]
    for k in (1, 2):
        steps += [_assemble_step(k), _pour_silicone_step(folder, k, fx, figures)]
    steps += [
        _cure_step(),
        _demould_silicone_step(folder),
        _seat_step(),
        Step(
            "Close the mold",
            fx_closure(folder),
            figures.get("object_parting"),
            "the object with its parting line: where the two silicone pieces meet",
        ),
        _pour_resin_step(folder, fx, figures),
        _demould_cast_step(folder),
    ]
    return Instructions(rows, steps, fx, notes, shopping(fx))


def _print_step(rows: list, figures: dict, folder: DesignFolder | None = None) -> Step:
    """Print the parts: one line per printed part (file, role, material, orientation, volume,
    print time and filament), the total, the faster form of each metamold, and the printer."""
    items = [
        f"{r['file']}: {r['role']}; {r['material']}; {r['orientation']}"
        + (
            f"; {r['print_time']}; filament {r['filament']}"
            if r.get("print_time")
            else (f"; {r['print_volume_cm3']:.0f} cm^3 solid" if r["print_volume_cm3"] else "")
        )
        for r in rows
    ]
    if folder is not None:
        items += joining_lines(folder) + printing_lines(folder) + printer_lines(folder)
    return Step(
        "Print the parts",
        items or [f"shell_1, metamold_1, shell_2, metamold_2 {LATER}"],
        figures.get("parts"),
        "every part, exploded",
    )


def _assemble_step(k: int) -> Step:
    """Assemble shell half k with metamold k: the container silicone piece k is cast in."""
    shell, meta = f"shell_{k}", f"metamold_{k}"
    return Step(
        f"Assemble shell half {k} with metamold {k}",
        [
            f"Fit {meta} into {shell}: together they close the space where silicone piece {k} is cast "
            f"(the metamold's thin walls make the slits of the membranes).",
            "Seal the joint from outside with clay or hot glue, so that silicone cannot leak.",
            "Silicone does not stick to PLA or PETG; a thin coat of mold release makes demoulding easier.",
        ],
    )


def _pour_silicone_step(folder: DesignFolder, k: int, fx: dict, figures: dict) -> Step:
    """Mix and pour silicone piece k: how much (ml, g), which way up, the pour hole and vents."""
    up = folder.get("directions", "silicone", k - 1, "up")
    s = fx["silicone"][k]
    ext = fx["density_g_ml"]
    holes, vents = openings(folder, f"silicone_{k}")
    mix = s["ml"] * (1 + config.MIX_ALLOWANCE) if s["ml"] is not None else None
    lines = [
        f"Silicone piece {k}: {_ml(s['ml'])}"
        + (f" = {s['g']:.0f} g at {ext:.2f} g/ml" if s["g"] is not None else "")
        + (f" (from {s['source']})" if s["source"] else "")
        + (f"; mix about {mix:.0f} ml ({mix * ext:.0f} g) for what stays in the cup" if mix else "")
        + ".",
        weigh_line(
            "silicone",
            fx["materials"]["silicone"]["pieces"][k - 1],
            fx["materials"]["silicone"]["mix_ratio"],
            "--mix-ratio",
        ),
        "Stir parts A and B together slowly and degas if you can.",
    ]
    if up is not None:
        lines.append(
            f"Hold the assembly with {up_phrase(up)}: every air pocket of the cavity then has a way up "
            "(the picture shows the piece this way up)."
        )
    for h in holes:
        lines.append(
            f"Pour slowly into the pour hole {_opening(h)}, in a thin stream, until the silicone rises in every vent."
        )
    if not holes:
        lines.append("Pour slowly into the pour hole at the top, in a thin stream.")
    for v in vents:
        lines.append(f"Vent {_opening(v)}: leave it open; air escapes there.")
    if not vents:
        lines.append("No other vent is needed with this side up: no air is trapped.")
    return Step(
        f"Mix and pour silicone piece {k}",
        lines,
        figures.get(f"silicone_{k}"),
        f"silicone piece {k}: its outside, its parting face with the slits (red), and as poured",
    )


def _cure_step() -> Step:
    return Step(
        "Let the silicone cure",
        [
            "Leave both assemblies still, at room temperature, for the cure time on the silicone's datasheet "
            "(often 4 to 24 h); do not demould early.",
        ],
    )


def _demould_silicone_step(folder: DesignFolder) -> Step:
    """Take each metamold and shell half off its silicone piece, along its pull direction."""
    lines = []
    for k in (1, 2):
        for name, what in ((f"metamold_{k}", f"metamold {k}"), (f"shell_{k}", f"shell half {k}")):
            p = _pull(folder, name)
            lines.append(
                f"Take {what} off silicone piece {k} "
                + (f"by pulling it {along(p)}" if p is not None else "(its pull direction comes with the parts)")
                + "."
            )
    lines.append(
        "Flex the silicone to open its slits where a metamold wall formed them; check that no part of "
        "the silicone tore."
    )
    return Step("Demould the silicone pieces", lines)


def _seat_step() -> Step:
    return Step(
        "Put both silicone pieces in their shells",
        [
            "Silicone piece 1 goes back into shell half 1, piece 2 into shell half 2, each seated the way it was cast.",
            "Close every slit: press its faces together so that resin cannot enter.",
        ],
    )


def _pour_resin_step(folder: DesignFolder, fx: dict, figures: dict) -> Step:
    """Mix and pour the resin: how much (ml), which way up, the pour hole and the vents."""
    up = folder.get("directions", "resin", "up")
    holes, vents = openings(folder, "resin")
    r = fx["resin_ml"]
    lines = [
        f"Resin: {_ml(r)}"
        + (f" (from {fx['resin_source']})" if fx["resin_source"] else "")
        + (f"; mix about {r * (1 + config.MIX_ALLOWANCE):.0f} ml" if r is not None else "")
        + ".",
        weigh_line("resin", fx["materials"]["resin"], fx["materials"]["resin"]["mix_ratio"], "--resin-mix-ratio"),
    ]
    if up is not None:
        lines.append(f"Hold the closed mold with {up_phrase(up)}.")
    for h in holes:
        lines.append(f"Pour into the pour hole {_opening(h)}, slowly, until resin shows in every vent.")
    for v in vents:
        lines.append(
            f"Vent {_opening(v)}: an air pocket of the cavity; it must be open to the top"
            + (
                " (drill it through the silicone and the shell if the parts have no hole there)"
                if not folder.fabrication.get("vents")
                else ""
            )
            + "."
        )
    return Step("Mix and pour the resin", lines, figures.get("resin"), "the cast as poured: pour hole black, vents red")


def _demould_cast_step(folder: DesignFolder) -> Step:
    """Open the shells along their pull directions, peel each silicone piece off the cast."""
    lines = ["Let the resin cure as its datasheet says."]
    for k in (1, 2):
        p = _pull(folder, f"shell_{k}")
        lines.append(f"Open shell half {k}" + (f": pull it {along(p)}" if p is not None else "") + ".")
    for k in (1, 2):
        d = folder.parting_direction(k)
        lines.append(
            f"Peel silicone piece {k} off the cast"
            + (f" {along(d)}, its parting direction" if d is not None else "")
            + ", opening its slits to free the parts of the cast they wrap."
        )
    lines.append("Cut off the sprue and the vent stubs.")
    return Step("Demould the cast", lines)


def fx_closure(folder: DesignFolder) -> list[str]:
    """The lines of 'close the mold': pins, bolts or a clamp, from the fabrication's closure."""
    c = folder.fabrication.get("closure")
    lines = [
        "Put the two shell halves together, silicone faces meeting; the registration bumps of the silicone "
        "let them seat one way only."
    ]
    if not isinstance(c, dict):
        lines.append("Hold them together with clamps or strong tape (the closure of the shells comes with the parts).")
        return lines
    pins = [p for p in c.get("pins") or [] if isinstance(p, dict)]
    bolts = [b for b in c.get("bolts") or [] if isinstance(b, dict)]
    if pins:
        lines.append(f"Align the halves on the {len(pins)} pin(s): " + "; ".join(_opening(p) for p in pins) + ".")
    if c.get("kind") == "bolts" and bolts:
        lines.append(
            f"Bolt them with {len(bolts)} bolt(s): "
            + "; ".join(
                (f"M{b['diameter_mm']:.0f} " if _num(b.get("diameter_mm")) else "")
                + _opening({"position": b.get("position")})
                for b in bolts
            )
            + "; tighten evenly, firmly but not so hard that the shells bend."
        )
    else:
        lines.append("Clamp them together around the seam, evenly.")
    return lines


# --- INSTRUCTIONS.md ----------------------------------------------------------------------------------


def markdown(folder: DesignFolder, ins: Instructions) -> str:
    """INSTRUCTIONS.md: the print list, then the numbered steps (pictures as relative links)."""
    out = [
        f"# Casting instructions: {folder.name}",
        "",
        f"Made by vdbmold {folder.get('vdbmold', default='?')} from the design in this folder "
        "(`report.html` shows the same steps with the design report). Lengths in mm, volumes in ml "
        "(1 ml = 1 cm^3), masses in g; directions are unit vectors in the model's own axes (the x, y, z of "
        "the input file), and 'up' is the direction that points up while pouring.",
        "",
    ]
    for n in ins.notes:
        out += [f"> {n}", ""]
    out += ["## What to print", ""]
    if ins.prints:
        out += [
            "| file | part | material | orientation | print volume | print time | filament |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in ins.prints:
            vol = f"{r['print_volume_cm3']:.0f} cm^3" if r["print_volume_cm3"] else "-"
            out.append(
                f"| `{r['file']}` | {r['role']} | {r['material']} | {r['orientation']} | {vol} | "
                f"{r.get('print_time') or '-'} | {r.get('filament') or '-'} |"
            )
    else:
        out.append("Parts not built: no printable part is in this folder yet.")
    out += ["", "## What to buy", ""]
    out += [f"- {line}" for line in ins.shopping]
    out += ["", "## Steps", ""]
    for i, s in enumerate(ins.steps, 1):
        out.append(f"{i}. **{s.title}.**")
        for line in s.items:
            out.append(f"   - {line}")
        if s.figure:
            out.append(f"\n   ![{s.caption or s.title}]({s.figure})")
        out.append("")
    return "\n".join(out).rstrip() + "\n"
