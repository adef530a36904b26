"""Pour holes, vents and the pins that form them (paper figure 9's pipes).

Resin: a pour hole starts at the top of each body of the object cavity along the resin direction
u (no runner joins separate bodies), the vents at the pocket maxima the pouring stage reports; each runs straight up (along u, or tilted
up to VENT_MAX_TILT_DEG where the object is in the way) to beyond the prism's wall, through the
silicone and the shell. The silicone channels are formed by pins, printed apart: while silicone
piece k is cast, each pin goes through its hole in the shell (or metamold), across the empty
cavity, into a socket in the metamold's object; after curing it is pulled out. In the final
mold the channels are open.

Silicone: while piece k is cast the container stands with directions.silicone[k].up up; its
pour hole starts at the piece's highest point, its vents at its pocket maxima, and each is a
hole through the container's wall (shell k or metamold k) only: the silicone that cures in it
is trimmed.

A channel is a straight cylinder; `clear` says whether it misses the cavity it must not cross
(the object for resin channels, the piece itself for silicone ones): whether no point of its axis
lies within its radius of that cavity.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from vdbmold import config
from vdbmold.geometry import candidate_directions, orthonormal_basis
from vdbmold.grid import Grid
from vdbmold.io.mesh_topology import components
from vdbmold.kernels import edt
from vdbmold.parts.meshes import _manifold3d

if TYPE_CHECKING:  # manifold3d is imported late (meshes._manifold3d): for the annotations only
    from manifold3d import Manifold

    from vdbmold.parts.prism import Prism

#: The test a channel is routed with: inside(points (n, 3) mm, radius mm) -> bool (n,), whether a
#: channel of that radius whose axis passes through each point cuts what it must not cross.
Inside = Callable[[np.ndarray, float], np.ndarray]


@dataclass
class Channel:
    kind: str  # "pour hole" | "vent"
    part: str  # "resin" | "silicone_1" | "silicone_2"
    start: np.ndarray  # (3,) mm, on the cavity surface
    direction: np.ndarray  # (3,) unit, pointing away from the cavity (up while pouring)
    length: float  # mm, from start to beyond the prism wall
    diameter: float  # mm
    clear: bool = True
    tilt_deg: float = 0.0
    through: list = field(default_factory=list)  # parts it passes through (filled in later)
    pockets: int = 1  # the air pockets a vent serves (those closer than VENT_MERGE_MM share one)

    @property
    def end(self) -> np.ndarray:
        return self.start + self.length * self.direction

    def to_dict(self) -> dict:
        out = {
            "kind": self.kind,
            "part": self.part,
            "position": self.start.tolist(),
            "direction": self.direction.tolist(),
            "diameter_mm": self.diameter,
            "length_mm": round(self.length, 2),
            "clear": bool(self.clear),
            "tilt_deg": round(self.tilt_deg, 1),
            "through": list(self.through),
        }
        if self.kind == "vent":
            out["pockets"] = int(self.pockets)
        return out


def exit_length(
    start: np.ndarray,
    direction: np.ndarray,
    prism: Prism,
    beyond: float,
    outer: Manifold | None = None,
    reach: float = 0.0,
) -> float:
    """Length from `start` along `direction` to `beyond` mm past the prism's wall, or past the
    last wall of `outer` (a manifold: the prism with its flange) within `reach` mm beyond the
    prism."""
    n, o = prism.normals, prism.offsets
    nd = n @ direction
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(nd > 1e-12, (o - n @ start) / nd, np.inf)
    L = float(max(np.min(t), 0.0))
    if outer is not None and reach > 0:
        far = L + reach + beyond
        hits = outer.ray_cast(np.asarray(start).tolist(), (np.asarray(start) + far * np.asarray(direction)).tolist())
        if hits:
            L = max(L, hits[-1].distance * far)
    return L + beyond


def _blocked(start, direction, length, radius, inside, step):
    """Whether the cylinder from `start` cuts what `inside(points, radius)` says it must not cross
    (its axis sampled every `step` mm), after leaving its own start by one radius plus a step."""
    t = np.arange(radius + 2 * step, length, step)
    if len(t) == 0:
        return False
    return bool(np.any(inside(start[None, :] + t[:, None] * direction[None, :], radius)))


def route(
    start: np.ndarray,
    up: np.ndarray,
    prism: Prism,
    radius: float,
    inside: Inside,
    step: float,
    beyond: float,
    outer: Manifold | None = None,
    reach: float = 0.0,
) -> tuple[np.ndarray, float, bool, float]:
    """The straightest clear direction from `start`: `up` itself, else the candidate within
    VENT_MAX_TILT_DEG of it with the smallest tilt. Returns (direction, length, clear, tilt)."""
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    L = exit_length(start, up, prism, beyond, outer, reach)
    if not _blocked(start, up, L, radius, inside, step):
        return up, L, True, 0.0
    dirs = candidate_directions(config.VENT_ROUTE_CANDIDATES)
    cosang = dirs @ up
    keep = cosang >= np.cos(np.radians(config.VENT_MAX_TILT_DEG))
    order = np.argsort(-cosang[keep], kind="stable")
    for d in dirs[keep][order]:
        L = exit_length(start, d, prism, beyond, outer, reach)
        if not _blocked(start, d, L, radius, inside, step):
            return d, L, True, float(np.degrees(np.arccos(np.clip(d @ up, -1, 1))))
    return up, exit_length(start, up, prism, beyond, outer, reach), False, 0.0


def resin_channels(
    object_vertices: np.ndarray,
    pouring: dict,
    prism: Prism,
    object_inside: Inside,
    params: dict,
    step: float,
    outer: Manifold | None = None,
    reach: float = 0.0,
    object_faces: np.ndarray | None = None,
) -> list[Channel]:
    """The resin pour holes and vents (list of Channel): a pour hole at the top of each body of
    the object (`object_faces`' connected parts, but for one whose top lies inside another: the
    two are one body), since no runner joins them; without `object_faces`, one at the top."""
    v = np.asarray(object_vertices, dtype=np.float64)
    u = np.asarray(pouring["resin"]["up"], dtype=np.float64)
    u = u / np.linalg.norm(u)
    beyond = config.CHANNEL_BEYOND_WALL
    out = []
    seen = [v[int(np.argmax(v @ u))]]
    if object_faces is not None:
        f = np.asarray(object_faces, dtype=np.int64)
        _, _, label = components(len(v), f)
        for c in np.unique(label):
            idx = np.unique(f[label == c])
            p = v[idx[int(np.argmax(v[idx] @ u))]]
            if min(np.linalg.norm(p - s) for s in seen) < params["pour_diameter"]:
                continue
            if not object_inside(p[None], -step)[0]:
                seen.append(p)
    for top in seen:
        d, L, ok, tilt = route(top, u, prism, params["pour_diameter"] / 2, object_inside, step, beyond, outer, reach)
        out.append(Channel("pour hole", "resin", top, d, L, params["pour_diameter"], ok, tilt))

    pockets = [
        vent["position"]
        for vent in pouring.get("vents", [])
        if vent.get("part") == "resin" and vent.get("kind") == "vent"
    ]
    for p, n in vent_points(v, pockets, u, seen, params["pour_diameter"]):
        d, L, ok, tilt = route(p, u, prism, params["vent_diameter"] / 2, object_inside, step, beyond, outer, reach)
        out.append(Channel("vent", "resin", p, d, L, params["vent_diameter"], ok, tilt, pockets=n))
    return out


def silicone_channels(
    k: int,
    piece_vertices: np.ndarray,
    up: np.ndarray,
    pocket_positions: list,
    prism: Prism,
    piece_inside: Inside,
    params: dict,
    step: float,
    outer: Manifold | None = None,
    reach: float = 0.0,
) -> list[Channel]:
    """Pour hole and vents for casting silicone piece k (list of Channel)."""
    v = np.asarray(piece_vertices, dtype=np.float64)
    u = np.asarray(up, dtype=np.float64)
    u = u / np.linalg.norm(u)
    beyond = config.CHANNEL_BEYOND_WALL
    name = f"silicone_{k}"
    top = v[int(np.argmax(v @ u))]
    d, L, ok, tilt = route(top, u, prism, params["pour_diameter"] / 2, piece_inside, step, beyond, outer, reach)
    out = [Channel("pour hole", name, top, d, L, params["pour_diameter"], ok, tilt)]
    for p, n in vent_points(v, pocket_positions, u, [top], params["pour_diameter"]):
        d, L, ok, tilt = route(p, u, prism, params["vent_diameter"] / 2, piece_inside, step, beyond, outer, reach)
        out.append(Channel("vent", name, p, d, L, params["vent_diameter"], ok, tilt, pockets=n))
    return out


def vent_points(vertices: np.ndarray, pockets: list, up: np.ndarray, taken: list, near: float) -> list:
    """Where the vents of the air pockets at `pockets` start: each pocket's position snapped to
    the nearest of `vertices` (the cavity's surface), highest first along `up`. A pocket within
    `near` mm of a channel already there (`taken`: the pour holes' starts) is served by it; one
    within config.VENT_MERGE_MM of a vent kept before it (so no lower) shares that vent, two
    holes that close would merge into one slot in the wall anyway. Returns [(start (3,), the
    number of pockets it serves)]; `taken` gets the vents' starts appended."""
    if not len(pockets):
        return []
    v = np.asarray(vertices, dtype=np.float64)
    _, i = cKDTree(v).query(np.asarray(pockets, dtype=np.float64).reshape(-1, 3))
    pts = v[np.asarray(i, dtype=np.int64)]
    pts = pts[np.argsort(-(pts @ up), kind="stable")]
    kept: list = []
    for p in pts:
        if min((np.linalg.norm(p - t) for t in taken), default=np.inf) < near:
            continue
        d = [np.linalg.norm(p - q) for q, _ in kept]
        j = int(np.argmin(d)) if d else -1
        if j >= 0 and d[j] < config.VENT_MERGE_MM:
            kept[j] = (kept[j][0], kept[j][1] + 1)
            continue
        kept.append((p, 1))
    taken.extend(p for p, _ in kept)
    return kept


def piece_inside(sides: np.ndarray, k: int, grid: Grid) -> Inside:
    """The Inside test of silicone piece k's channels: the points whose nearest voxel of `grid`
    lies within `radius` of a voxel of piece k (`sides`, the side labels; the distance between
    voxel centres, exact: kernels.edt), as the object's test takes the points within `radius` of
    the object. A channel whose axis passes the piece by less than its radius cuts the piece (its
    hole would groove the container's wall beside the cavity): it is blocked."""
    dist = edt.distance(sides != k, grid.voxel_size)  # mm to the nearest voxel of piece k (0 on them)

    def inside(pts, radius):
        q = np.rint(grid.world_to_index(pts)).astype(np.int64)
        ok = np.all((q >= 0) & (q < np.asarray(grid.shape)), axis=1)
        out = np.zeros(len(pts), dtype=bool)
        out[ok] = dist[tuple(q[ok].T)] <= radius
        return out

    return inside


def cylinder(start: np.ndarray, end: np.ndarray, radius: float, segments: int = 32) -> Manifold:
    """A manifold3d cylinder from `start` to `end` (mm)."""

    mf = _manifold3d()
    a = np.asarray(start, dtype=np.float64)
    b = np.asarray(end, dtype=np.float64)
    axis = b - a
    L = float(np.linalg.norm(axis))
    x, y, z = orthonormal_basis(axis)
    c = mf.Manifold.cylinder(L, float(radius), float(radius), int(segments), False)
    m = np.column_stack([x, y, z, a])  # 3 x 4: columns are the images of x, y, z, and the shift
    return c.transform(m.tolist())


def channel_hole(ch: Channel, radius: float, below: float = 0.0) -> Manifold:
    """The channel's cylinder of `radius`, from `below` mm under its start to its end."""
    return cylinder(ch.start - below * ch.direction, ch.end, radius)
