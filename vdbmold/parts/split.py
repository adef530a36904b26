"""Printed parts that fit no way on the bed, cut into pieces that do, joined by a tongue and groove.

A printed part whose every pose overhangs the bed (parts/bed.py) is cut by a plane across its
longest side (the part lying on the base of the pose that needs the smallest bed, turned to its
tightest footprint: bed.box_frame), halfway along it; a half that still fits no way is cut again
the same way, up to config.BED_MAX_PIECES pieces. A cut is taken only when both halves are one
body each; otherwise the same side is tried at 40, 60, 30 and 70 % of its length, then the next
side. Each joint's gap (the groove less the tongue) is kept, so that the bed check can tell that
the pieces together are the part (parts/checks.py).

Each cut is a joint sealed by its shape: the piece on the cut's near side carries a tongue, the
cut's section shrunk by --clearance plus --min-wall on every side (a tongue narrower than
--min-wall is left out) and standing config.JOINT_TONGUE_MM proud of the cut; the other piece
has the matching groove, the tongue grown by the clearance and that much deeper. So the groove
leaves --min-wall of wall on either side of it, the tongue is at least --min-wall wide, and the
joint's gap runs round a bend: silicone or resin that gets into it meets the glue along the
tongue, not an open seam. The tongue's section is the section of the part at the cut and at
every quarter millimetre up to a wall beyond the groove's depth, intersected, so that the groove
stays a wall inside the other piece's faces where they lean (tongue_section). Where the section
leaves no tongue (a wall thinner than two walls and the clearances), the joint is plain: glue
alone seals it, and the joint says so.

Every piece is one body, as a slicer reads it (meshes.slicer_mesh), and lies on the bed in a pose
of its own.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from vdbmold import config
from vdbmold.parts import bed as bed_mod
from vdbmold.parts.meshes import NotManifold, TriMesh, _manifold3d, slicer_mesh, to_manifold, weld

if TYPE_CHECKING:  # manifold3d is imported late (meshes._manifold3d): for the annotations only
    from manifold3d import CrossSection, Manifold

#: Where along the overhanging side a cut is tried, as fractions of its length, in order.
CUT_FRACTIONS = (0.5, 0.4, 0.6, 0.3, 0.7)

#: The heights (mm) between the sections the tongue is kept inside of.
SECTION_STEP = 0.25


@dataclass
class Joint:
    """A cut between pieces: the plane (the centre of the cut's bounding box on it, and its
    normal, pointing from the pieces with the tongue to those with the groove), the pieces on
    each side, and the tongue."""

    tongue_pieces: list
    groove_pieces: list
    point: np.ndarray
    normal: np.ndarray
    tongue_area_mm2: float
    section_area_mm2: float
    gap_mm3: float | None = 0.0  # the joint's gap: the groove less the tongue (None: not known)

    @property
    def kind(self) -> str:
        return "tongue and groove" if self.tongue_area_mm2 > 0 else "plain (glue only)"

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "tongue_on": self.tongue_pieces,
            "groove_in": self.groove_pieces,
            "point": [round(float(x), 2) for x in self.point],
            "normal": [round(float(x), 4) for x in self.normal],
            "section_cm2": round(self.section_area_mm2 / 100, 2),
            "tongue_cm2": round(self.tongue_area_mm2 / 100, 2),
            "tongue_height_mm": config.JOINT_TONGUE_MM if self.tongue_area_mm2 > 0 else 0.0,
            "gap_mm3": None if self.gap_mm3 is None else round(self.gap_mm3, 2),
        }


@dataclass
class PrintPlan:
    """How a printed part is printed: whole (`pieces` empty) or in pieces joined by `joints`;
    `fits`: whether the part, or each of its pieces, fits the bed; `why`: when not."""

    part: str
    pieces: list = field(default_factory=list)  # [(name, TriMesh)]
    joints: list = field(default_factory=list)  # [Joint]
    fits: bool = True
    why: str = ""


@dataclass
class _Cut:
    """Two pieces of a manifold (tongue side, groove side) and their joint's numbers."""

    near: Manifold
    far: Manifold
    point: np.ndarray
    normal: np.ndarray
    tongue_area: float
    section_area: float
    gap: float


def plan_parts(parts: dict, bed: tuple, clearance: float, min_wall: float) -> None:
    """The print plan (`Part.plan`) of every printed part of `parts` (name -> Part) but the pins,
    which print together on one plate."""
    for name, pt in parts.items():
        if pt.material == "printed" and not name.startswith("pin_"):
            pt.plan = plan(name, pt.mesh, bed, clearance, min_wall, pt.manifold)


def plan(
    name: str, mesh: TriMesh, bed: tuple, clearance: float, min_wall: float, manifold: Manifold | None = None
) -> PrintPlan:
    """The print plan of the printed part `name` (its mesh as written; `manifold`: the same solid
    where the mesh is not one manifold3d takes) on `bed` (width, depth, height mm)."""
    if bed_mod.cached_pose(mesh, bed).fits:
        return PrintPlan(name)
    try:
        M = to_manifold(weld(mesh))
    except NotManifold:
        if manifold is None:
            return PrintPlan(name, fits=False, why="its mesh cannot be cut (manifold3d refuses it)")
        M = manifold
    out = PrintPlan(name)
    pieces = _pieces(M, bed, clearance, min_wall, out, config.BED_MAX_PIECES)
    if pieces is None:
        return PrintPlan(name, fits=False, why=out.why or "no cut left every piece one body that fits")
    names = [f"{name}_piece_{i}" for i in range(1, len(pieces) + 1)]
    out.pieces = list(zip(names, [m for _, m in pieces]))
    # the joints were recorded against the manifolds' ids: name them
    ids = {id(M_): n for (M_, _), n in zip(pieces, names)}
    out.joints = [_named(j, ids) for j in out.joints]
    out.joints = [j for j in out.joints if j is not None]
    return out


def _named(j: tuple, ids: dict) -> Joint | None:
    """A joint recorded as (cut, near ids, far ids) with the names of the final pieces on each
    side that touch the plane."""
    cut, near, far = j
    a = [ids[i] for i in near if i in ids]
    b = [ids[i] for i in far if i in ids]
    if not a or not b:
        return None
    return Joint(a, b, cut.point, cut.normal, cut.tongue_area, cut.section_area, cut.gap)


def _pieces(M: Manifold, bed: tuple, clearance: float, min_wall: float, out: PrintPlan, budget: int):
    """[(Manifold, TriMesh)] of pieces of M that each fit the bed, or None; the joints are
    appended to out.joints as (cut, ids of the near pieces, ids of the far pieces)."""
    mesh = slicer_mesh(M)
    p = bed_mod.cached_pose(mesh, bed)
    if p.fits:
        return [(M, mesh)]
    if budget < 2:
        out.why = f"it would need more than {config.BED_MAX_PIECES} pieces"
        return None
    cut = _first_cut(M, mesh, p, bed, clearance, min_wall)
    if cut is None:
        out.why = "no plane across it leaves both sides one body"
        return None
    near = _pieces(cut.near, bed, clearance, min_wall, out, budget - 1)
    if near is None:
        return None
    far = _pieces(cut.far, bed, clearance, min_wall, out, budget - len(near))
    if far is None:
        return None
    # the pieces of each side that touch the cut: those within a tongue of the plane
    touch_near = [id(m) for m, t in near if _touches(t, cut, below=True)]
    touch_far = [id(m) for m, t in far if _touches(t, cut, below=False)]
    out.joints.append((cut, touch_near, touch_far))
    return near + far


def _touches(mesh: TriMesh, cut: _Cut, below: bool) -> bool:
    s = (mesh.vertices - cut.point) @ cut.normal
    tol = config.JOINT_TONGUE_MM + 1.0
    return bool((np.abs(s) < tol).any() if below else (s < tol).any())


def _axes(mesh: TriMesh, p: bed_mod.BedPose) -> list[np.ndarray]:
    """The part's own sides in the design's frame, lying on the base of the pose that needs the
    smallest bed, turned to its tightest footprint (bed.box_frame): the longest first."""
    R, ext = bed_mod.box_frame(mesh, p.down)
    return [R[i] for i in np.argsort(-ext, kind="stable")]


def _first_cut(M: Manifold, mesh: TriMesh, p: bed_mod.BedPose, bed: tuple, clearance: float, min_wall: float):
    """The first cut (the order of the module's docstring) that leaves two single bodies."""
    for n in _axes(mesh, p):
        s = mesh.vertices @ n
        lo, hi = float(s.min()), float(s.max())
        for f in CUT_FRACTIONS:
            cut = cut_with_joint(M, n, lo + f * (hi - lo), clearance, min_wall)
            if cut is not None:
                return cut
    return None


def plane_frame(normal: np.ndarray, offset: float) -> np.ndarray:
    """The 3x4 rigid transform taking the plane {x . normal = offset} to z = 0, `normal` to +z."""
    n = np.asarray(normal, dtype=np.float64) / np.linalg.norm(normal)
    R = bed_mod.down_rotation(-n)
    return np.column_stack([R, -R @ (n * offset)])


def _inverse(T: np.ndarray) -> np.ndarray:
    R, t = T[:, :3], T[:, 3]
    return np.column_stack([R.T, -R.T @ t])


def tongue_section(M_local: Manifold, clearance: float, min_wall: float) -> tuple[CrossSection, CrossSection]:
    """The tongue's section for a part placed with its cut at z = 0 (the groove's side above):
    the part's sections from z = 0 up to the groove's depth and a wall and a clearance beyond it,
    intersected, shrunk by the clearance and a wall (and config.JOINT_WALL_MARGIN), without what
    is narrower than a wall. Returns (the tongue's section, the cut's).

    So every point of the groove lies at least a wall (in 3-D, not only in its own plane) from
    the groove piece's faces: a face point within a wall of it lies within a wall's height of it,
    and that height's section keeps the groove a wall inside (a wall the cut crosses aslant is
    thinner across than in the cut's plane; the sections above shift it over the groove)."""
    mf = _manifold3d()
    depth = config.JOINT_TONGUE_MM + clearance
    heights = np.arange(0.0, depth + clearance + min_wall + 1e-9, SECTION_STEP)
    sections = [M_local.slice(float(z)) for z in heights]
    inter = mf.CrossSection.batch_boolean(sections, mf.OpType.Intersect) if len(sections) > 1 else sections[0]
    t = inter.offset(-(clearance + min_wall + config.JOINT_WALL_MARGIN) - min_wall / 2).offset(min_wall / 2)
    return t, sections[0]


def cut_with_joint(M: Manifold, normal: np.ndarray, offset: float, clearance: float, min_wall: float) -> _Cut | None:
    """M cut by the plane {x . normal = offset} into the piece below it, with the tongue, and the
    piece above it, with the groove; None when either side is not one body."""
    mf = _manifold3d()
    n = np.asarray(normal, dtype=np.float64) / np.linalg.norm(normal)
    T = plane_frame(n, offset)
    L = M.transform(T)
    below, above = L.split_by_plane([0.0, 0.0, -1.0], 0.0)
    if below.is_empty() or above.is_empty() or len(below.decompose()) != 1 or len(above.decompose()) != 1:
        return None
    section, cut = tongue_section(L, clearance, min_wall)
    tongue_area = float(section.area())
    x0, y0, x1, y1 = cut.bounds()
    gap = 0.0
    if tongue_area > 0:
        v0 = below.volume() + above.volume()
        below = mf.Manifold.batch_boolean([below, section.extrude(config.JOINT_TONGUE_MM)], mf.OpType.Add)
        groove = section.offset(clearance).extrude(config.JOINT_TONGUE_MM + clearance)
        above = mf.Manifold.batch_boolean([above, groove], mf.OpType.Subtract)
        gap = v0 - below.volume() - above.volume()
        if len(below.decompose()) != 1 or len(above.decompose()) != 1:
            return None
    back = _inverse(T)
    centre = back[:, :3] @ np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0]) + back[:, 3]
    return _Cut(below.transform(back), above.transform(back), centre, n, tongue_area, float(cut.area()), gap)


def plan_text(pl: PrintPlan) -> str:
    """'shell_1 in 2 pieces (shell_1_piece_1, shell_1_piece_2), 1 tongue-and-groove joint'"""
    if not pl.pieces:
        return f"{pl.part} whole"
    kinds = [j.kind for j in pl.joints]
    tg = sum(k == "tongue and groove" for k in kinds)
    s = f"{pl.part} in {len(pl.pieces)} pieces ({', '.join(n for n, _ in pl.pieces)}), "
    s += f"{tg} tongue-and-groove joint(s)"
    if len(kinds) > tg:
        s += f" and {len(kinds) - tg} plain joint(s) to glue"
    return s
