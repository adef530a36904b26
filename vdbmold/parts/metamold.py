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

import numpy as np

from vdbmold.parts.meshes import field_manifold


def metamold(P_fl, outer_k, piece_big, holes, pins):
    """The block metamold: P_fl less shell k's place beyond H (`outer_k`) and piece k, the piece
    reaching a little beyond H into that place (`piece_big`): no surface of the one coincides
    with one of the other, so the difference is clean; plus the pins, less the holes."""
    return ((P_fl - outer_k - piece_big) + pins) - holes


def plate(block, G, k: int, sdf_p, clip: float, grid, thickness: float, nudge=(0.0, 0.0, 0.0)):
    """The material-saving form of block metamold k: its part within `thickness` of side k,
    {G_k < thickness} (G_1 = G, G_2 = -G) cut at sdf_p = clip like the other fields (`nudge`: a
    translation of that surface off the grid's lattice, mm). The field is made in one array."""
    field = np.negative(G) if k == 2 else G.copy()
    field -= np.float32(thickness)
    cut = sdf_p - np.float32(clip)
    np.maximum(field, cut, out=field)
    del cut
    return block ^ field_manifold(field, grid, overwrite=True).translate(list(nudge))
