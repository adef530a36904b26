"""The printing lines of the instructions: the total print time and filament of the printed parts
(design.json `printing`: sliced by PrusaSlicer, or estimated) and the printer they are made for
(design.json `printer`), with what to change for another."""

from __future__ import annotations

from vdbmold.report.design_folder import DesignFolder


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
    files = pr.get("files") or {}
    for k, f in sorted((pr.get("metamold_form") or {}).items()):
        other = [g for g in (f"{k}.3mf", f"{k}_plate.3mf") if g in files and g != f]
        if other:
            out.append(
                f"Of {k}'s two forms, {f} prints faster ({files[f]['time']} against {files[other[0]]['time']}): "
                "print that one."
            )
    if pr.get("reason"):
        out.append(
            f"The times and filament marked as estimates are {pr['reason']}; `vdbmold slice OUT` slices the parts "
            "with PrusaSlicer (tools/install_prusaslicer.sh installs it)."
        )
    out += [f"The slicer warned: {w}" for w in pr.get("warnings") or []]
    return out


def printer_lines(folder: DesignFolder) -> list[str]:
    """The printer the parts are made for (design.json `printer`) and what to change for another."""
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
    if isinstance(pr.get("shrinkage_pct"), (int, float)) and pr["shrinkage_pct"] > 0:
        out.append(
            f"The cast's shrinkage ({pr['shrinkage_pct']:g} %, --shrinkage) is built in: the cavity is "
            f"{pr['cavity_scale']:.4f} times the size asked for, so that the cured cast has that size."
        )
    return out
