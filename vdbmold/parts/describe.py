"""design.json's `parts` (one entry per part: its file, material, volume, counts, boolean path,
print pose or pour direction, walls) and `fabrication` (materials, channels, closure, thinnest
walls, fidelity, fill, containers and every check of the parts); docs/method.md, "The parts"."""

from __future__ import annotations

import numpy as np

from vdbmold.parts import bed as bed_mod
from vdbmold.parts import split
from vdbmold.parts.export import PIN_GAP, bed_pose
from vdbmold.parts.meshes import MeshCounts, counts
from vdbmold.parts.part import Part, object_mesh
from vdbmold.state import Design


def describe(design: Design, parts: dict, report: dict, chk: list, det: dict) -> tuple[dict, dict]:
    """design.json's `parts` and `fabrication`, from the parts and the report of build and the
    checks and details of verify. Returns (parts, fabrication)."""
    out = {name: _part_entry(design, name, pt, report, det) for name, pt in parts.items()}
    pins = [n for n in parts if n.startswith("pin_")]
    files = bed_mod.pin_files(pins, [parts[n].mesh for n in pins], PIN_GAP, design.params["bed"]) if pins else {}
    for n, f in files.items():
        out[n]["print_file"] = f
    return out, _fabrication(design, report, chk, det)


def _part_entry(design: Design, name: str, pt: Part, report: dict, det: dict) -> dict:
    """One part's entry of design.json's `parts`."""
    m = pt.mesh
    c = counts(m)
    bb = m.bounds()
    e = {
        "file": f"{name}.stl",
        "role": pt.role,
        "material": pt.material,
        "volume_cm3": round(c.volume / 1000, 3),
        "bbox_mm": [[round(x, 2) for x in bb[0]], [round(x, 2) for x in bb[1]]],
        "faces": int(len(m.faces)),
        "boolean": {"path": pt.path, "why": pt.why},
        "checks": c.to_dict(),
    }
    e.update(pt.info)
    if pt.material == "silicone":
        _silicone(e, design, name, c, det)
    else:
        _printed(e, name, pt, c, design.params["bed"])
    if name.startswith("shell_"):
        pull = report["pull"][name]
        e["pull_direction"] = pull["direction"]
        e["negative_draft_mm2"] = pull["negative_draft_mm2"]
        e["worst_draft_deg"] = pull["worst_draft_deg"]
    if name.startswith("metamold_"):
        k = int(name.split("_")[1])
        e["pull_direction"] = list(-np.asarray(design.parting.d1 if k == 1 else design.parting.d2, float))
        e["demould"] = (
            f"pull the channel pins, unbolt and lift shell {k} off, then peel silicone piece {k} off "
            "this metamold the way it will come off the cast: it opens along its slits and the "
            "membrane walls slide out"
        )
    if "walls" in det and name in det["walls"]:
        e["walls"] = det["walls"][name]
    return e


def _silicone(e: dict, design: Design, name: str, c: MeshCounts, det: dict) -> None:
    """A silicone piece's entry: its silicone, the direction it is poured and pulled along, and
    verify's details of it."""
    p = design.params
    ml = c.volume / 1000
    e["silicone_ml"] = round(ml, 2)
    e["silicone_g"] = round(ml * p["silicone_density"], 1)
    k = int(name[-1])
    e["pour_up"] = list(design.pouring["silicone"][k - 1]["up"])
    e["pull_direction"] = list(design.parting.d1 if k == 1 else design.parting.d2)
    e.update(det.get(name, {}))


def _printed(e: dict, name: str, pt: Part, c: MeshCounts, bed: tuple) -> None:
    """A printed part's entry: its print file, volume, size, the face it lies on and how it fits
    the bed (the pins: each on its own; `describe` names their plate's file)."""
    pose = bed_pose(pt.mesh, None if name.startswith("pin_") else bed)
    e["print_file"] = "pins.3mf" if name.startswith("pin_") else f"{name}.3mf"
    e["print_volume_cm3"] = round(c.volume / 1000, 3)
    e["print_size_mm"] = [round(float(x), 1) for x in (*pose.footprint, pose.height)]
    e["print_orientation"] = {
        "base_normal": [round(float(x), 4) for x in pose.down],
        "note": "the part lies on this face of its own (outward normal, design frame)",
    }
    if not name.startswith("pin_"):
        e["bed"] = _on_bed(pt.mesh, pose)
        _pieces(e, pt, bed)


def _on_bed(mesh, pose) -> dict:
    """A printed part's (or piece's) `bed` entry: how it lies and fits, and its overhangs."""
    out = pose.to_dict()
    out["overhang_cm2"] = round(bed_mod.overhang_mm2(mesh, pose) / 100, 2)
    return out


def _pieces(e: dict, pt: Part, bed: tuple) -> None:
    """A printed part cut for the bed (its print plan, parts/split.py): its pieces (each with
    its files, volume, size and pose) and their joints in place of one print file."""
    pl = pt.plan
    if pl is None:
        return
    if not pl.fits:
        e["split_why"] = pl.why
    if not pl.pieces:
        return
    e["print_file"] = None
    e["split"] = split.plan_text(pl)
    e["pieces"] = []
    for n, m in pl.pieces:
        pose = bed_pose(m, bed)
        e["pieces"].append(
            {
                "name": n,
                "file": f"{n}.stl",
                "print_file": f"{n}.3mf",
                "print_volume_cm3": round(counts(m).volume / 1000, 3),
                "print_size_mm": [round(float(x), 1) for x in (*pose.footprint, pose.height)],
                "bed": _on_bed(m, pose),
            }
        )
    e["joints"] = [j.to_dict() for j in pl.joints]


def _fabrication(design: Design, report: dict, chk: list, det: dict) -> dict:
    """design.json's `fabrication`."""
    p = design.params
    obj_cm3 = (
        counts(object_mesh(design)).volume / 1000 if design.mesh.clean else design.solid_report["volume_mm3"] / 1000
    )
    channels_cm3 = (
        sum(np.pi * (c["diameter_mm"] / 2) ** 2 * c["length_mm"] for c in report["channels"] if c["part"] == "resin")
        / 1000
    )
    return {
        "silicone_density_g_ml": p["silicone_density"],
        "resin_density_g_ml": p["resin_density"],
        "resin_ml": round(obj_cm3, 2),
        "resin_with_channels_ml": round(obj_cm3 + channels_cm3, 2),
        "resin_g": round(obj_cm3 * p["resin_density"], 1),
        "resin_up": list(design.pouring["resin"]["up"]),
        "pour_holes": [c for c in report["channels"] if c["kind"] == "pour hole"],
        "vents": [c for c in report["channels"] if c["kind"] == "vent"],
        "closure": {
            "kind": "bolts",
            "bolt_diameter_mm": p["bolt_diameter"],
            "flange_width_mm": p["flange_width"],
            "bolts": [f for f in report["fasteners"] if f["kind"] == "bolt"],
            "pins": [f for f in report["fasteners"] if f["kind"] == "pin"],
            "bolt_length_mm": round(2 * p["shell_thickness"] + 10, 1),
        },
        "shell_separation": report["shell_separation"],
        "prism": report["prism"],
        "registration": report["registration"],
        "membrane_wall_mm": p["membrane_wall"],
        "thinnest": _thinnest(det.get("walls", {})),
        "fidelity": det.get("fidelity"),
        "fill": det.get("fill"),
        "overlaps_mm3": det.get("overlaps_mm3"),
        "containers": det.get("containers"),
        "assembly": det.get("assembly"),
        "checks": chk,
        "ok": all(c["ok"] for c in chk),
        "grid": report["fab_grid"],
    }


def _thinnest(walls: dict) -> dict:
    """The thinnest silicone and printed walls of all parts (verify's walls)."""
    sil = [w for n, w in walls.items() if n.startswith("silicone") and w.get("thinnest_mm") is not None]
    prn = [w for n, w in walls.items() if not n.startswith("silicone") and w.get("thinnest_mm") is not None]
    thin_s = min(sil, key=lambda w: w["thinnest_mm"]) if sil else {}
    thin_p = min(prn, key=lambda w: w["thinnest_mm"]) if prn else {}
    return {
        "silicone_mm": thin_s.get("thinnest_mm"),
        "silicone_at": thin_s.get("thinnest_at"),
        "silicone_p1_mm": thin_s.get("p1_mm"),
        "printed_mm": thin_p.get("thinnest_mm"),
        "printed_at": thin_p.get("thinnest_at"),
        "printed_p1_mm": thin_p.get("p1_mm"),
    }
