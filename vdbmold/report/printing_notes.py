"""The printing lines of the instructions: the total print time and filament of the printed parts
(design.json `printing`: sliced by PrusaSlicer, or estimated), the printer they are made for
(design.json `printer`), with what to change for another, and the walls as measured."""

from __future__ import annotations

from vdbmold import config
from vdbmold.report.design_folder import DesignFolder


def fit_text(bed: dict | None, bed_mm: list | None) -> str:
    """'; fits the 250 x 210 x 220 mm bed, turned 38.5 deg' from a part's design.json `bed`."""
    if not isinstance(bed, dict) or not bed_mm:
        return ""
    size = " x ".join(f"{float(x):g}" for x in bed_mm)
    if not bed.get("fits"):
        least = " x ".join(f"{float(x):g}" for x in bed.get("smallest_bed_mm") or [])
        return f"; DOES NOT FIT the {size} mm bed (the smallest bed that holds it: {least} mm)"
    turn = f", turned {bed['turn_deg']:g} deg about the vertical" if bed.get("turn_deg") else ""
    return f"; fits the {size} mm bed as it lies in the file{turn} ({bed.get('base', 'its flat face')} down)"


def time_and_filament(r: dict | None) -> dict:
    """A print file's time and filament as the instructions give them (design.json `printing`)."""
    if not isinstance(r, dict) or not isinstance(r.get("time_s"), (int, float)):
        return {"print_time": None, "filament": None, "estimate": None}
    est = bool(r.get("estimate"))
    return {
        "print_time": ("about " if est else "") + f"{r['time']}" + (" (estimate)" if est else " (sliced)"),
        "filament": f"{r['filament_g']:.0f} g = {r['filament_m']:.1f} m = {r['filament_cm3']:.0f} cm^3"
        + f" at {r.get('infill_pct', '?')} % infill",
        "estimate": est,
    }


def supports(bed: dict | None) -> str:
    """'; prints without supports' or '; needs supports under about 12 cm^2 of overhang' from a
    part's (or piece's) design.json `bed` as it lies."""
    if not isinstance(bed, dict) or not isinstance(bed.get("overhang_cm2"), (int, float)):
        return ""
    a = float(bed["overhang_cm2"])
    if a < 0.5:
        return "; prints without supports as it lies"
    return f"; needs supports under about {a:.0f} cm^2 that overhang more than {config.OVERHANG_DEG:g} deg as it lies"


def piece_rows(name: str, p: dict, folder: DesignFolder, material: str) -> list[dict]:
    """Rows of the print list for a part cut into pieces for the bed (design.json parts.NAME.pieces)."""
    rows = []
    n = len(p["pieces"])
    role = p.get("role") or name.replace("_", " ")
    if name.endswith("_plate"):
        role += f" (uses less material than {name[:-6]}: print one or the other)"
    files = folder.get("printing", "files") or {}
    for i, piece in enumerate(p["pieces"], start=1):
        rows.append(
            {
                "part": piece["name"],
                "file": piece["print_file"],
                "role": f"piece {i} of {n} of {role}",
                "material": p.get("print_material") or material,
                "orientation": "flat base on the bed, as placed in the file"
                + fit_text(piece.get("bed"), folder.get("printer", "bed_mm"))
                + supports(piece.get("bed")),
                "print_volume_cm3": piece.get("print_volume_cm3"),
                **time_and_filament(files.get(piece["print_file"])),
            }
        )
    return rows


def joining_lines(folder: DesignFolder) -> list[str]:
    """How to join the pieces of the parts cut for the bed (design.json parts.NAME.joints)."""
    out = []
    for name, p in folder.parts.items():
        if not p.get("pieces"):
            continue
        names = ", ".join(x["name"] for x in p["pieces"])
        out.append(
            f"{name} does not fit the bed whole: it is printed in {len(p['pieces'])} pieces ({names}). Join them "
            "before anything else: dry-fit each joint, then glue it with epoxy (or CA glue) spread along the tongue "
            "and in the groove, press it home and clamp it until the glue has set; wipe off what squeezes out on the "
            "side that touches silicone."
        )
        for j in p.get("joints") or []:
            if j.get("kind") == "tongue and groove":
                out.append(
                    f"Joint of {name}: the {j['tongue_height_mm']:g} mm tongue on {' + '.join(j['tongue_on'])} goes "
                    f"into the groove of {' + '.join(j['groove_in'])} (the joint's gap runs round the tongue, so the "
                    "glue in the groove seals it)."
                )
            else:
                out.append(
                    f"Joint of {name} between {' + '.join(j['tongue_on'])} and {' + '.join(j['groove_in'])}: plain "
                    "(the wall there is too thin for a tongue): glue it and seal the seam on both faces."
                )
    return out


def printing_lines(folder: DesignFolder) -> list[str]:
    """The total print time and filament, the metamold forms that print faster, and the slicer's
    warnings or why the numbers are estimates (design.json `printing`)."""
    pr = folder.get("printing")
    if not isinstance(pr, dict) or not isinstance(pr.get("total"), dict):
        return []
    t = pr["total"]
    how = (
        f"sliced by {pr.get('slicer')} at {pr['settings']['layer_height_mm']:g} mm layers"
        if pr.get("sliced")
        else "estimated, not sliced"
    )
    out = [
        f"In all: {'about ' if t['estimate'] else ''}{t['time']} of printing and {t['filament_g']:.0f} g "
        f"({t['filament_m']:.1f} m, {t['filament_cm3']:.0f} cm^3) of {pr['settings']['filament']} filament for "
        f"{', '.join(t['files'])} ({how})."
    ]
    forms = pr.get("forms") or {}
    for k, f in sorted((pr.get("metamold_form") or {}).items()):
        other = [g for g in (k, f"{k}_plate") if g in forms and g != f]
        if other and f in forms:
            files = ", ".join(forms[f]["files"])
            out.append(
                f"Of {k}'s two forms, {f} ({files}) prints faster ({forms[f]['time']} against "
                f"{forms[other[0]]['time']}): print that one."
            )
    if pr.get("reason"):
        out.append(
            f"The times and filament marked as estimates are {pr['reason']}; `vdbmold slice OUT` slices the parts "
            "with PrusaSlicer (tools/install_prusaslicer.sh installs it)."
        )
    out += [f"The slicer warned: {w}" for w in pr.get("warnings") or []]
    return out


def printer_lines(folder: DesignFolder) -> list[str]:
    """The printer the parts are made for (design.json `printer`), what to change for another, and
    what the wall check measured on the printed parts (measured_wall_lines)."""
    pr = folder.get("printer")
    if not isinstance(pr, dict) or not pr.get("bed_mm"):
        return []
    bed = " x ".join(f"{float(x):g}" for x in pr["bed_mm"])
    out = [
        f"The parts are made for a printer with a {bed} mm bed (width x depth x height) and a "
        f"{pr['nozzle_mm']:g} mm nozzle: no printed wall is meant to be thinner than {pr['min_wall_mm']:g} mm "
        f"({pr.get('min_wall_source', '--min-wall')}), and every rigid fit (bolts in their holes, alignment pins "
        f"in their sockets, channel pins in their holes) has a gap of {pr['clearance_mm']:g} mm.",
        "For another printer, design again with its bed and nozzle (--bed WxDxH --nozzle MM); give --clearance "
        "from a test print of a pin in a hole on that printer (larger if the fits bind, smaller if they rattle) and "
        "--min-wall if it prints thinner walls reliably; then `vdbmold slice OUT` for its print times.",
    ]
    out += measured_wall_lines(folder, float(pr["min_wall_mm"]))
    if isinstance(pr.get("shrinkage_pct"), (int, float)) and pr["shrinkage_pct"] > 0:
        out.append(
            f"The cast's shrinkage ({pr['shrinkage_pct']:g} %, --shrinkage) is built in: the cavity is "
            f"{pr['cavity_scale']:.4f} times the size asked for, so that the cured cast has that size."
        )
    return out


def measured_wall_lines(folder: DesignFolder, min_wall: float) -> list[str]:
    """What the wall check measured on the printed parts (design.json `parts.NAME.walls`): the share
    of each part's surface thinner than --min-wall and the thinnest, said as it is."""
    walls = {
        n: p["walls"]
        for n, p in folder.parts.items()
        if p.get("material") == "printed" and isinstance(p.get("walls"), dict) and p["walls"].get("samples")
    }
    if not walls:
        return []
    worst = max(walls, key=lambda n: walls[n].get("share_below_minimum") or 0.0)
    w = walls[worst]
    if not w.get("share_below_minimum"):
        return [
            f"Measured: no printed part has a wall thinner than {min_wall:g} mm (rays from {w['samples']} points of each)."
        ]
    shares = [v.get("share_below_minimum") or 0.0 for v in walls.values()]
    at = ", ".join(f"{x:.1f}" for x in w.get("thinnest_at") or [])
    return [
        f"Measured (rays from {w['samples']} points of each printed part): {min(shares):.2%} to {max(shares):.2%} "
        f"of a part's surface is thinner than {min_wall:g} mm, the most on {worst} (its thinnest {w['thinnest_mm']:.2f} "
        f"mm at ({at}) mm): edges where two faces meet at less than a right angle, which the slicer prints as thin "
        "as it can or leaves out; look for them in its preview."
    ]
