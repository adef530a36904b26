"""How square the cuts meet the object: the angle between each cut (the parting surface, the
membranes) and the object along their contact line, measured on the smoothed cut mesh C.

A face of C touches the object where one of its vertices lies on M (CLASS_OBJECT: projected onto
phi_M's zero level, and kept there by the smoothing). Its angle is the dihedral angle between the
face's plane and the object's tangent plane at those vertices: arccos |n_C . n_M|, with n_M the
gradient of phi_M there. 90 deg is square; the smaller the angle, the thinner the wedge of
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


def face_angles(mesh: CutMesh, object_sdf: np.ndarray, grid: Grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The contact faces of C (a vertex on M) and their angle to the object.

    Returns (face indices (k,), angles (k,) deg in [0, 90], the faces' points on M (k, 3) mm: the
    mean of their vertices on M)."""
    f = mesh.faces
    if len(f) == 0:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3))
    on = mesh.vertex_class[f] == CLASS_OBJECT  # (m, 3)
    idx = np.flatnonzero(on.any(axis=1))
    v = mesh.vertices
    tri = v[f[idx]]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(n, axis=1)
    keep = area2 > 0
    idx, tri, n, area2 = idx[keep], tri[keep], n[keep], area2[keep]
    w = on[idx].astype(np.float64)
    at = (tri * w[:, :, None]).sum(axis=1) / w.sum(axis=1)[:, None]
    # the object's normal: phi_M's gradient at each contact vertex, averaged (unit per vertex)
    nm = np.zeros_like(at)
    for j in range(3):
        _, g = trilinear(object_sdf, grid, tri[:, j])
        g /= np.maximum(np.linalg.norm(g, axis=1), 1e-12)[:, None]
        nm += g * w[:, j : j + 1]
    nm /= np.maximum(np.linalg.norm(nm, axis=1), 1e-12)[:, None]
    c = np.abs(np.einsum("ij,ij->i", n / area2[:, None], nm))
    return idx, np.degrees(np.arccos(np.clip(c, 0.0, 1.0))), at


def _distribution(angles: np.ndarray, weights: np.ndarray) -> dict:
    """Area-weighted percentiles and the share below ACUTE_DEG of one set of contact angles."""
    if len(angles) == 0:
        return {"faces": 0}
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
    out = {"all": _distribution(ang, area)}
    for name, tag in (("parting", TAG_PARTING), ("membrane", TAG_MEMBRANE)):
        sel = tags == tag
        out[name] = _distribution(ang[sel], area[sel])
    out["worst"] = _worst(ang, at, tags)
    out["method"] = (
        "faces of the smoothed cut mesh C with a vertex on the object: the dihedral angle between the face "
        "and the object's tangent plane there (90 deg square), weighted by area"
    )
    return out
