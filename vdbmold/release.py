"""The release check: is each silicone piece, with its cuts as gaps, a topological ball?

A piece is the set of its voxels, linked along every grid edge that is not cut, with a square
wherever four linked voxels close a 2 x 2 and a cube wherever eight close a 2 x 2 x 2 (the
cubical complex of the voxel centres, 6-connectivity). Its Betti numbers:
- b0 (components) by labelling the graph of linked voxels;
- the Euler characteristic chi = V - E + F - C by counting cells;
- b2 (cavities) from the complement: the complex drawn on a grid of twice the resolution
  (voxels at even coordinates, links, squares and cubes between them) and its complement
  labelled with 26-connectivity; every complement component but the outer one is a cavity;
- b1 (tunnels) = b0 + b2 - chi.
A piece comes off the object when it is a ball: (1, 0, 0).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .errors import InputError


def _sl(a, lo):
    s = [slice(None)] * 3
    s[a] = slice(0, -1) if lo else slice(1, None)
    return tuple(s)


def links(piece, cuts):
    """Per axis, the edges between two piece voxels that are not cut: (nx-1, ny, nz) etc."""
    return tuple(piece[_sl(a, True)] & piece[_sl(a, False)] & ~np.asarray(cuts[a], bool) for a in range(3))


def betti_numbers(piece, cuts):
    """(b0, b1, b2) of a piece (bool voxel array) with cut edges as gaps."""
    piece = np.asarray(piece, dtype=bool)
    if piece.ndim != 3:
        raise InputError("piece must be a 3-d boolean array")
    for a in range(3):
        want = list(piece.shape)
        want[a] -= 1
        if tuple(np.shape(cuts[a])) != tuple(want):
            raise InputError(f"cut array {a} must have shape {tuple(want)}")
    V = int(piece.sum())
    if V == 0:
        return (0, 0, 0)
    L = links(piece, cuts)
    E = int(sum(l.sum() for l in L))
    # squares in the plane of axes (a, b): the four links around it present
    sq = {}
    for a, b in ((0, 1), (0, 2), (1, 2)):
        la, lb = L[a], L[b]
        # links along a at (i, j, k) and one step along b; links along b at (i, j, k) and one step along a
        A0 = la[_sl(b, True)]
        A1 = la[_sl(b, False)]
        B0 = lb[_sl(a, True)]
        B1 = lb[_sl(a, False)]
        sq[(a, b)] = A0 & A1 & B0 & B1
    F = int(sum(s.sum() for s in sq.values()))
    # cubes: the six squares around them present
    s01, s02, s12 = sq[(0, 1)], sq[(0, 2)], sq[(1, 2)]
    cube = (s01[_sl(2, True)] & s01[_sl(2, False)] & s02[_sl(1, True)] & s02[_sl(1, False)]
            & s12[_sl(0, True)] & s12[_sl(0, False)])
    C = int(cube.sum())
    chi = V - E + F - C
    # b0: components of the graph of linked voxels
    ids = np.full(piece.shape, -1, dtype=np.int64)
    ids[piece] = np.arange(V)
    rows, cols = [], []
    for a in range(3):
        ia = ids[_sl(a, True)][L[a]]
        ib = ids[_sl(a, False)][L[a]]
        rows.append(ia)
        cols.append(ib)
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    g = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(V, V))
    b0 = int(connected_components(g, directed=False)[0])
    b2 = _cavities(piece, L, sq, cube)
    return (b0, b0 + b2 - chi, b2)


def _cavities(piece, L, sq, cube):
    """Bounded components of the complement of the complex, on the doubled grid (cropped to the
    piece's bounding box plus a margin)."""
    idx = np.argwhere(piece)
    lo = idx.min(axis=0)
    hi = idx.max(axis=0) + 1
    box = tuple(slice(l, h) for l, h in zip(lo, hi))
    n = hi - lo
    D = np.zeros(tuple(2 * n + 1), dtype=bool)  # one empty cell of margin each side
    D[1::2, 1::2, 1::2] = piece[box]
    for a in range(3):
        sl = [slice(1, None, 2)] * 3
        sl[a] = slice(2, -1, 2)
        D[tuple(sl)] = L[a][tuple(slice(l, h - (1 if ax == a else 0)) for ax, (l, h) in enumerate(zip(lo, hi)))]
    for (a, b), s in sq.items():
        sl = [slice(1, None, 2)] * 3
        sl[a] = slice(2, -1, 2)
        sl[b] = slice(2, -1, 2)
        D[tuple(sl)] = s[tuple(slice(l, h - (1 if ax in (a, b) else 0)) for ax, (l, h) in enumerate(zip(lo, hi)))]
    D[2:-1:2, 2:-1:2, 2:-1:2] = cube[tuple(slice(l, h - 1) for l, h in zip(lo, hi))]
    lab, k = ndimage.label(~D, structure=np.ones((3, 3, 3), bool))
    return int(k - 1)


def check_pieces(side, cuts):
    """Betti numbers and voxel counts of piece 1 and piece 2."""
    out = []
    for s in (1, 2):
        piece = side == s
        out.append({"side": s, "voxels": int(piece.sum()), "betti": list(betti_numbers(piece, cuts))})
    return out


def pack_cuts(cuts, tags=None):
    """Cut flags as one uint8 per voxel: bit a set when the edge from the voxel to its +a
    neighbour is cut; bit 3 + a when that cut is a membrane (tag 2)."""
    shape = (cuts[0].shape[0] + 1, cuts[0].shape[1], cuts[0].shape[2])
    out = np.zeros(shape, dtype=np.uint8)
    for a in range(3):
        out[_sl(a, True)] |= (np.asarray(cuts[a], bool).astype(np.uint8) << a)
        if tags is not None:
            out[_sl(a, True)] |= ((np.asarray(tags[a]) == 2).astype(np.uint8) << (3 + a))
    return out


def unpack_cuts(packed):
    """(cuts, membrane flags) from `pack_cuts`."""
    packed = np.asarray(packed).astype(np.uint8)
    cuts = tuple(((packed[_sl(a, True)] >> a) & 1).astype(bool) for a in range(3))
    mem = tuple(((packed[_sl(a, True)] >> (3 + a)) & 1).astype(bool) for a in range(3))
    return cuts, mem
