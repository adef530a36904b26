"""The metamolds: metamold k and shell half k close a container whose cavity is silicone piece k.

metamold_k = (P u F) - shell_k - piece_k - bolt holes - channel holes - piece k's pour and vent
             holes, with the flange's pins (k = 2) or sockets (k = 1) of the half it stands in for.

So it is everything of the prism that is neither shell k nor piece k: the other half of the
prism (where shell 3-k and piece 3-k go in the final mold), the object itself (piece k's inner
face), and every membrane of piece k as a wall of the slit's shape standing out of the object
and the parting surface - one body, matching piece k and shell k exactly because it is made of
their complement (the paper: "the metamold and the plastic shell are cut so that they exactly
match"). The two halves are bolted through the same flange holes as the final mold.

Demoulding: after curing, pull the channel pins out, unbolt and lift shell k off along its
pull direction, then peel silicone piece k off the metamold the way it will come off the cast:
it opens along its slits, and the membrane walls slide out of them.

The material-saving form (`*_plate`): the metamold within `plate` mm of piece k's side of the
prism, {G_k < plate}: a plate that follows the parting surface and the seam ribbon, the object's
piece-k half, the membrane walls and the flange, instead of a solid half-prism.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from vdbmold import config
from vdbmold.analysis.cut_mesh import trilinear
from vdbmold.grid import Grid
from vdbmold.parts.meshes import TriMesh, _manifold3d, face_components, field_manifold, from_manifold, to_manifold

if TYPE_CHECKING:  # manifold3d is imported late (meshes._manifold3d): for the annotations only
    from manifold3d import Manifold


def metamold(P_fl: Manifold, outer_k: Manifold, piece_big: Manifold, holes: Manifold, pins: Manifold) -> Manifold:
    """The block metamold: P_fl less shell k's place beyond H (`outer_k`) and piece k, the piece
    reaching a little beyond H into that place (`piece_big`): no surface of the one coincides
    with one of the other, so the difference is clean; plus the pins, less the holes."""
    return ((P_fl - outer_k - piece_big) + pins) - holes


def plate(
    block: Manifold,
    G: np.ndarray,
    k: int,
    sdf_p: np.ndarray,
    clip: float,
    grid: Grid,
    thickness: float,
    nudge: tuple | list = (0.0, 0.0, 0.0),
) -> Manifold:
    """The material-saving form of block metamold k: its part within `thickness` of side k,
    {G_k < thickness} (G_1 = G, G_2 = -G) cut at sdf_p = clip like the other fields (`nudge`: a
    translation of that surface off the grid's lattice, mm). The field is made in one array."""
    field = np.negative(G) if k == 2 else G.copy()
    field -= np.float32(thickness)
    cut = sdf_p - np.float32(clip)
    np.maximum(field, cut, out=field)
    del cut
    return block ^ field_manifold(field, grid, overwrite=True).translate(list(nudge))


def walls_at_the_hull(
    block: Manifold, phi_h: np.ndarray, grid: Grid, h: float, crumb: float = 0.0
) -> tuple[Manifold, Manifold | None, int, list]:
    """A membrane that reaches dH (a slit through to the piece's outer face) has its wall standing
    on the shell's inner face, not on the metamold: such walls come out of the block as bodies of
    their own. So do slivers of the cut where the piece's face and the shell's place meet along
    the seam (thinner than a tenth of a voxel: dropped), and crumbs away from dH smaller than
    `crumb` mm^3: where a channel hole crosses a membrane wall near its end, it cuts the wall's
    tip off the block (the bunny scan at 0.5 mm: 0.1 mm^3 beside the resin pour hole), a body no
    printer makes; it is dropped, and the silicone fills its place, a bridge across the slit that
    thin (the maker cuts it). Returns (the block without them, the walls grown a little into the
    shell's place to join it, or None, the slivers dropped, the crumbs dropped: (centre, mm^3)).

    The bodies are told apart on the block's mesh (manifold3d's decompose: 4 s for the
    knot's 450 slivers)."""
    mesh = from_manifold(block)
    n, lab = face_components(mesh.faces)
    if n < 2:
        return block, None, 0, []
    t = mesh.vertices[mesh.faces]
    vol = np.bincount(lab, weights=np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])) / 6.0, minlength=n)
    area = np.bincount(lab, weights=mesh.face_areas(), minlength=n)
    main = int(np.argmax(vol))
    kind = np.zeros(n, np.int8)  # 0 keep, 1 sliver, 2 wall
    kind[vol < 0.1 * h * area / 2] = 1  # mean thickness below a tenth of a voxel (or a void's skin)
    kind[main] = 0
    ph = ndimage.map_coordinates(phi_h, grid.world_to_index(mesh.vertices).T, order=1, mode="nearest")
    near = np.zeros(n, bool)
    np.maximum.at(near, lab, ph[mesh.faces].max(axis=1) > -2 * h)
    kind[(kind == 0) & near & (np.arange(n) != main)] = 2
    kind[(kind == 0) & ~near & (vol < crumb) & (np.arange(n) != main)] = 3

    # the faces of each body, grouped once: a body's mesh is cut from its own faces (a design
    # with a thousand small walls: minutes, where each one is cut from the whole block)
    order = np.argsort(lab, kind="stable")
    start = np.concatenate([[0], np.cumsum(np.bincount(lab, minlength=n))])

    def sub_faces(f):
        used, f = np.unique(f, return_inverse=True)
        return TriMesh(mesh.vertices[used], f.reshape(-1, 3))

    slivers = int((kind == 1).sum())
    crumbs = [
        (mesh.vertices[np.unique(mesh.faces[order[start[b] : start[b + 1]]])].mean(axis=0), float(vol[b]))
        for b in np.flatnonzero(kind == 3)
    ]
    if not (kind == 2).any():
        kept = to_manifold(sub_faces(mesh.faces[kind[lab] == 0])) if slivers or crumbs else block
        return kept, None, slivers, crumbs
    walls = []
    for b in np.flatnonzero(kind == 2):
        w = sub_faces(mesh.faces[order[start[b] : start[b + 1]]])
        _, grad = trilinear(phi_h, grid, w.vertices)
        g = grad.mean(axis=0)
        g = g / max(np.linalg.norm(g), 1e-12)
        shift = (config.PIECE_OVERLAP + 0.3) * h  # into the shell, past the band the piece reaches beyond H
        w = to_manifold(w)
        walls.append(w + w.translate((shift * g).tolist()))
    mf = _manifold3d()
    return (
        to_manifold(sub_faces(mesh.faces[kind[lab] == 0])),
        mf.Manifold.batch_boolean(walls, mf.OpType.Add),
        slivers,
        crumbs,
    )
