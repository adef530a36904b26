"""The rigid shell: P minus H in two halves, with a flange, bolts and alignment pins.

- The split: Q_1 = {G < 0} (fields.py): inside H the parting surface, outside it the seam
  between the pieces' outer faces extruded along H's normals out to P's wall and beyond.
  shell_1 = (P u F) n Q_1 - H, shell_2 = (P u F) - Q_1 - H: the halves are exact complements,
  each one body lying against its own silicone piece.
- The flange F: a rim outside P along the split, `flange` mm wide and one shell wall thick on
  each side of the split: {0 < sdf_P < flange, |G| / |grad G| < wall}.
- Bolts: through-holes across the flange, normal to the split, spread evenly around the prism
  axis (about one per BOLT_SPACING mm of rim, at least four), in the middle of the flange.
- Alignment pins: between the bolts, on shell 1's half of the flange, pointing into sockets in
  shell 2's half along the direction the halves separate, where the flange is within
  PIN_MAX_TILT_DEG of normal to it; the sockets are one clearance wider and half a millimetre
  deeper.
- Pull directions: each half leaves its silicone piece along the direction that minimises the
  area of its inner face (its part of dH) with negative draft, and among those the one with the
  largest worst-case draft; the area left with negative draft is reported (zero is the goal).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vdbmold import config
from vdbmold.geometry import candidate_directions, orthonormal_basis
from vdbmold.grid import Grid
from vdbmold.kernels import part_fields
from vdbmold.parts.channels import cylinder
from vdbmold.parts.fields import gradient_at
from vdbmold.parts.meshes import _manifold3d

if TYPE_CHECKING:  # manifold3d is imported late (meshes._manifold3d): for the annotations only
    from manifold3d import Manifold


@dataclass
class Fastener:
    kind: str  # "bolt" | "pin"
    position: np.ndarray
    axis: np.ndarray
    diameter: float
    length: float

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "position": self.position.tolist(),
            "axis": self.axis.tolist(),
            "diameter_mm": self.diameter,
            "length_mm": round(self.length, 2),
        }


def gradient_norm(G: np.ndarray, h: float) -> np.ndarray:
    """|grad G| (np.gradient's differences), float32, in one pass (kernels.part_fields)."""

    return part_fields.gradient_norm(np.ascontiguousarray(G, dtype=np.float32), float(h))


def flange_field(
    sdf_p: np.ndarray, G: np.ndarray, grid: Grid, width: float, wall: float, gnorm: np.ndarray | None = None
) -> np.ndarray:
    """The flange as a signed field (negative inside); `gnorm`: gradient_norm(G) if known."""

    if gnorm is None:
        gnorm = gradient_norm(G, grid.voxel_size)
    # it reaches two voxels into P, so that P u F has no coincident faces
    return part_fields.flange_field(
        np.ascontiguousarray(sdf_p, dtype=np.float32),
        np.ascontiguousarray(G, dtype=np.float32),
        np.ascontiguousarray(gnorm, dtype=np.float32),
        float(width),
        float(wall),
        2.0 * grid.voxel_size,
    )


def fasteners(
    sdf_p: np.ndarray,
    G: np.ndarray,
    grid: Grid,
    width: float,
    wall: float,
    separation: np.ndarray,
    params: dict,
    gnorm: np.ndarray | None = None,
) -> list[Fastener]:
    """Bolt and pin positions on the split, in the middle of the flange, spread evenly along
    the split line (ordered by angle around the direction the halves separate along)."""
    h = grid.voxel_size
    gn = gradient_norm(G, h) if gnorm is None else gnorm
    band = (np.abs(sdf_p - width / 2) < 0.75 * h) & (np.abs(G) < 0.75 * h * gn)
    idx = np.argwhere(band)
    if len(idx) < 8:
        return []
    x = grid.index_to_world(idx)
    n = gradient_at(G, idx, h)
    gv = G[tuple(idx.T)].astype(np.float64) / np.maximum(np.linalg.norm(n, axis=1), 1e-6)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    x = x - gv[:, None] * n  # onto the split (one Newton step on G)
    sep = np.asarray(separation, dtype=np.float64)
    sep /= np.linalg.norm(sep)

    e1, e2, _ = orthonormal_basis(sep)
    c = x.mean(axis=0)
    ang = np.arctan2((x - c) @ e2, (x - c) @ e1)
    # the split line, as the mean candidate per degree of angle; its length, and arc length
    bins = np.floor((ang + np.pi) / (2 * np.pi) * 360).astype(np.int64) % 360
    have = np.unique(bins)
    line = np.stack([x[bins == b].mean(axis=0) for b in have])
    seg = np.linalg.norm(np.diff(np.concatenate([line, line[:1]]), axis=0), axis=1)
    s_line = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
    length = float(seg.sum())
    # each candidate takes the arc length of its bin
    s = s_line[np.searchsorted(have, bins)]
    nb = max(config.MIN_BOLTS, int(round(length / config.BOLT_SPACING)))
    out = []
    bolt_len = 2 * wall + 2.0
    for i in range(nb):
        for kind, at in (("bolt", i / nb), ("pin", (i + 0.5) / nb)):
            j = int(np.argmin(np.abs(s - at * length)))
            if kind == "bolt":
                out.append(Fastener("bolt", x[j], n[j], params["bolt_diameter"], bolt_len))
                continue
            axis = sep if sep @ n[j] > 0 else -sep  # pins point from side 1 into side 2 (G increases)
            if abs(axis @ n[j]) >= np.cos(np.radians(config.PIN_MAX_TILT_DEG)):
                out.append(Fastener("pin", x[j], axis, config.PIN_DIAMETER, config.PIN_LENGTH_SHARE * wall))
    return out


def bolt_holes(fast: list[Fastener], clearance: float) -> Manifold:
    mf = _manifold3d()
    holes = [
        cylinder(f.position - 0.5 * f.length * f.axis, f.position + 0.5 * f.length * f.axis, f.diameter / 2 + clearance)
        for f in fast
        if f.kind == "bolt"
    ]
    return mf.Manifold.batch_boolean(holes, mf.OpType.Add) if holes else mf.Manifold()


def pins_and_sockets(fast: list[Fastener], clearance: float) -> tuple[Manifold, Manifold]:
    """(pins, sockets) as manifolds: a pin stands `length` into side 2 from the split, rooted one
    millimetre into side 1; its socket is one clearance wider and half a millimetre deeper, and
    starts a millimetre into side 1 too (the split's mesh lies within its simplification
    tolerance of the field's zero, either way: the socket must open through it)."""
    mf = _manifold3d()
    pins, sockets = [], []
    for f in fast:
        if f.kind != "pin":
            continue
        pins.append(cylinder(f.position - 1.0 * f.axis, f.position + f.length * f.axis, f.diameter / 2))
        sockets.append(
            cylinder(f.position - 1.0 * f.axis, f.position + (f.length + 0.5) * f.axis, f.diameter / 2 + clearance)
        )
    if not pins:
        return mf.Manifold(), mf.Manifold()
    return mf.Manifold.batch_boolean(pins, mf.OpType.Add), mf.Manifold.batch_boolean(sockets, mf.OpType.Add)


def pull_direction(
    normals: np.ndarray, areas: np.ndarray, tol_deg: float = config.DRAFT_TOLERANCE_DEG, k: int = 2000
) -> tuple[np.ndarray, float, float]:
    """The direction a part leaves a surface along (its faces' outward normals (m, 3) and
    areas (m,)), with the area that has negative draft: (direction, area mm^2, worst draft deg)."""
    dirs = candidate_directions(k)
    d = normals @ dirs.T  # (m, k)
    neg = d < -np.sin(np.radians(tol_deg))
    bad = (neg * areas[:, None]).sum(axis=0)
    worst = d.min(axis=0)
    best = int(np.lexsort((-worst, bad))[0])
    return dirs[best], float(bad[best]), float(np.degrees(np.arcsin(np.clip(worst[best], -1, 1))))
