"""How square the cuts meet the object: the angle between each cut (the parting surface, the
membranes) and the object along their contact line, measured on the smoothed cut mesh C.

A face of C touches the object where one of its vertices lies on M (CLASS_OBJECT: projected onto
phi_M's zero level, and kept there by the smoothing) or its centroid lies within a voxel of M.
Its angle is the dihedral angle between the face's plane and the object's tangent plane at the
point of M nearest to its centroid: arccos |n_C . n_M|, with n_M the gradient of phi_M at the
centroid (phi_M is a distance: the normal there). 90 deg is square; the smaller the angle, the thinner the wedge of
silicone between the cut and the object (a lip that tears at demoulding). Each face counts with
its area. Measurement only: nothing here changes the cut.
"""

from __future__ import annotations

import numpy as np

from vdbmold.analysis.cut_mesh import CLASS_OBJECT, TAG_MEMBRANE, TAG_PARTING, CutMesh, trilinear
from vdbmold.grid import Grid

#: A contact is counted as acute below this angle (deg).
ACUTE_DEG = 60.0
#: The worst places reported: the most acute faces, at least this far apart (mm).
WORST_SPACING_MM = 5.0
WORST_COUNT = 5


def face_angles(
    mesh: CutMesh, object_sdf: np.ndarray, grid: Grid, band: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The contact faces of C and their angle to the object: the faces with a vertex on M, and
    those whose centroid lies within `band` (default one voxel) of it.

    Returns (face indices (k,), angles (k,) deg in [0, 90], the nearest points of M to the faces'
    centroids (k, 3) mm)."""
    f = mesh.faces
    if len(f) == 0:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3))
    band = grid.voxel_size if band is None else band
    tri = mesh.vertices[f]
    c = tri.mean(axis=1)
    phi, g = trilinear(object_sdf, grid, c)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(n, axis=1)
    gn = np.linalg.norm(g, axis=1)
    on = (mesh.vertex_class[f] == CLASS_OBJECT).any(axis=1)
    idx = np.flatnonzero((on | (phi <= band)) & (area2 > 0) & (gn > 0))
    # phi_M is a distance: its gradient at the centroid is the object's normal at the nearest point
    nm = g[idx] / gn[idx, None]
    cos = np.abs(np.einsum("ij,ij->i", n[idx] / area2[idx, None], nm))
    at = c[idx] - phi[idx, None] * nm
    return idx, np.degrees(np.arccos(np.clip(cos, 0.0, 1.0))), at


def _distribution(angles: np.ndarray, weights: np.ndarray, along: np.ndarray) -> dict:
    """Area-weighted percentiles and the share below ACUTE_DEG of one set of contact angles, and
    the share of faces `along` the object (their three corners on M)."""
    if len(angles) == 0:
        return {"faces": 0}
    along_share = round(float(weights[along].sum() / weights.sum()), 4)
    order = np.argsort(angles)
    a, w = angles[order], weights[order]
    cdf = np.cumsum(w) / w.sum()

    def pct(q):
        return round(float(a[min(np.searchsorted(cdf, q / 100.0), len(a) - 1)]), 2)

    return {
        "faces": int(len(a)),
        "min_deg": round(float(a[0]), 2),
        "p1_deg": pct(1),
        "p5_deg": pct(5),
        "p10_deg": pct(10),
        "median_deg": pct(50),
        "mean_deg": round(float(np.average(a, weights=w)), 2),
        "share_below_acute": round(float(w[a < ACUTE_DEG].sum() / w.sum()), 4),
        "acute_deg": ACUTE_DEG,
        "share_along_object": along_share,
    }


def _worst(angles: np.ndarray, at: np.ndarray, tags: np.ndarray) -> list[dict]:
    """The most acute contacts, at least WORST_SPACING_MM apart."""
    out = []
    for i in np.argsort(angles):
        if len(out) == WORST_COUNT:
            break
        if any(np.linalg.norm(at[i] - np.asarray(o["at"])) < WORST_SPACING_MM for o in out):
            continue
        out.append(
            {
                "angle_deg": round(float(angles[i]), 2),
                "at": [round(float(x), 2) for x in at[i]],
                "cut": "membrane" if tags[i] == TAG_MEMBRANE else "parting surface",
            }
        )
    return out


def contact_angles(mesh: CutMesh, object_sdf: np.ndarray, grid: Grid) -> dict:
    """design.json `metrics.contact_angles`: the distribution of the angle between the cuts and
    the object along their contact line, for the parting surface, the membranes and both, and the
    worst places (mm, the design's frame)."""
    idx, ang, at = face_angles(mesh, object_sdf, grid)
    tri = mesh.vertices[mesh.faces[idx]] if len(idx) else np.zeros((0, 3, 3))
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) / 2
    tags = mesh.tags[idx] if len(idx) else np.zeros(0, np.int8)
    # a face with its three corners on M: the cut runs along the object within a voxel there
    along = (mesh.vertex_class[mesh.faces[idx]] == CLASS_OBJECT).all(axis=1) if len(idx) else np.zeros(0, bool)
    out = {"all": _distribution(ang, area, along)}
    for name, tag in (("parting", TAG_PARTING), ("membrane", TAG_MEMBRANE)):
        sel = tags == tag
        out[name] = _distribution(ang[sel], area[sel], along[sel])
    out["worst"] = _worst(ang, at, tags)
    out["method"] = (
        "faces of the smoothed cut mesh C with a vertex on the object or their centroid within a voxel of it: "
        "the dihedral angle between the face and the object's tangent plane at the nearest point (90 deg "
        "square), weighted by area; share_along_object: the faces with their three corners on the object, "
        "where the cut runs along it within a voxel (a lip thinner than a voxel)"
    )
    return out
