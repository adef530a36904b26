"""The numbers the report shows: a number with its unit, the release proof per silicone piece
(Betti numbers of the voxel piece, the Euler characteristic of its cast mesh) and the rows of the
metrics table, each with where it comes from.
"""

from __future__ import annotations

import os

import numpy as np
import trimesh

from vdbmold.params import ratio_text
from vdbmold.report import instructions, shopping
from vdbmold.report.design_folder import DesignFolder
from vdbmold.report.instructions import Instructions

#: metric rows that measure the run, not the design (marked as such: the determinism test skips them)
RUN_METRICS = ("peak memory",)


def with_unit(x: object, fmt: str = "{:.1f}", unit: str = "") -> str:
    """`x` formatted with `fmt`, then its unit; "n/a" when it is not a finite number."""
    try:
        x = float(x)
    except (TypeError, ValueError):
        return "n/a"
    if not np.isfinite(x):
        return "n/a"
    return fmt.format(x) + (f" {unit}" if unit else "")


def divided(x: object, d: float) -> float | None:
    """x / d, or None when x is not a number."""
    try:
        return float(x) / d
    except (TypeError, ValueError):
        return None


def euler_of(path: str | os.PathLike) -> tuple[int, int, bool]:
    """(Euler characteristic V - E + F, bodies, closed) of a mesh file, vertices merged."""
    m = trimesh.load(path, force="mesh")
    return int(m.euler_number), int(len(m.split(only_watertight=False))), bool(m.is_watertight)


def release_rows(folder: DesignFolder) -> list[dict]:
    """Per silicone piece: Betti numbers of the voxel piece with its cuts, and the cast mesh's
    Euler characteristic where silicone_k.stl exists (a closed ball's surface has 2). Read once
    per folder (the summary and the release section both show them)."""
    cached = getattr(folder, "_release_rows", None)
    if cached is not None:
        return cached
    rows = []
    for p in folder.pieces():
        k = p.get("side")
        b = p.get("betti") or []
        row = {
            "piece": k,
            "betti": b,
            "ball": list(b) == [1, 0, 0],
            "euler_voxels": (b[0] - b[1] + b[2]) if len(b) == 3 else None,
            "volume_ml": _ml(p.get("volume")),
        }
        part = folder.parts.get(f"silicone_{k}", {})
        checks = part.get("checks") if isinstance(part.get("checks"), dict) else {}
        if folder.has(f"silicone_{k}.stl"):
            e, bodies, closed = euler_of(folder.path / f"silicone_{k}.stl")
            row["mesh"] = {
                "euler": e,
                "bodies": bodies,
                "closed": closed,
                "file": f"silicone_{k}.stl",
                "recorded_euler": checks.get("euler"),
                "bores": part.get("bores"),
                "euler_plugged": part.get("euler_channels_plugged"),
            }
        rows.append(row)
    folder._release_rows = rows
    return rows


def _ml(v: object) -> float | None:
    """mm^3 as ml."""
    try:
        return float(v) / 1000.0
    except (TypeError, ValueError):
        return None


def metric_rows(folder: DesignFolder, ins: Instructions) -> list[tuple[str, str, str]]:
    """(quantity, value with unit, where it comes from) for the metrics table."""
    return (
        _surface_rows(folder)
        + _volume_rows(ins)
        + _pouring_rows(folder)
        + _fabrication_rows(folder, ins)
        + _grid_rows(folder)
    )


def _surface_rows(folder: DesignFolder) -> list[tuple[str, str, str]]:
    """The surface hidden from the parting directions, the parting surface and the membranes."""
    g = folder.get
    rows = []
    obj = folder.object_mesh
    area = None
    if obj is not None:
        tri = obj[0][obj[1]]
        area = float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum() / 2)
    hid = g("directions", "hidden_area_fraction")
    rows.append(
        (
            "surface hidden from both parting directions",
            with_unit(hid * 100 if hid is not None else None, "{:.1f}", "%")
            + (f" (about {hid * area / 100:.1f} cm^2 of {area / 100:.0f} cm^2)" if hid is not None and area else ""),
            "parting stage",
        )
    )
    bs = g("directions", "best_single", "hidden_area_fraction")
    if bs is not None:
        rows.append(("hidden from the best single direction", with_unit(bs * 100, "{:.1f}", "%"), "parting stage"))
    rows.append(
        ("parting surface area", with_unit(divided(g("metrics", "parting_area"), 100), "{:.1f}", "cm^2"), "cut mesh C")
    )
    rows.append(
        ("membrane area", with_unit(divided(g("metrics", "membrane_area"), 100), "{:.1f}", "cm^2"), "cut mesh C")
    )
    rows.append(("membranes", f"{g('metrics', 'membrane_count', default='n/a')} patch(es)", "cut mesh C"))
    return rows + contact_rows(g("metrics", "contact_angles"))


def contact_rows(ca: object) -> list[tuple[str, str, str]]:
    """The angle between the cuts and the object along their contact line (90 deg is square):
    its distribution per cut, and where it is most acute."""
    if not isinstance(ca, dict):
        return []
    rows = []
    for key, what in (("parting", "parting surface"), ("membrane", "membranes")):
        d = ca.get(key) or {}
        if not d.get("faces"):
            continue
        rows.append(
            (
                f"angle of the {what} with the object (90 deg: square)",
                f"median {d['median_deg']:.0f} deg, 5th percentile {d['p5_deg']:.0f} deg, least "
                f"{d['min_deg']:.0f} deg; {d['share_below_acute']:.1%} of the contact below {d['acute_deg']:.0f} deg"
                + (
                    f", {d['share_along_object']:.1%} running along the object within a voxel"
                    if d.get("share_along_object")
                    else ""
                ),
                f"{d['faces']} faces of C within a voxel of the object",
            )
        )
    worst = ca.get("worst") or []
    if worst:
        rows.append(
            (
                "most acute contacts of the cuts with the object",
                "; ".join(f"{w['angle_deg']:.0f} deg at {instructions.pos(w['at'])} ({w['cut']})" for w in worst),
                "cut mesh C",
            )
        )
    return rows


def _volume_rows(ins: Instructions) -> list[tuple[str, str, str]]:
    """The silicone of each piece (ml and g), the silicone's density and the resin."""
    fx = ins.facts
    rows = []
    for k in (1, 2):
        s = fx["silicone"][k]
        rows.append(
            (
                f"silicone piece {k}",
                with_unit(s["ml"], "{:.0f}", "ml")
                + f" = {with_unit(s['g'], '{:.0f}', 'g')} at {fx['density_g_ml']:.2f} g/ml",
                s["source"] or "n/a",
            )
        )
    rows.append(("density of the silicone", f"{fx['density_g_ml']:.2f} g/ml", fx["density_source"]))
    rows.append(("resin (the cast)", with_unit(fx["resin_ml"], "{:.0f}", "ml"), fx["resin_source"] or "n/a"))
    return rows + _material_rows(fx["materials"])


def _material_rows(m: dict) -> list[tuple[str, str, str]]:
    """Grams of part A and B to weigh out (the allowance included), the filament, the costs."""
    allow = f"{m['allowance'] * 100:.0f} % allowance, by weight"
    sil, res = m["silicone"], m["resin"]
    rows = []
    for p in sil["pieces"]:
        rows.append(
            (
                f"silicone piece {p['piece']}: part A + part B",
                f"{with_unit(p['part_a_g'], '{:.0f}', 'g')} + {with_unit(p['part_b_g'], '{:.0f}', 'g')}",
                f"mix ratio {ratio_text(sil['mix_ratio'])}, {allow}",
            )
        )
    rows.append(
        (
            "resin per cast: part A + part B",
            f"{with_unit(res['part_a_g'], '{:.0f}', 'g')} + {with_unit(res['part_b_g'], '{:.0f}', 'g')}",
            f"mix ratio {ratio_text(res['mix_ratio'])}, {allow}",
        )
    )
    fil = m["filament"]
    rows.append(
        (
            "filament of the printed parts (at most)",
            with_unit(fil["g"], "{:.0f}", "g"),
            f"{fil['source']}; {fil['density_g_cm3']:g} g/cm^3" if fil["g"] is not None else fil["source"],
        )
    )
    c, pr = m["cost"], m["prices_per_kg"]
    for key, what, price in (
        ("mold_silicone", "cost of the mold's silicone", "silicone"),
        ("mold_filament", "cost of the filament (at most)", "filament"),
        ("mold", "cost of the mold", None),
        ("cast_resin", "cost of the resin per cast", "resin"),
    ):
        if c.get(key) is not None:
            rows.append(
                (
                    what,
                    shopping.money(c[key]),
                    f"{pr[price]:g} per kg (--{price}-price)" if price else "silicone and filament",
                )
            )
    return rows


def _pouring_rows(folder: DesignFolder) -> list[tuple[str, str, str]]:
    """The area trapped pouring each piece and the resin, and the number of vents."""
    g = folder.get
    rows = [
        (
            f"trapped area pouring silicone {k}",
            with_unit(g("directions", "silicone", k - 1, "score"), "{:.0f}", "mm^2"),
            "pouring stage",
        )
        for k in (1, 2)
    ]
    rows.append(
        (
            "trapped area pouring the resin (before vents)",
            with_unit(g("directions", "resin", "score"), "{:.0f}", "mm^2"),
            "pouring stage",
        )
    )
    nvents = len([v for v in g("vents", default=[]) or [] if isinstance(v, dict) and v.get("kind") == "vent"])
    rows.append(("vents", f"{nvents}", "pouring stage"))
    return rows


def _fabrication_rows(folder: DesignFolder, ins: Instructions) -> list[tuple[str, str, str]]:
    """The print volume of each printed part, the thinnest walls and the fidelity of the cavity."""
    rows = [
        (f"print volume of {r['part']}", with_unit(r["print_volume_cm3"], "{:.0f}", "cm^3"), "parts")
        for r in ins.prints
    ]
    if not ins.prints:
        rows.append(("print volume per part", "parts not built", "fabrication stage"))
    pr = folder.get("printing")
    if isinstance(pr, dict) and isinstance(pr.get("total"), dict):
        src = f"sliced ({pr.get('slicer')})" if pr.get("sliced") else f"estimate ({pr.get('reason')})"
        rows += [
            (f"print time of {r['file']}", r["print_time"], r["filament"]) for r in ins.prints if r.get("print_time")
        ]
        t = pr["total"]
        rows.append(
            (
                "print time and filament in all",
                f"{t['time']}, {t['filament_g']:.0f} g = {t['filament_m']:.1f} m = {t['filament_cm3']:.0f} cm^3",
                src + " for " + ", ".join(t["files"]),
            )
        )
    th = folder.fabrication.get("thinnest") if isinstance(folder.fabrication.get("thinnest"), dict) else None
    if th:
        for key, what in (("silicone", "thinnest silicone"), ("printed", "thinnest printed wall")):
            at = th.get(f"{key}_at")
            rows.append(
                (
                    what,
                    with_unit(th.get(f"{key}_mm"), "{:.2f}", "mm")
                    + (f" at {instructions.pos(at)}" if at is not None else ""),
                    "fabrication",
                )
            )
        rows += _thin_silicone_rows(folder)
    else:
        rows.append(("thinnest walls", "parts not built", "fabrication stage"))
    fi = folder.fabrication.get("fidelity") if isinstance(folder.fabrication.get("fidelity"), dict) else None
    rows.append(
        (
            "fidelity of the cavity (distance to the object)",
            f"max {with_unit(fi.get('max_mm'), '{:.2f}', 'mm')}, mean {with_unit(fi.get('mean_mm'), '{:.2f}', 'mm')}"
            if fi
            else "parts not built",
            "fabrication" if fi else "fabrication stage",
        )
    )
    return rows


def _thin_silicone_rows(folder: DesignFolder) -> list[tuple[str, str, str]]:
    """Per silicone piece: the share of its surface thinner than --min-silicone (lips and walls)."""
    rows = []
    for k in (1, 2):
        w = folder.parts.get(f"silicone_{k}", {}).get("walls")
        if not isinstance(w, dict) or w.get("share_below_minimum") is None:
            continue
        rows.append(
            (
                f"silicone piece {k} thinner than {w.get('minimum_mm', 0):g} mm (--min-silicone)",
                f"{w['share_below_minimum']:.2%} of its surface"
                + (
                    f"; thinnest {w['thinnest_mm']:.2f} mm at {instructions.pos(w['thinnest_at'])}"
                    if w.get("thinnest_at")
                    else ""
                ),
                f"rays inward from {w.get('samples', 'n/a')} surface samples",
            )
        )
    return rows


def _grid_rows(folder: DesignFolder) -> list[tuple[str, str, str]]:
    """The voxel size and grid, the silicone voxels, and the run's peak memory."""
    g = folder.get
    return [
        (
            "voxel size",
            with_unit(g("grid", "voxel_size"), "{:.3g}", "mm"),
            "grid " + "x".join(str(n) for n in g("grid", "shape", default=[])),
        ),
        ("silicone voxels", f"{g('hull', 'omega_voxels', default='n/a')}", "hull stage"),
        ("peak memory", with_unit(g("peak_memory_mb"), "{:.0f}", "MB"), "design run"),
    ]
