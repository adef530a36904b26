"""The printer's bed: the pose each printed part's 3MF is written in, chosen so that it fits.

A printed part lies on a flat base of its own: a plane the part touches with faces of its own
over some area (a face of its convex hull that is also a face of the part), not a tangent plane
that touches an edge or a point. The bases are tried from the largest contact area down (the
largest is the pose the 3MF files had before the bed was known), each turned about the vertical
to every angle of a half turn in `config.BED_TURN_STEP_DEG` steps and to the angles of the edges
of its footprint's convex hull (where the rectangle of least area lies): the first base that
fits the bed's width x depth with its height at most the bed's height wins, unturned when that
fits, else at the turn with the most room on its tighter side. A part that fits no way lies in
the pose that needs the smallest bed (this bed's sides grown as little as possible, by volume),
which the bed check (parts/checks.py) names.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from vdbmold import config
from vdbmold.parts.meshes import TriMesh

#: Lengths (mm) within this of the bed's count as on it.
FIT_EPS = 1e-6


@dataclass
class BedPose:
    """A printed part's pose on the bed.

    R, t : the rigid placement, x_bed = R @ x + t (mm)
    down : the base's outward normal in the design's frame
    base : the rank of the base by contact area (0: the largest flat face)
    footprint : (width along x, depth along y) as it lies, mm
    fits : whether it fits the bed (None: no bed given)
    least_bed : the smallest bed that holds it (None when it fits this one, or no bed given)
    """

    R: np.ndarray
    t: np.ndarray
    down: np.ndarray
    base: int
    base_area_mm2: float
    turn_deg: float
    footprint: tuple
    height: float
    fits: bool | None = None
    least_bed: tuple | None = None

    def placed(self, mesh: TriMesh) -> TriMesh:
        """The mesh as it lies on the bed."""
        return TriMesh(mesh.vertices @ self.R.T + self.t, mesh.faces.copy())

    def transform(self) -> np.ndarray:
        """The 3x4 matrix [R | t]."""
        return np.column_stack([self.R, self.t])

    def to_dict(self) -> dict:
        """design.json's `bed` entry of a printed part."""
        out = {
            "footprint_mm": [round(float(x), 1) for x in self.footprint],
            "height_mm": round(float(self.height), 1),
            "base": "its largest flat face" if self.base == 0 else f"its flat face number {self.base + 1} by area",
            "base_area_cm2": round(self.base_area_mm2 / 100, 2),
            "turn_deg": round(float(self.turn_deg), 2),
            "fits": self.fits,
        }
        if self.least_bed is not None:
            out["smallest_bed_mm"] = [round(float(x), 1) for x in self.least_bed]
        return out


def flat_bases(mesh: TriMesh) -> list[tuple[np.ndarray, float]]:
    """The planes a part can lie on: (outward unit normal, contact area mm^2), the largest area
    first; the faces are grouped by their normal rounded to 1e-3, the config.BED_BASES largest
    groups tried, and a group's contact is the area of its faces in its support plane. Bases
    below config.BED_BASE_MIN_MM2 of contact are left out (but the largest is always kept)."""
    n = mesh.face_normals()
    a = mesh.face_areas()
    v = mesh.vertices
    # faces grouped by their normal rounded to 1e-3, packed in one integer per face
    q = np.rint(n * 1000.0).astype(np.int64) + 1000
    uq, inv = np.unique((q[:, 0] * 2001 + q[:, 1]) * 2001 + q[:, 2], return_inverse=True)
    uk = np.stack([uq // (2001 * 2001), (uq // 2001) % 2001, uq % 2001], axis=1).astype(np.float64) / 1000.0 - 1.0
    inv = inv.ravel()
    # each group's faces in ascending order (a stable sort), so each candidate reads its own faces
    by_group = np.argsort(inv, kind="stable")
    start = np.concatenate([[0], np.cumsum(np.bincount(inv, minlength=len(uq)))])
    found = []
    for j in np.argsort(-np.bincount(inv, weights=a), kind="stable")[: config.BED_BASES]:
        d = uk[j] / max(np.linalg.norm(uk[j]), 1e-12)
        f = by_group[start[j] : start[j + 1]]
        for _ in range(2):  # the rounded normal, then the faces' own (a plane's exact normal)
            support = float((v @ d).max())
            on = np.abs(v[mesh.faces[f, 0]] @ d - support) < 1e-3 * max(1.0, abs(support))
            if not on.any():
                break
            mean = (n[f[on]] * a[f[on], None]).sum(axis=0)
            if np.linalg.norm(mean) < 1e-12:
                break
            d = mean / np.linalg.norm(mean)
        support = float((v @ d).max())
        on = np.abs(v[mesh.faces[f, 0]] @ d - support) < 1e-3 * max(1.0, abs(support))
        found.append((d, float(a[f[on]].sum())))
    order = sorted(range(len(found)), key=lambda i: -found[i][1])  # stable: ties keep the group order
    out = [found[i] for i in order if found[i][1] > 0]
    if not out:
        return [found[order[0]]] if found else [(np.array([0.0, 0.0, -1.0]), 0.0)]
    return [out[0]] + [b for b in out[1:] if b[1] >= config.BED_BASE_MIN_MM2]


def down_rotation(down: np.ndarray) -> np.ndarray:
    """The rotation taking `down` to -z (Rodrigues)."""
    z = np.array([0.0, 0.0, -1.0])
    c = float(down @ z)
    axis = np.cross(down, z)
    s = float(np.linalg.norm(axis))
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def _turn(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _hull_points(v: np.ndarray) -> np.ndarray:
    """The vertices of the convex hull of `v` (all of `v` where it is flat)."""
    try:
        return v[ConvexHull(v).vertices]
    except (QhullError, ValueError):
        return v


def _turns(xy: np.ndarray) -> np.ndarray:
    """The turns (deg, in [0, 180)) tried for a footprint: 0 first, a grid of the half turn and
    the angles that lay each edge of the footprint's convex hull along x or y."""
    grid = np.arange(0.0, 180.0, config.BED_TURN_STEP_DEG)
    try:
        h = xy[ConvexHull(xy).vertices]
        e = np.roll(h, -1, axis=0) - h
        edge = -np.degrees(np.arctan2(e[:, 1], e[:, 0]))
        edge = np.concatenate([edge, edge + 90.0])
    except (QhullError, ValueError):
        edge = np.zeros(0)
    t = np.round(np.mod(np.concatenate([grid, edge]), 180.0), 6)
    t = np.unique(t[t < 180.0])
    return np.concatenate([[0.0], t[t != 0.0]])


def _extents(xy: np.ndarray, turns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(width, depth) of the footprint `xy` turned by each angle of `turns` (deg)."""
    r = np.radians(turns)[:, None]
    x = xy[:, 0][None, :] * np.cos(r) - xy[:, 1][None, :] * np.sin(r)
    y = xy[:, 0][None, :] * np.sin(r) + xy[:, 1][None, :] * np.cos(r)
    return np.ptp(x, axis=1), np.ptp(y, axis=1)


def pose(mesh: TriMesh, bed: tuple | None = None) -> BedPose:
    """The pose of a printed part on `bed` (width, depth, height, mm; None: the largest flat
    face down, unturned, centred at x = y = 0). On a bed the footprint is centred on the bed
    (its corner at the origin, as slicers' beds have it)."""
    pts = _hull_points(np.asarray(mesh.vertices, dtype=np.float64))
    bases = flat_bases(mesh)
    if bed is None:
        bases = bases[:1]
    W, D, H = (np.inf, np.inf, np.inf) if bed is None else (float(x) for x in bed)
    least = None  # (bed volume, base index, turn, w, d, h, bed)
    for i, (down, area) in enumerate(bases):
        R0 = down_rotation(down)
        w3 = pts @ R0.T
        h = float(np.ptp(w3[:, 2]))
        turns = _turns(w3[:, :2]) if bed is not None else np.zeros(1)
        w, d = _extents(w3[:, :2], turns)
        ok = (w <= W + FIT_EPS) & (d <= D + FIT_EPS) & (h <= H + FIT_EPS)
        if ok.any():
            j = 0 if ok[0] else int(np.argmax(np.where(ok, np.minimum(W - w, D - d), -np.inf)))
            return _placed(pts, down, R0, i, area, turns[j], bed, True if bed is not None else None)
        need = np.stack([np.maximum(W, w), np.maximum(D, d), np.full_like(w, max(H, h))], axis=1)
        vol = need.prod(axis=1)
        j = int(np.argmin(vol))
        if least is None or vol[j] < least[0] * (1 - 1e-9):
            least = (vol[j], i, turns[j], tuple(need[j]))
    _, i, turn, need = least
    down, area = bases[i]
    out = _placed(pts, down, down_rotation(down), i, area, turn, bed, False)
    out.least_bed = need
    return out


def box_frame(mesh: TriMesh, down: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The part lying on the base of outward normal `down`, turned so that its footprint's
    bounding rectangle is the smallest: (the rotation R, x_lying = R @ x; its extents along the
    lying x, y, z, mm)."""
    pts = _hull_points(np.asarray(mesh.vertices, dtype=np.float64))
    R0 = down_rotation(down)
    w3 = pts @ R0.T
    turns = _turns(w3[:, :2])
    w, d = _extents(w3[:, :2], turns)
    j = int(np.argmin(w * d))
    return _turn(turns[j]) @ R0, np.array([w[j], d[j], np.ptp(w3[:, 2])])


def cached_pose(mesh: TriMesh, bed: tuple | None = None) -> BedPose:
    """pose(mesh, bed), computed once per mesh and bed (kept on the mesh)."""
    key = None if bed is None else tuple(float(x) for x in bed)
    cache = mesh.__dict__.setdefault("_poses", {})
    if key not in cache:
        cache[key] = pose(mesh, key)
    return cache[key]


def _placed(pts, down, R0, base, area, turn, bed, fits) -> BedPose:
    """The pose of base `base` turned by `turn` deg: on z = 0, its footprint centred on the bed."""
    R = _turn(turn) @ R0
    w = pts @ R.T
    lo, hi = w.min(axis=0), w.max(axis=0)
    centre = np.zeros(2) if bed is None else np.array([bed[0], bed[1]], dtype=np.float64) / 2
    t = np.array([centre[0] - (lo[0] + hi[0]) / 2, centre[1] - (lo[1] + hi[1]) / 2, -lo[2]])
    size = hi - lo
    return BedPose(R, t, down, base, area, float(turn), (float(size[0]), float(size[1])), float(size[2]), fits)


def overhang_mm2(mesh: TriMesh, p: BedPose) -> float:
    """The area (mm^2) of a part, as it lies in pose `p`, that faces down more steeply than
    config.OVERHANG_DEG from the vertical without lying on the bed: what needs supports."""
    placed = p.placed(mesh)
    n = placed.face_normals()
    z = placed.vertices[placed.faces].mean(axis=1)[:, 2]
    down = (n[:, 2] < -np.sin(np.radians(config.OVERHANG_DEG))) & (z > 0.1)
    return float(placed.face_areas()[down].sum())


def pin_plates(meshes: list, gap: float, bed: tuple | None = None) -> list[list[tuple[int, TriMesh]]]:
    """The channel pins on plates: each on its largest flat face, turned to its tightest
    footprint with its long side along y (along x where y is too short, else as the bed's pose
    turns it), in rows along x `gap` apart: the deepest pins first, each in the first row with
    room, a new row where none has, a new plate where the bed's depth is full; each plate centred
    on the bed (at x = y = 0 without one, all on one plate). A pin that fits no bed alone gets a
    plate of its own. The poses are the cached ones (the checks, design.json, the printing and the
    3MF files all ask). Returns the plates, each [(index into `meshes`, placed TriMesh)]."""
    W, D = (np.inf, np.inf) if bed is None else (float(bed[0]), float(bed[1]))
    lying = []
    for m in meshes:
        R, ext = box_frame(m, cached_pose(m).down)
        if ext[0] > ext[1]:
            R, ext = _turn(90.0) @ R, ext[[1, 0, 2]]
        if ext[1] > D + FIT_EPS:  # too long for the depth: along the width, else as the bed takes it
            R = _turn(90.0) @ R if ext[1] <= W + FIT_EPS else cached_pose(m, bed).R
        v = m.vertices @ R.T
        lying.append(TriMesh(v - v.min(axis=0), m.faces))
    order = sorted(range(len(meshes)), key=lambda i: -float(np.ptp(lying[i].vertices[:, 1])))
    plates = []  # each: (placed pins, rows [y, depth, x used])
    for i in order:
        w, d = np.ptp(lying[i].vertices[:, :2], axis=0)
        spot = _first_fit(plates, w, d, gap, W, D)
        if spot is None:  # a plate of its own
            plates.append(([], [[0.0, d, 0.0]]))
            spot = (len(plates) - 1, 0)
        k, r = spot
        row = plates[k][1][r]
        plates[k][0].append((i, TriMesh(lying[i].vertices + np.array([row[2], row[0], 0.0]), lying[i].faces)))
        row[2] += w + gap
    return [_centred(p, bed) for p, _ in plates]


def _first_fit(plates: list, w: float, d: float, gap: float, W: float, D: float) -> tuple | None:
    """(plate, row) where a pin w x d fits: the first row with room along x and depth enough, else
    a new row below the plate's last one; None when no plate has either."""
    for k, (_, rows) in enumerate(plates):
        for r, (_, depth, x) in enumerate(rows):
            if x + w <= W + FIT_EPS and d <= depth + FIT_EPS:
                return k, r
        y = rows[-1][0] + rows[-1][1] + gap
        if y + d <= D + FIT_EPS:
            rows.append([y, d, 0.0])
            return k, len(rows) - 1
    return None


def _centred(plate: list, bed: tuple | None) -> list:
    v = np.concatenate([m.vertices for _, m in plate])
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre = np.zeros(2) if bed is None else np.array([bed[0], bed[1]], dtype=np.float64) / 2
    shift = np.array([centre[0] - (lo[0] + hi[0]) / 2, centre[1] - (lo[1] + hi[1]) / 2, -lo[2]])
    return [(i, TriMesh(m.vertices + shift, m.faces)) for i, m in plate]


def pin_files(names: list, meshes: list, gap: float, bed: tuple | None) -> dict:
    """{pin name: its plate's print file}: pins.3mf for one plate, else pins_1.3mf, pins_2.3mf..."""
    plates = pin_plates(meshes, gap, bed)
    out = {}
    for k, plate in enumerate(plates, start=1):
        f = "pins.3mf" if len(plates) == 1 else f"pins_{k}.3mf"
        out.update({names[i]: f for i, _ in plate})
    return out


def bed_text(bed: tuple) -> str:
    """'250 x 210 x 220'"""
    return " x ".join(f"{float(x):g}" for x in bed)
