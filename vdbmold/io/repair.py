"""Stage 1a, the repairs: a triangle mesh made fit to bound a solid, each repair counted and
reported.

In order: dropping degenerate and duplicate faces, dropping debris (parts far smaller than the
main one), a fan across each small hole of a larger part (the dropouts of a scan), making the
winding consistent, turning inside-out closed parts and inward-facing open parts outward. Other
openings are left as they are: no fan is laid across a scan's rim (across the rims of
overlapping scans a fan is a wall through the object). The solid stage closes them with the
generalized winding number of all parts together (analysis/solid.solidify_open).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from vdbmold import config
from vdbmold.errors import InputError
from vdbmold.io.mesh_topology import (
    boundary_loops,
    components,
    consistent_winding,
    duplicate_faces,
    edge_table,
    loop_shape,
)
from vdbmold.kernels.fast_winding import WindingTree


@dataclass
class _Work:
    """The mesh under repair, what the repairs did to it, and its topology while it is known
    (None once the faces changed)."""

    vertices: np.ndarray
    faces: np.ndarray
    repairs: list = field(default_factory=list)
    clean: bool = True
    closed: bool = True
    table: tuple | None = None  # edge_table(faces)
    loops: list | None = None  # boundary_loops(faces, table)
    parts: tuple | None = None  # components(len(vertices), faces)

    def note(self, what: str, count, detail: str) -> None:
        self.repairs.append({"what": what, "count": int(count), "detail": detail})

    def set_faces(self, faces: np.ndarray) -> None:
        """New faces: the topology computed for the old ones no longer holds."""
        self.faces = faces
        self.table = self.loops = self.parts = None

    def components(self) -> tuple:
        """(n, vertex labels, face labels) of the faces as they are now."""
        if self.parts is None or len(self.parts[2]) != len(self.faces):
            self.parts = components(len(self.vertices), self.faces)
        return self.parts


def repair_mesh(vertices: np.ndarray, faces: np.ndarray, params: dict, topology: tuple | None = None) -> tuple:
    """Repair a mesh so that it can bound a solid.

    vertices (n, 3) float64 mm, faces (m, 3) int64; params: `debris` (the parameter table's).
    Returns (vertices, faces, repairs, clean, closed): `repairs` lists {"what", "count", "detail"};
    `clean` is True when the surface needed nothing but vertex welding and is closed and
    consistently oriented; `closed` when no opening is left (slits, edges used twice the same
    way, do not count: the ray-stab vote of `solid.solidify` survives them). Openings other than
    small holes stay open (see the module's docstring). `topology` is what `load._diagnose`
    computed for these faces (edge table, components, boundary loops), reused while the faces
    are unchanged.
    """
    w = _Work(vertices, faces)
    if topology is not None:
        w.table, w.parts, w.loops = topology
    area2 = _drop_degenerate_faces(w)
    area2 = _drop_duplicate_faces(w, area2)
    if len(w.faces) == 0:
        raise InputError("the mesh has no triangle with a non-zero area")
    _drop_debris(w, area2, params["debris"])
    _fill_small_holes(w)
    _make_winding_consistent(w)
    edge_open = _turn_inside_out_parts(w)
    if edge_open.any():
        _turn_open_parts_outward(w, edge_open)
    _note_nonmanifold_edges(w)
    used = np.zeros(len(w.vertices), dtype=bool)
    used[w.faces.ravel()] = True
    remap = np.cumsum(used) - 1
    return w.vertices[used], remap[w.faces], w.repairs, w.clean, w.closed


def _drop_degenerate_faces(w: _Work) -> np.ndarray:
    """Zero-area faces out (refuses a mesh of zero extent); returns twice the remaining faces'
    areas."""
    vertices, faces = w.vertices, w.faces
    tri = vertices[faces]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    diag = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    if diag == 0:
        raise InputError("the mesh has zero extent (all vertices coincide)")
    bad = (
        (area2 <= (1e-12 * diag) ** 2)
        | (faces[:, 0] == faces[:, 1])
        | (faces[:, 1] == faces[:, 2])
        | (faces[:, 2] == faces[:, 0])
    )
    if bad.any():
        w.note("removed degenerate faces", bad.sum(), "zero-area triangles")
        w.set_faces(faces[~bad])
        area2 = area2[~bad]
    return area2


def _drop_duplicate_faces(w: _Work, area2: np.ndarray) -> np.ndarray:
    """Faces listed twice (in any vertex order) kept once; returns their doubled areas."""
    first = duplicate_faces(w.faces)
    if len(first) < len(w.faces):
        w.note("removed duplicate faces", len(w.faces) - len(first), "triangles listed twice")
        w.set_faces(w.faces[first])
        area2 = area2[first]
        w.clean = False
    return area2


def _drop_debris(w: _Work, area2: np.ndarray, debris: float) -> None:
    """Parts whose area is below `debris` of the largest part's dropped."""
    n_comp, _, flab = w.components()
    comp_area = np.bincount(flab, weights=area2 / 2, minlength=n_comp)
    has_faces = np.bincount(flab, minlength=n_comp) > 0
    small = has_faces & (comp_area < debris * comp_area.max())
    if small.any():
        drop = small[flab]
        w.note(
            "dropped debris",
            int(small.sum()),
            f"{int(drop.sum())} triangles in parts below {debris:.0%} of the largest "
            f"part's area ({comp_area[small].sum():.1f} mm^2 in all)",
        )
        w.set_faces(w.faces[~drop])
        w.clean = False


def _fill_small_holes(w: _Work) -> None:
    """A fan across each small hole of a large part (the dropouts of a scan); every other opening
    (a scan's rim, a base never seen) is noted and left to the winding number in the solid stage.
    Loops of fewer than 3 vertices are slits (an edge used twice the same way), not openings."""
    if w.table is None:
        w.table = edge_table(w.faces)
        w.loops = boundary_loops(w.faces, w.table)
    loops = [lp for lp in w.loops if len(np.unique(lp)) >= 3]
    if not loops:
        return
    w.clean = False
    n_comp, vlab, flab = w.components()
    vertices, faces = w.vertices, w.faces
    tri = vertices[faces]
    part_area = np.bincount(
        flab,
        weights=np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) / 2,
        minlength=n_comp,
    )
    width = np.array([loop_shape(vertices, lp)[0] for lp in loops])
    part = np.array([vlab[lp[0, 0]] for lp in loops])
    small = (width <= config.SMALL_HOLE_MM) & (part_area[part] >= config.SMALL_HOLE_PART_RATIO * width**2)
    if small.any():
        w.vertices, faces = _fill_loops(vertices, faces, [lp for lp, s in zip(loops, small) if s])
        w.set_faces(faces)
        w.table = edge_table(faces)
        w.note(
            "filled small holes",
            int(small.sum()),
            f"holes up to {config.SMALL_HOLE_MM:g} mm across in larger parts, each closed by a fan from its centre",
        )
    if (~small).any():
        w.closed = False
        w.note(
            "left openings to the winding number",
            int((~small).sum()),
            f"boundary loops, the widest {width[~small].max():.1f} mm across; no triangle is added: the "
            "solid's sign comes from the generalized winding number of all parts together, which spans them",
        )


def _fill_loops(vertices: np.ndarray, faces: np.ndarray, loops: list) -> tuple:
    """Fan-fill each loop from its centroid; the fan follows the surrounding orientation."""
    new_v = [vertices]
    new_f = [faces]
    n = len(vertices)
    for loop in loops:
        new_v.append(vertices[loop[:, 0]].mean(axis=0)[None])
        # loop edges (a, b) are edges of existing faces; the patch walks them as (b, a)
        new_f.append(np.column_stack([loop[:, 1], loop[:, 0], np.full(len(loop), n)]))
        n += 1
    return np.concatenate(new_v), np.concatenate(new_f)


def _make_winding_consistent(w: _Work) -> None:
    """Faces reoriented to agree with their neighbours (trimesh's fix_winding) where they do not."""
    table = w.table
    if consistent_winding(table[0], table[3], table[4]):
        return
    m = trimesh.Trimesh(w.vertices, w.faces, process=False)
    trimesh.repair.fix_winding(m)
    w.set_faces(np.asarray(m.faces, dtype=np.int64))
    w.note("made the winding consistent", 1, "faces reoriented to agree with their neighbours")
    w.clean = False
    w.table = edge_table(w.faces)


def _turn_inside_out_parts(w: _Work) -> np.ndarray:
    """Closed parts of negative volume reversed (an inverted part overlapping another would cancel
    it in the winding number). Returns (parts,) bool: the parts with an open or non-manifold edge."""
    counts, inv_e = w.table[4], w.table[3]
    n_comp, _, flab = w.components()
    open_edges_per_face = (counts[inv_e] != 2).reshape(-1, 3).sum(axis=1)
    edge_open = np.bincount(flab, weights=open_edges_per_face, minlength=n_comp) > 0
    tri = w.vertices[w.faces]
    vol6 = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2]))
    comp_vol = np.bincount(flab, weights=vol6, minlength=n_comp)
    inverted = ~edge_open & (comp_vol < 0)
    if inverted.any():
        flip = inverted[flab]
        faces = w.faces.copy()
        faces[flip] = faces[flip][:, ::-1]
        w.faces = faces  # the same edges and parts
        w.note(
            "turned inside-out parts outward",
            int(inverted.sum()),
            f"{int(flip.sum())} triangles of closed parts with negative volume reversed",
        )
        w.clean = False
    return edge_open


def _turn_open_parts_outward(w: _Work, edge_open: np.ndarray) -> None:
    """Open parts facing inward (a range scan stored facing away from its scanner) reversed: the
    winding number needs every part facing outward (`outward_flips`)."""
    n_comp, _, flab = w.components()
    open_parts = np.nonzero(edge_open & (np.bincount(flab, minlength=n_comp) > 0))[0]
    turn = open_parts[outward_flips(w.vertices, w.faces, flab, open_parts)]
    if len(turn):
        flip = np.isin(flab, turn)
        faces = w.faces.copy()
        faces[flip] = faces[flip][:, ::-1]
        w.faces = faces  # the same edges and parts
        w.note(
            "turned open parts outward",
            len(turn),
            f"{int(flip.sum())} triangles of open parts that faced inward reversed",
        )
        w.clean = False


def _note_nonmanifold_edges(w: _Work) -> None:
    """Edges of more than two faces are kept, and noted."""
    counts = w.table[4]
    if (counts > 2).any():
        w.clean = False
        w.note(
            "found non-manifold edges",
            int((counts > 2).sum()),
            "kept; the solid's sign comes from winding numbers, which tolerate them",
        )


def outward_flips(
    vertices: np.ndarray,
    faces: np.ndarray,
    labels: np.ndarray,
    parts: np.ndarray,
    samples: int = 16,
    offset: float | None = None,
) -> np.ndarray:
    """Which open parts face inward and should be turned: (len(parts),) bool.

    vertices (n, 3), faces (m, 3); labels (m,) the part of each face; parts: the part ids to test.
    First all the parts together: their flux sum (c_t - C) . a_t n_t about the soup's centroid C
    is negative when they face inward as a whole (a single range scan stored facing away from
    its scanner). Then each part against the others: at `samples` of its triangles, the winding
    number of all the other parts is larger just behind the triangle (offset along -n) than just
    in front of it when the part faces outward, whatever the part's own orientation. Parts that
    most of their samples find facing the other way are turned one at a time, the worst first,
    each turn changing what the others see (a wrong neighbour must not turn a right part). A part
    holding more than half of the area keeps the first test's verdict (too few others to judge).
    `offset` defaults to 1 % of the bounding box's diagonal (mm).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    labels = np.asarray(labels)
    parts = np.asarray(parts)
    tri = v[f]
    av = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    in_parts = np.isin(labels, parts)
    area = np.linalg.norm(av, axis=1)
    c = tri.mean(axis=1)
    flips = np.zeros(len(parts), dtype=bool)
    if _faces_inward_together(c[in_parts], av[in_parts], area[in_parts]):
        flips[:] = True
    if len(parts) < 2:
        return flips
    if offset is None:
        offset = 0.01 * float(np.linalg.norm(np.ptp(v, axis=0)))
    order = np.argsort(labels, kind="stable")
    lo = np.searchsorted(labels[order], parts)
    hi = np.searchsorted(labels[order], parts, side="right")
    owned = [order[a:b] for a, b in zip(lo, hi)]  # the faces of each part
    part_area = np.array([area[own].sum() for own in owned])
    total = part_area.sum()
    judged = (part_area >= 0.005 * total) & (part_area <= 0.5 * total)
    if not judged.any():
        return flips
    q, owner, behind = _samples_both_sides(owned, judged, c, av, area, samples, offset)
    W, W_rest = _part_windings(v, f, owned, judged, in_parts, flips, q)
    return _turn_worst_first(W, W_rest, flips, judged, owner, behind)


def _faces_inward_together(c: np.ndarray, av: np.ndarray, area: np.ndarray) -> bool:
    """The first test: the flux sum (c_t - C) . a_t n_t of the faces (centroids c, area vectors
    av) about their area-weighted centroid C is negative."""
    centre = (c * area[:, None]).sum(axis=0) / max(area.sum(), 1e-300)
    return bool(np.einsum("ij,ij->", c - centre, av) < 0)


def _samples_both_sides(owned, judged, c, av, area, samples, offset) -> tuple:
    """Points just behind and just in front of `samples` faces of each judged part, outward as
    the part now stands: (points (k, 3), the part of each, +1 behind / -1 in front)."""
    pts, owner = [], []
    for k in np.nonzero(judged)[0]:
        own = owned[k]
        pick = own[np.linspace(0, len(own) - 1, min(samples, len(own))).astype(np.int64)]
        n = av[pick] / np.maximum(area[pick], 1e-300)[:, None]
        pts += [c[pick] - offset * n, c[pick] + offset * n]
        owner += [np.full(len(pick), k), np.full(len(pick), k)]
    behind = np.concatenate([np.ones(len(p)) if i % 2 == 0 else -np.ones(len(p)) for i, p in enumerate(pts)])
    return np.concatenate(pts), np.concatenate(owner), behind


def _part_windings(v, f, owned, judged, in_parts, flips, q) -> tuple:
    """W (parts, samples): each judged part's winding number at every sample, as the part stands
    in the input; W_rest (samples,): that of the faces of the parts not judged and of no part, as
    they stand after the first test."""
    W = np.zeros((len(owned), len(q)))
    rest = np.ones(len(f), dtype=bool)
    for k in np.nonzero(judged)[0]:
        own = owned[k]
        rest[own] = False
        W[k] = WindingTree(v, f[own])(q)
    W_rest = np.zeros(len(q))
    if rest.any():
        fr = f.copy()
        if flips.any():  # the first test turned every part
            turned = in_parts & rest
            fr[turned] = fr[turned][:, ::-1]
        W_rest = WindingTree(v, fr[rest])(q)
    return W, W_rest


def _turn_worst_first(W, W_rest, flips, judged, owner, behind) -> np.ndarray:
    """The parts that most of their samples find facing inward turned one at a time, the worst
    first, each turn changing what the others see; returns the updated `flips`."""
    s = np.where(flips, -1.0, 1.0)
    for _ in range(int(judged.sum())):
        wsum = s @ W + W_rest
        others = wsum[None, :] - s[:, None] * W  # (parts, samples): the field without part k
        votes = np.zeros(len(flips))
        for k in np.nonzero(judged)[0]:
            mine = owner == k
            # behind minus front, with the part's own current orientation defining "behind"
            diff = others[k, mine] * behind[mine]
            half = mine.sum() // 2
            votes[k] = s[k] * np.sum(np.sign(diff[:half] + diff[half:])) / half
        worst = int(np.argmin(np.where(judged, votes, np.inf)))
        if votes[worst] > -0.5:
            break
        s[worst] = -s[worst]
        flips[worst] = ~flips[worst]
    return flips
