"""The report's own pictures, rendered from a design folder's files into OUT/figures/: the object
with its parting line, each silicone piece alone (outside, its parting face, its slits close up,
as poured), the cast as poured, and the direction maps of the pours. The pictures `vdbmold
design` wrote itself (sides.png, membranes.png, pouring.png, parts.png) are not made again.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vdbmold.analysis.cut_mesh import TAG_MEMBRANE
from vdbmold.report import instructions, pictures
from vdbmold.report.design_folder import DesignFolder, face_sides

FIGURES = "figures"


def make_figures(folder: DesignFolder, dest: Path) -> dict:
    """Render the report's own pictures into `dest`; returns {key: path relative to the folder}
    for those made (none without the object's surface)."""
    dest.mkdir(exist_ok=True)
    out = {}
    obj = folder.object_mesh
    if obj is None:
        return out
    diag, line_r, mark_r = _sizes(folder)
    grey = (*obj, pictures.OBJECT_RGB)
    if _parting_figure(folder, dest / "object_parting.png", grey, line_r):
        out["object_parting"] = f"{FIGURES}/object_parting.png"
    for k in (1, 2):
        if _piece_figure(folder, k, dest / f"silicone_{k}.png", grey, diag, line_r, mark_r):
            out[f"silicone_{k}"] = f"{FIGURES}/silicone_{k}.png"
    if _resin_figure(folder, dest / "resin.png", grey, mark_r):
        out["resin"] = f"{FIGURES}/resin.png"
    if _direction_maps(folder, dest / "direction_maps.png"):
        out["direction_maps"] = f"{FIGURES}/direction_maps.png"
    return out


def _sizes(folder: DesignFolder) -> tuple[float, float, float]:
    """(the object's diagonal, the radius of drawn lines, the radius of markers), mm."""
    ov = folder.object_mesh
    pts = ov[0] if ov is not None else np.zeros((2, 3))
    diag = float(np.linalg.norm(np.ptp(pts, axis=0))) or 100.0
    h = float(folder.get("grid", "voxel_size", default=diag / 100))
    return diag, max(0.6 * h, 0.004 * diag), max(1.5 * h, 0.014 * diag)


def _markers(folder: DesignFolder, part: str, radius: float) -> tuple[tuple, tuple]:
    """(pour holes as black balls, vents as red balls) of `part`, each a (vertices, faces, rgb)."""
    holes, vents = instructions.openings(folder, part)
    hp = [h["position"] for h in holes if h.get("position") is not None]
    vp = [v["position"] for v in vents if v.get("position") is not None]
    empty = (np.zeros((0, 3)), np.zeros((0, 3), np.int64), (0, 0, 0))
    return (
        (*pictures.balls(hp, radius), (0.05, 0.05, 0.05)) if hp else empty,
        (*pictures.balls(vp, radius), (0.9, 0.1, 0.1)) if vp else empty,
    )


def _parting_figure(folder: DesignFolder, path: Path, grey: tuple, line_r: float) -> bool:
    """The object with its parting line (red), from three sides; False without a parting direction."""
    d1 = folder.parting_direction(1)
    if d1 is None:
        return False
    a, b = folder.parting_line()
    scene = pictures.combine(grey, (*pictures.tubes(a, b, line_r), pictures.LINE_RGB))
    s = pictures.side_view(d1)
    pictures.panels_figure(
        path,
        [
            dict(mesh=scene, direction=s, up=d1, title="parting direction 1 up"),
            dict(mesh=scene, direction=-(d1 - 0.3 * s), up=-s, title="seen from side 1"),
            dict(mesh=scene, direction=d1 + 0.3 * s, up=-s, title="seen from side 2"),
        ],
        "the object with its parting line (red): where silicone pieces 1 and 2 meet",
    )
    return True


def _piece_figure(
    folder: DesignFolder, k: int, path: Path, grey: tuple, diag: float, line_r: float, mark_r: float
) -> bool:
    """Silicone piece k alone: outside, its parting face with the slit rims, its slits close up
    (where it has any) and as poured; False without the piece or its parting direction."""
    pm = folder.piece_mesh(k)
    dk = folder.parting_direction(k)
    if pm is None or dk is None:
        return False
    pv, pf, src = pm
    rgb = pictures.PIECE_RGB[k]
    sa, sb = folder.slits(k)
    piece = pictures.combine((pv, pf, rgb), (*pictures.tubes(sa, sb, 1.5 * line_r), pictures.LINE_RGB))
    s = pictures.side_view(dk)
    panels = [
        dict(mesh=piece, direction=-dk + 0.3 * s, up=-s, title="outside"),
        dict(mesh=piece, direction=dk + 0.3 * s, up=-s, title="its parting face: slit rims red"),
    ]
    if len(sa):
        panels += _slits_panel(folder, k, grey, diag)
    up = folder.get("directions", "silicone", k - 1, "up")
    if up is not None:
        holes, vents = _markers(folder, f"silicone_{k}", mark_r)
        poured = pictures.combine((pv, pf, rgb), holes, vents)
        panels.append(
            dict(
                mesh=poured,
                direction=pictures.side_view(up),
                up=up,
                arrow="up while pouring",
                title="as poured: pour hole black, vents red",
            )
        )
    what = f"silicone_{k}.stl" if src != "voxels" else "voxel surface: the parts are not built"
    pictures.panels_figure(path, panels, f"silicone piece {k} ({what})")
    return True


def _slits_panel(folder: DesignFolder, k: int, grey: tuple, diag: float) -> list[dict]:
    """The membranes inside piece k over the object, seen face on and a little from the side,
    framed close; [] when the folder has no cut mesh or piece k has no membrane."""
    c = folder.cut_mesh
    if c is None:
        return []
    mem = np.flatnonzero(c.tags == TAG_MEMBRANE)
    sides = face_sides(c.vertices[c.faces[mem]].mean(axis=1), *folder.sides)
    mf = c.faces[mem[sides == k]]
    if not len(mf):
        return []
    slits = pictures.combine(grey, (c.vertices, mf, pictures.LINE_RGB))
    n = pictures.principal_normal(c.vertices, mf)  # see the slits face on, a little from the side
    view = -(n + 0.35 * pictures.side_view(n))
    return [
        dict(
            mesh=slits,
            direction=view,
            up=pictures.side_view(n),
            title="its slits (red), close up",
            bounds=pictures.frame_bounds(c.vertices[np.unique(mf)], view, pictures.side_view(n), 0.12 * diag),
        )
    ]


def _resin_figure(folder: DesignFolder, path: Path, grey: tuple, mark_r: float) -> bool:
    """The cast as poured, from two sides a quarter turn apart; False without the resin's up."""
    up = folder.get("directions", "resin", "up")
    if up is None:
        return False
    holes, vents = _markers(folder, "resin", mark_r)
    cast = pictures.combine(grey, holes, vents)
    pictures.panels_figure(
        path,
        [
            dict(
                mesh=cast,
                direction=pictures.side_view(up),
                up=up,
                arrow="up while pouring",
                title="the cast as poured",
            ),
            dict(
                mesh=cast,
                direction=pictures.side_view(up, turn_deg=90),
                up=up,
                arrow="up while pouring",
                title="walked a quarter round",
            ),
        ],
        "the resin pour: pour hole black, vents red (the air pockets of the cavity)",
    )
    return True


def _direction_maps(folder: DesignFolder, path: Path) -> bool:
    """The trapped area for every up direction, per pour (design.json `pouring_maps`); False
    when the folder has no maps."""
    pm = folder.get("pouring_maps", default={})
    if not (isinstance(pm, dict) and pm.get("directions")):
        return False
    maps = [
        (f"silicone piece {k}", sc, folder.get("directions", "silicone", k - 1, "up"))
        for k, sc in enumerate(pm.get("silicone") or [], 1)
    ]
    maps.append(("the resin", pm.get("resin"), folder.get("directions", "resin", "up")))
    maps = [m for m in maps if m[1] is not None and m[2] is not None and len(m[1]) == len(pm["directions"])]
    if not maps:
        return False
    pictures.direction_maps_figure(
        path,
        pm["directions"],
        maps,
        pm.get("tilt_deg", folder.get("parameters", "tilt_deg", default=10.0)),
    )
    return True
