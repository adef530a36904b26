"""One physical part of the mold (a silicone piece, a shell half, a metamold, a pin), the colour
each part has in the pictures and the assembly, and the object as the parts see it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from vdbmold import config
from vdbmold.parts.meshes import TriMesh, drop_small_bodies, slicer_mesh
from vdbmold.parts.split import PrintPlan
from vdbmold.state import Design

if TYPE_CHECKING:  # manifold3d is imported late (meshes._manifold3d): for the annotations only
    from manifold3d import Manifold

COLOURS = {
    "object": (0.85, 0.85, 0.82, 1.0),
    "silicone_1": (0.95, 0.55, 0.20, 1.0),
    "silicone_2": (0.25, 0.50, 0.90, 1.0),
    "shell_1": (0.70, 0.70, 0.72, 0.55),
    "shell_2": (0.55, 0.58, 0.62, 0.55),
    "metamold_1": (0.45, 0.75, 0.45, 1.0),
    "metamold_2": (0.75, 0.45, 0.75, 1.0),
    "pin": (0.95, 0.85, 0.20, 1.0),
}


@dataclass
class Part:
    """One physical part."""

    name: str
    role: str
    material: str  # "silicone" | "printed"
    mesh: TriMesh
    manifold: Manifold | None = None
    path: str = "exact"  # which boolean path made it
    why: str = ""
    info: dict = field(default_factory=dict)
    plan: PrintPlan | None = None  # a printed part's print plan (parts/split.py): whole or in pieces

    def finish(self, m: Manifold, min_volume: float, mesh: TriMesh | None = None) -> Part:
        """Set the part's manifold `m` and its mesh (as a slicer reads it, meshes.slicer_mesh),
        the mesh without bodies below `min_volume` mm^3 (reported in `info`); `mesh` when it was
        made already. Returns the part."""
        if mesh is None:
            mesh = slicer_mesh(m.simplify(config.PART_TOLERANCE))
        mesh, n, vol = drop_small_bodies(mesh, min_volume)
        if n:
            self.info["dropped_bodies"] = n
            self.info["dropped_volume_mm3"] = round(vol, 4)
        self.mesh, self.manifold = mesh, m
        return self


def object_mesh(design: Design) -> TriMesh:
    """The object as the parts see it: the input's own mesh when it is clean (closed, consistent,
    nothing repaired but welds), else the surface of its solid (phi_M's zero level)."""
    m = design.mesh
    v, f = (m.vertices, m.faces) if m.clean or not design.has("object_surface") else design.object_surface
    return TriMesh(np.asarray(v, np.float64), np.asarray(f, np.int64))
