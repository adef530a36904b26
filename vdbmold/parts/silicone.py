"""The silicone pieces: the silicone volume on each side of the parting surface, with every
membrane of the piece as a slit as thick as the metamold wall that forms it.

A piece is the negative part of one field, max(g_k, -phi_M, phi_H) (g_1 = g, g_2 = -g,
fields.py), on the analysis lattice refined twice (fields.doubled):
- one field, not several regions meshed apart and intersected: its negative voxels are exactly
  the release stage's voxel piece, so its surface has that piece's topology (regions meshed
  apart meet in slivers the voxels never saw - a measured handle on the knot at 2 mm);
- the membranes are cut into the field itself (fields.cut_membranes): every doubled point of a
  cell that holds a cut edge is made positive, so marching cubes opens a slit exactly where the
  release check cut; around them the field takes the voxel complex's signs (fields.
  enforce_complex), over a wider zone until the doubled voxels are a ball too (complex_counts),
  since a loop can pass a membrane's end through the smooth field's cells at the parting surface;
  and so does it at the places away from the membranes where the smooth field bridges a thin fin
  of the other side (fields.topology_places: where its Euler characteristic differs locally);
- its ambiguous cells are kept apart (fields.separate), so that the mesher joins the piece's
  voxels only along grid edges: marching cubes then gives the complex's topology, cut for cut
  (OpenVDB's dual mesher did not, on the armadillo at 2 mm, see config.PIECE_MESHER).
The field reaches PIECE_OVERLAP voxels beyond H and the piece is its region within H's own
mesh (the exact offset hull), which the shells are cut with too, so piece and shell meet face to
face; the metamold is cut with the region as it is, so that none of its faces coincides with a
shell's. Exact path: the field reaches a quarter voxel into the object and the input's own mesh
is subtracted (the cavity keeps every detail of the input). Both moves keep every voxel's sign
(PieceFields.field): the surface moves between voxel centres only. Where the result still fails
its checks, the piece takes the voxel path. Then the resin channels are bored.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vdbmold import config
from vdbmold.errors import StageError
from vdbmold.grid import Grid, mask_box
from vdbmold.kernels import edt
from vdbmold.kernels.part_fields import outside_zone, piece_region_field
from vdbmold.parts import fields
from vdbmold.parts.meshes import TriMesh, drop_small_bodies, field_surface, surface_manifold

if TYPE_CHECKING:  # manifold3d is imported late (meshes._manifold3d): for the annotations only
    from manifold3d import Manifold


def membrane_edges(membrane_cuts: tuple, side: np.ndarray, k: int) -> list[np.ndarray]:
    """The membrane cut edges of piece k: per axis, the voxel at each edge's lower end (e, 3)."""
    out = []
    for a in range(3):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[a], hi[a] = slice(0, -1), slice(1, None)
        m = np.asarray(membrane_cuts[a], bool) & (side[tuple(lo)] == k) & (side[tuple(hi)] == k)
        out.append(np.argwhere(m))
    return out


def box_around(mask: np.ndarray, shape: tuple, pad: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Index box (lo, hi) of a mask's True voxels, `pad` voxels wider, within the grid."""
    box = mask_box(mask)
    if box is None:
        raise StageError("internal error: a box around an empty mask was asked for")
    lo = np.maximum(box[0] - pad, 0)
    hi = np.minimum(box[1] + pad, np.asarray(shape))
    return lo, hi


def doubled_grid(grid: Grid, lo: np.ndarray, hi: np.ndarray) -> Grid:
    """The lattice twice as fine over the voxel box [lo, hi) of `grid`."""
    return Grid(
        grid.voxel_size / 2,
        tuple(float(x) for x in grid.index_to_world(np.asarray(lo)[None])[0]),
        tuple(int(2 * (b - a) - 1) for a, b in zip(lo, hi)),
    )


@dataclass
class PieceFields:
    """What the fields of piece k are made from, on its own box of the analysis grid."""

    k: int
    box: tuple  # slices into the analysis grid
    grid: Grid  # the doubled lattice over the box
    edges: list  # membrane cut edges, box coordinates
    g: np.ndarray  # the side field (g for piece 1, -g for piece 2), on the box
    phi_m: np.ndarray
    phi_h: np.ndarray
    unreached: np.ndarray  # silicone voxels no escape path reached: not silicone
    h: float
    wall: float
    reach: int = config.COMPLEX_REACH[0]
    places: int = 0  # places away from the membranes where the field takes the complex's signs
    places_mask: np.ndarray | None = None  # their voxels (box), None when there are none

    def field(self, exact: bool) -> np.ndarray:
        """max(g_k, -phi_M - layer, phi_H - PIECE_OVERLAP h) on the box: the piece reaching a
        little beyond H (it is cut with H's own surface next, and the metamold with it as it is)
        and, on the exact path, a quarter voxel into the object (whose mesh is subtracted next).
        Every voxel keeps the sign of max(g_k, -phi_M, phi_H), the piece's own voxels: the surface
        moves between the voxel centres, never a voxel into the piece (voxels of the object's
        layer would join the piece round the ends of its membrane cuts, which the release check
        never saw: 18 such handles on the knot)."""

        layer = np.float32(config.REGION_OBJECT_LAYER * self.h if exact else 0.0)
        return piece_region_field(
            self.g,
            self.phi_m,
            self.phi_h,
            self.unreached,
            np.float32(0.5 * self.h),
            layer,
            np.float32(config.PIECE_OVERLAP * self.h),
            np.float32(config.SIDE_FIELD_SIGN_MARGIN * self.h),
        )

    def doubled(self, F: np.ndarray, reach: int, places: np.ndarray | None = None) -> np.ndarray:
        D = fields.doubled(F)
        fields.enforce_complex(D, F, self.edges, self.h, reach, places)
        fields.cut_membranes(D, F, self.edges, self.h, self.wall)
        return D


def piece_fields(
    k: int,
    g: np.ndarray,
    phi_m: np.ndarray,
    phi_h: np.ndarray,
    side: np.ndarray,
    membrane_cuts: tuple,
    grid: Grid,
    wall: float,
) -> PieceFields:
    """Piece k's fields on the box of its voxels (three voxels more)."""
    lo, hi = box_around(side == k, grid.shape, pad=3)
    box = tuple(slice(a, b) for a, b in zip(lo, hi))
    # made over the box only (a negated or masked whole grid behind a view stayed alive with it)
    unreached = (side[box] == 0) & (phi_h[box] < 0) & (phi_m[box] > 0)
    return PieceFields(
        k=k,
        box=box,
        grid=doubled_grid(grid, lo, hi),
        edges=[e - lo for e in membrane_edges(membrane_cuts, side, k)],
        g=np.ascontiguousarray(g[box]) if k == 1 else np.negative(g[box]),  # C for both: one compiled kernel
        phi_m=phi_m[box],
        phi_h=phi_h[box],
        unreached=unreached,
        h=grid.voxel_size,
        wall=wall,
    )


def find_reach(pf: PieceFields, exact: bool = False) -> tuple[np.ndarray, int]:
    """The zone where the doubled field (of the exact or the voxel path) takes the complex's
    signs: round the membranes (config.COMPLEX_REACH voxels), and at the places away from them
    where the smooth field changes the topology (fields.topology_places: a handle across a thin
    fin of the other side, say); the first for which its doubled voxels are a ball (the
    complex's b0 - chi, cavities being none). Where the counts fail, the places are looked for
    and the counts taken again with them (config.TOPOLOGY_PLACE_ROUNDS in all) before the reach
    grows. Sets pf.reach and pf.places; returns (doubled field, tunnels left)."""
    F = pf.field(exact)
    places, found, rounds = None, 0, config.TOPOLOGY_PLACE_ROUNDS
    for reach in config.COMPLEX_REACH:
        while True:
            D = pf.doubled(F, reach, places)
            b0, chi = fields.complex_counts(D < 0)
            if b0 - chi == 0 or rounds == 0:
                break
            # a place found once can move along a long fin: each round takes a wider zone
            more, n, _ = fields.topology_places(D, F, grow=config.TOPOLOGY_PLACE_ROUNDS - rounds)
            if more is None:
                break
            del D
            places = more if places is None else places | more
            found += n
            rounds -= 1
        if b0 - chi == 0 or not any(len(e) for e in pf.edges):
            break  # (without membranes a wider reach changes nothing)
    pf.reach, pf.places, pf.places_mask = reach, found, places
    return D, b0 - chi


@dataclass
class Split:
    """Where a piece's region is meshed fine and where coarse (exact path; config.PIECE_SPLIT)."""

    fine: np.ndarray  # bool, the box's voxels whose doubled points are meshed
    coarse: TriMesh  # the coarse region's surface (marching cubes on the analysis lattice)

    def report(self) -> dict:
        return {
            "fine_voxel_share": round(float(np.count_nonzero(self.fine)) / self.fine.size, 4),
            "coarse_faces": int(len(self.coarse.faces)),
        }


def split(pf: PieceFields) -> Split | None:
    """The exact path's split of piece k's region (config.PIECE_SPLIT). Deep in the piece -
    its side field below -SPLIT_BAND voxels, SPLIT_REACH voxels beyond the zones where the field
    takes the voxel complex's signs (round the membrane cut edges, the topology places, the
    unreached voxels) - the doubled field is the object's layer and H's overlap only, and the
    booleans keep nothing of its surface there: the piece is its region within H less the
    object. There the region is replaced by a coarse one, C < 0 on the analysis lattice,

        C = max(g_k + SPLIT_BAND h, phi_H - SPLIT_HULL h, (R - d) h),

    d the distance (voxels) to the zones, R = sqrt 3 (reach + 1 + SPLIT_REACH) (+1: the cut
    stars; sqrt 3: the zones are cubes): it reaches through the object and SPLIT_HULL voxels
    beyond H, where the booleans cut it away. The doubled region is meshed only SPLIT_MARGIN
    voxels into it (g_k above -(SPLIT_BAND + SPLIT_MARGIN) h, or d below R + SPLIT_MARGIN): its
    cut there lies inside the coarse region. Within H less the object the union is the region,
    point for point; its surface is the parting surface and the slits on the doubled lattice,
    and a coarse surface elsewhere (H's overlap and the object's layer make 83 % of the doubled
    surface on the knot at 0.5 mm). None where the zones are wider than SPLIT_MAX_REACH or leave
    no coarse region."""

    if pf.reach > config.SPLIT_MAX_REACH:
        return None
    h = pf.h
    zones = pf.unreached.copy()
    for a, ijk in enumerate(pf.edges):
        if len(ijk):
            zones[tuple(ijk.T)] = True
            zones[tuple((ijk + np.eye(3, dtype=np.int64)[a]).T)] = True
    if pf.places_mask is not None:
        zones |= pf.places_mask
    R = np.float32(np.sqrt(3.0) * (pf.reach + 1 + config.SPLIT_REACH))  # (+1: the cut stars)
    coarse = pf.g + np.float32(config.SPLIT_BAND * h)
    np.maximum(coarse, pf.phi_h - np.float32(config.SPLIT_HULL * h), out=coarse)
    if zones.any():
        d = edt.distance(~zones)  # voxels to the nearest zone voxel
        del zones
        fine = d <= R + np.float32(config.SPLIT_MARGIN)
        d -= R
        d *= np.float32(-h)
        np.maximum(coarse, d, out=coarse)
        del d
    else:
        del zones
        fine = np.zeros(pf.g.shape, dtype=bool)
    fine |= pf.g >= np.float32(-(config.SPLIT_BAND + config.SPLIT_MARGIN) * h)
    if fine.all() or not (coarse < 0).any():
        return None
    # meshed now, so that its field is not alive beside the doubled field's meshing; the doubled
    # grid's point 0 is the box's voxel 0: the same origin
    surface = field_surface(
        coarse, Grid(h, pf.grid.origin, tuple(int(n) for n in pf.g.shape)), method=config.PIECE_MESHER, overwrite=True
    )
    return Split(fine=fine, coarse=surface)


def region(pf: PieceFields, held: list, zones: Split | None = None) -> tuple[Manifold, int]:
    """The piece's region as a manifold (the doubled field's negative part, ambiguities kept
    apart, marching cubes); returns (manifold, ambiguous points changed). The doubled field is
    taken out of `held` (a one-item list) and used up: changed in place and freed once meshed,
    before the manifold is built (it is the largest array of the parts). With `zones` (split),
    the doubled region is meshed where it is fine only, and joined with the coarse region
    (moved off the doubled lattice by LATTICE_NUDGE voxels)."""

    D = held.pop()
    D, n_amb = fields.separate(D, pf.h / 2, inplace=True)
    if zones is not None:
        outside_zone(D, zones.fine, np.float32(pf.h))
    surface = field_surface(D, pf.grid, method=config.PIECE_MESHER, overwrite=True)
    del D
    if zones is not None:
        # the cut leaves specks of a doubled point or two next to it, in the coarse region or
        # outside H less the object: dropped, so that simplifying (which flattens them) keeps
        # the surface's Euler characteristic
        surface = drop_small_bodies(surface, config.CRUMB_VOXELS * pf.h**3)[0]
    out = surface_manifold(
        surface,
        pf.grid.voxel_size,
        config.PIECE_MESHER,
        consume=True,
        specks=config.CRUMB_VOXELS * pf.h**3 if zones is not None else 0.0,
    )
    if zones is not None:
        coarse, zones.coarse = zones.coarse, None
        coarse = surface_manifold(coarse, pf.h, config.PIECE_MESHER, consume=True)
        out = out + coarse.translate((config.LATTICE_NUDGE * pf.h * SPLIT_NUDGE).tolist())
    return out, n_amb


#: The direction the coarse region is moved off the doubled lattice along (meshes.NUDGE's are the
#: other surfaces').
SPLIT_NUDGE = np.array([-1.732, -2.236, 1.414])
