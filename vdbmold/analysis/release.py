"""The release check: is each silicone piece, with its cuts as gaps, a topological ball?

A piece is the set of its voxels, linked along every grid edge that is not cut, with a square
wherever four linked voxels close a 2 x 2 and a cube wherever eight close a 2 x 2 x 2 (the
cubical complex of the voxel centres, 6-connectivity), drawn on a grid of twice the resolution
over the piece's box (voxels at odd coordinates, links, squares and cubes between them;
kernels/topology.doubled_complex, which counts the cells as it draws them). Its Betti numbers:
- b0 (components): the drawing's 6-connected components (a link joins its two voxels);
- the Euler characteristic chi = V - E + F - C from the counts;
- b2 (cavities): the complement's 26-connected components but the outer one;
- b1 (tunnels) = b0 + b2 - chi.
A piece comes off the object when it is a ball: (1, 0, 0).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from vdbmold.analysis.escape import parting_cut
from vdbmold.errors import InputError, StageError
from vdbmold.grid import mask_box
from vdbmold.kernels.components import count_components
from vdbmold.kernels.topology import count_components26, doubled_complex, grow_ball


def _sl(a, lo):
    s = [slice(None)] * 3
    s[a] = slice(0, -1) if lo else slice(1, None)
    return tuple(s)


def links(piece: np.ndarray, cuts: tuple) -> tuple:
    """Per axis, the edges between two piece voxels that are not cut: (nx-1, ny, nz) etc."""
    return tuple(piece[_sl(a, True)] & piece[_sl(a, False)] & ~np.asarray(cuts[a], bool) for a in range(3))


def betti_numbers(piece: np.ndarray, cuts: tuple) -> tuple[int, int, int]:
    """(b0, b1, b2) of a piece (bool voxel array) with cut edges as gaps."""
    piece = np.asarray(piece, dtype=bool)
    if piece.ndim != 3:
        raise InputError("piece must be a 3-d boolean array")
    for a in range(3):
        want = list(piece.shape)
        want[a] -= 1
        if tuple(np.shape(cuts[a])) != tuple(want):
            raise InputError(f"cut array {a} must have shape {tuple(want)}")
    if not piece.any():
        return (0, 0, 0)
    lo, hi = mask_box(piece)
    D = np.empty(tuple(2 * (hi - lo) + 1), dtype=bool)
    V, E, F, C = doubled_complex(
        np.ascontiguousarray(piece), *(np.ascontiguousarray(c, dtype=bool) for c in cuts), lo, hi, D
    )
    # b0: the complex's cells joined face to face (a link joins its two voxels; a square or a cube
    # only lies beside links already joined) and b2: the bounded 26-connected components of the
    # complement, both from runs, at once (the kernels let go of the GIL)
    with ThreadPoolExecutor(2) as pool:
        b0 = pool.submit(count_components, D)
        b2 = pool.submit(count_components26, D, False)
        b0, b2 = int(b0.result()), int(b2.result()) - 1
    return (b0, b0 + b2 - (V - E + F - C), b2)


def _complex(piece, cuts):
    """The cells of a piece's complex: links, squares (per plane), cubes, and chi = V - E + F - C."""
    V = int(piece.sum())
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
    cube = (
        s01[_sl(2, True)]
        & s01[_sl(2, False)]
        & s02[_sl(1, True)]
        & s02[_sl(1, False)]
        & s12[_sl(0, True)]
        & s12[_sl(0, False)]
    )
    C = int(cube.sum())
    return L, sq, cube, V - E + F - C


def _chi_in_box(piece, cuts, lo, hi):
    """chi of the part of the complex inside the voxel box [lo, hi)."""
    box = tuple(slice(int(l), int(h)) for l, h in zip(lo, hi))
    sub = tuple(
        c[tuple(slice(int(l), int(h) - (1 if ax == a else 0)) for ax, (l, h) in enumerate(zip(lo, hi)))]
        for a, c in enumerate(cuts)
    )
    return _complex(piece[box], sub)[3]


def check_pieces(side: np.ndarray, cuts: tuple) -> list[dict]:
    """Betti numbers and voxel counts of piece 1 and piece 2."""
    out = []
    for s in (1, 2):
        piece = side == s
        out.append({"side": s, "voxels": int(piece.sum()), "betti": list(betti_numbers(piece, cuts))})
    return out


def pack_cuts(cuts: tuple, tags: tuple | None = None) -> np.ndarray:
    """Cut flags as one uint8 per voxel: bit a set when the edge from the voxel to its +a
    neighbour is cut; bit 3 + a when that cut is a membrane (tag 2)."""
    shape = (cuts[0].shape[0] + 1, cuts[0].shape[1], cuts[0].shape[2])
    out = np.zeros(shape, dtype=np.uint8)
    for a in range(3):
        out[_sl(a, True)] |= np.asarray(cuts[a], bool).astype(np.uint8) << a
        if tags is not None:
            out[_sl(a, True)] |= (np.asarray(tags[a]) == 2).astype(np.uint8) << (3 + a)
    return out


def unpack_cuts(packed: np.ndarray) -> tuple[tuple, tuple]:
    """(cuts, membrane flags) from `pack_cuts`."""
    packed = np.asarray(packed).astype(np.uint8)
    cuts = tuple(((packed[_sl(a, True)] >> a) & 1).astype(bool) for a in range(3))
    mem = tuple(((packed[_sl(a, True)] >> (3 + a)) & 1).astype(bool) for a in range(3))
    return cuts, mem


# --- closing what the loop criterion misses ------------------------------------------------


def parting_of(side: np.ndarray) -> tuple:
    """The parting cut of a side labelling (escape.parting_cut: edges between different sides)."""
    return parting_cut(side)


def flip_label_islands(side: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Voxels of a side that are not in that side's largest 6-connected region go to the other
    side. Returns (new side, islands flipped, voxels flipped)."""
    side = side.copy()
    islands = voxels = 0
    for s in (1, 2):
        lab, n = ndimage.label(side == s)
        if n <= 1:
            continue
        sizes = np.bincount(lab.ravel())[1:]
        keep = int(np.argmax(sizes)) + 1
        small = (lab > 0) & (lab != keep)
        islands += n - 1
        voxels += int(small.sum())
        side[small] = 3 - s
    return side, islands, voxels


def restore_crumbs(side: np.ndarray, parting: tuple, membrane: tuple) -> tuple[tuple, int]:
    """Where membranes cut a piece into several components, un-cut the fewest membrane edges
    that join every component to the largest one. Returns (new membrane cuts, edges restored)."""
    membrane = tuple(np.array(m, dtype=bool) for m in membrane)
    restored = 0
    for s in (1, 2):
        piece = side == s
        for _ in range(10000):
            cuts = tuple(p | m for p, m in zip(parting, membrane))
            L = links(piece, cuts)
            lab, n = _components(piece, L)
            if n <= 1:
                break
            sizes = np.bincount(lab[piece], minlength=n + 1)
            main = int(np.argmax(sizes[1:])) + 1
            joined = False
            for a in range(3):
                la, lb = lab[_sl(a, True)], lab[_sl(a, False)]
                # a membrane edge between the main component and another one
                cand = (
                    membrane[a]
                    & piece[_sl(a, True)]
                    & piece[_sl(a, False)]
                    & (la != lb)
                    & ((la == main) | (lb == main))
                )
                if cand.any():
                    # one edge per component that touches the main one
                    other = np.where(la == main, lb, la)[cand]
                    idx = np.argwhere(cand)
                    _, first = np.unique(other, return_index=True)
                    membrane[a][tuple(idx[first].T)] = False
                    restored += len(first)
                    joined = True
                    break
            if not joined:
                break
    return membrane, restored


def _components(piece, L):
    """Labels (1..n, 0 outside the piece) of the graph of linked voxels, and n."""
    V = int(piece.sum())
    # int32 ids and labels (grids stay below 2^31 voxels, grid.MAX_INDEXABLE_VOXELS): half the
    # memory of int64 over the whole grid
    ids = np.full(piece.shape, -1, dtype=np.int32)
    ids[piece] = np.arange(V, dtype=np.int32)
    rows = np.concatenate([ids[_sl(a, True)][L[a]] for a in range(3)])
    cols = np.concatenate([ids[_sl(a, False)][L[a]] for a in range(3)])
    del ids
    g = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)), shape=(V, V))
    del rows, cols
    n, lab = connected_components(g, directed=False)
    out = np.zeros(piece.shape, dtype=np.int32)
    out[piece] = lab + 1
    return out, int(n)


def edge_patches(edges: tuple, shape: tuple) -> tuple[np.ndarray, int, list]:
    """Patches of a set of cut edges: two edges are in one patch when they share a grid cell
    (their dual faces meet). Returns (cell labels, number of patches, per axis (edge indices,
    patch label of each edge))."""
    cell_shape = tuple(n - 1 for n in shape)
    cells = np.zeros(cell_shape, dtype=bool)
    for a in range(3):
        for du in (0, 1):
            for dv in (0, 1):
                cells |= _edge_cells(edges[a], a, du, dv, shape)
    lab, n = ndimage.label(cells, structure=np.ones((3, 3, 3), bool))
    per_axis = []
    for a in range(3):
        idx = np.argwhere(edges[a])
        # the label of an edge: of any of its cells (all four are in the same patch)
        c = idx.copy()
        u, v = (a + 1) % 3, (a + 2) % 3
        c[:, u] -= 1
        c[:, v] -= 1
        c = np.clip(c, 0, np.array(cell_shape) - 1)
        per_axis.append((idx, lab[tuple(c.T)]))
    return lab, n, per_axis


def remove_membrane_islands(
    side: np.ndarray, parting: tuple, membrane: tuple, near_object: np.ndarray, max_edges: int
) -> tuple[tuple, int]:
    """Drop membrane patches of at most `max_edges` cut edges that touch neither the object
    (no edge with an end in `near_object`) nor the parting cut.
    Returns (new membrane cuts, patches removed)."""
    shape = side.shape
    lab, n, per_axis = edge_patches(membrane, shape)
    if n == 0:
        return membrane, 0
    part_cells = np.zeros(lab.shape, dtype=bool)
    for a in range(3):
        for du in (0, 1):
            for dv in (0, 1):
                part_cells |= _edge_cells(parting[a], a, du, dv, shape)
    touches = np.zeros(n + 1, dtype=bool)
    touches[np.unique(lab[(lab > 0) & part_cells])] = True
    count = np.zeros(n + 1, dtype=np.int64)
    for a, (idx, la) in enumerate(per_axis):
        np.add.at(count, la, 1)
        end0 = near_object[tuple(idx.T)]
        e1 = idx.copy()
        e1[:, a] += 1
        end1 = near_object[tuple(e1.T)]
        touches[np.unique(la[end0 | end1])] = True
    drop = (~touches) & (count <= max_edges)
    drop[0] = False
    out = tuple(np.array(m, dtype=bool) for m in membrane)
    for a, (idx, la) in enumerate(per_axis):
        d = drop[la]
        out[a][tuple(idx[d].T)] = False
    return out, int(drop.sum())


def _edge_cells(cut, a, du, dv, shape):
    """Cells (cell grid) that have a cut edge of axis a at cell offset (-du, -dv): the cut array
    shifted by (du, dv) along the other two axes (edge (i, j, k) marks cell (i, j - du, k - dv)
    for a = 0, where that cell exists)."""
    u, v = (a + 1) % 3, (a + 2) % 3
    sl = [slice(None)] * 3
    sl[u] = slice(du, du + shape[u] - 1)
    sl[v] = slice(dv, dv + shape[v] - 1)
    return np.asarray(cut, dtype=bool)[tuple(sl)]


# The membrane edges the last release step adds at 1.5 mm, goblet / dragon, for each power
# (tools/bench_release.py --voxel-sizes 1.5, with THIN_POWER set): power 0: 18698 / 3925,
# 1: 3 / 1571, 2: 619 / 2223, 3: 1615 / 2618. Higher powers find the neck of a synthetic ring
# more surely but cut real pieces more.
THIN_POWER = 1.0


def cut_to_ball(piece: np.ndarray, cuts: tuple) -> tuple:
    """New cut edges that make each component of a piece (bool voxels, with `cuts` as gaps) a
    topological ball, placed across the thinnest sections of its rings (kernels/topology.grow_ball).
    Returns the three new-cut arrays (empty where the piece already is a ball)."""
    piece = np.asarray(piece, dtype=bool)
    out = tuple(np.zeros(np.shape(c), dtype=bool) for c in cuts)
    if not piece.any():
        return out
    lo, hi = mask_box(piece)
    box = tuple(slice(l, h) for l, h in zip(lo, hi))
    # the piece's box with one empty voxel of margin on every side
    P = np.zeros(tuple(hi - lo + 2), dtype=np.uint8)
    inner = (slice(1, -1),) * 3
    P[inner] = piece[box]
    packed = np.zeros(P.shape, dtype=np.uint8)
    packed[inner] = pack_cuts(cuts)[box]
    # a step through a voxel costs 1 / thickness^THIN_POWER: fronts run fast through thick
    # silicone and crawl through thin necks, so two fronts that go round a ring meet in its neck
    thick = ndimage.distance_transform_edt(P)
    cost = np.where(P > 0, 1.0 / np.maximum(thick, 1.0) ** THIN_POWER, 0.0).ravel()
    L = links(P.astype(bool), unpack_cuts(packed)[0])
    lab, n = _components(P.astype(bool), L)
    # a seed per component, the thickest voxel of each, the largest component first
    flat_lab = lab.ravel()
    flat_thick = thick.ravel()
    order = np.lexsort((-flat_thick, flat_lab))
    order = order[flat_lab[order] > 0]
    starts = np.searchsorted(flat_lab[order], np.arange(1, n + 1))
    seeds = order[starts]
    sizes = np.bincount(flat_lab, minlength=n + 1)[1:]
    seeds = seeds[np.argsort(-sizes, kind="stable")].astype(np.int64)
    new, reached = grow_ball(P.ravel(), packed.ravel().copy(), cost, np.array(P.shape, np.int64), seeds)
    if reached != int(P.sum()):  # a bug, not bad input: the growing reaches every linked voxel
        raise StageError(f"internal error: the release cut reached {reached} of {int(P.sum())} voxels")
    new = new.reshape(P.shape)[inner]
    for a in range(3):
        # edges from a voxel of the box to its +a neighbour, both in the box
        tgt = tuple(slice(l, h - (1 if ax == a else 0)) for ax, (l, h) in enumerate(zip(lo, hi)))
        out[a][tgt] |= ((new[_sl(a, True)] >> a) & 1).astype(bool)
    return out


#: the largest cuts `trim_cuts` tries to take back, and the smallest it bothers with (edges)
TRIM_TRIES = 12
TRIM_MIN_EDGES = 8


def trim_cuts(
    piece: np.ndarray, cuts: tuple, new: tuple, b0: int, tries: int = TRIM_TRIES, min_edges: int = TRIM_MIN_EDGES
) -> tuple[tuple, int]:
    """Take back the cuts (patches of `new`) the piece is a ball without, largest first.

    The region growing can cut a ring that a thin sheet of the piece fills (a filled loop is no
    tunnel, but the fronts meet round it all the same); such a cut is not needed once the others
    are there. Taking a patch back from a piece that stays connected (the growing never splits
    one) can only open tunnels (chi - 1 each) or close cavities (chi + 1 each), so a patch whose
    links leave chi unchanged, counted in its box alone, is taken back; one Betti count at the end confirms the piece is still (b0, 0, 0), else nothing
    is taken back. Returns (the remaining new cuts, patches taken back). Measured on the dragon
    at 1.5 mm: three of its seven cuts (1520 of 1571 edges) were not needed."""
    new = tuple(np.array(n, dtype=bool) for n in new)
    lab, n, per_axis = edge_patches(new, np.shape(piece))
    if n <= 1:
        return new, 0
    count = np.zeros(n + 1, np.int64)
    for _, la in per_axis:
        np.add.at(count, la, 1)
    trial = tuple(t.copy() for t in new)
    dropped = 0
    shape = np.array(np.shape(piece))
    for k in (np.argsort(-count[1:], kind="stable") + 1)[:tries]:
        if count[k] < min_edges:
            break
        idx = np.concatenate([ix[la == k] for ix, la in per_axis])
        lo = np.maximum(idx.min(axis=0) - 2, 0)
        hi = np.minimum(idx.max(axis=0) + 3, shape)
        before = _chi_in_box(piece, tuple(c | t for c, t in zip(cuts, trial)), lo, hi)
        back = tuple(t.copy() for t in trial)
        for a, (ix, la) in enumerate(per_axis):
            back[a][tuple(ix[la == k].T)] = False
        if _chi_in_box(piece, tuple(c | t for c, t in zip(cuts, back)), lo, hi) == before:
            trial = back
            dropped += 1
    if dropped and betti_numbers(piece, tuple(c | t for c, t in zip(cuts, trial))) == (b0, 0, 0):
        return trial, dropped
    return new, 0


def locate_tunnels(
    piece: np.ndarray, cuts: tuple, voxel_size: float = 1.0, origin: tuple = (0.0, 0.0, 0.0)
) -> list[dict]:
    """Where the tunnels and cavities of a piece close: the cuts the release stage's last step
    would make (`cut_to_ball`, then `trim_cuts`), as `patch_summary` rows (largest first; empty
    for a ball)."""
    piece = np.asarray(piece, dtype=bool)
    b0 = _components(piece, links(piece, cuts))[1] if piece.any() else 0
    new, _ = trim_cuts(piece, cuts, cut_to_ball(piece, cuts), b0)
    return patch_summary(new, np.shape(piece), voxel_size, origin)


def patch_summary(edges: tuple, shape: tuple, voxel_size: float = 1.0, origin: tuple = (0.0, 0.0, 0.0)) -> list[dict]:
    """Per patch of cut edges: edge count, area (voxel_size^2 per edge) and the centre of its
    edge midpoints in world coordinates, largest patch first."""
    lab, n, per_axis = edge_patches(edges, shape)
    if n == 0:
        return []
    count = np.zeros(n + 1)
    csum = np.zeros((n + 1, 3))
    for a, (idx, la) in enumerate(per_axis):
        mid = idx.astype(float)
        mid[:, a] += 0.5
        np.add.at(count, la, 1)
        np.add.at(csum, la, mid)
    out = []
    for k in np.argsort(-count[1:], kind="stable") + 1:
        c = np.asarray(origin, float) + voxel_size * csum[k] / count[k]
        out.append(
            {
                "edges": int(count[k]),
                "area_mm2": float(count[k] * voxel_size**2),
                "at_mm": [round(float(x), 2) for x in c],
            }
        )
    return out


def _tunnels(pieces):
    return sum(p["betti"][1] for p in pieces)


def _is_ball(pieces):
    return all(p["betti"] == [1, 0, 0] for p in pieces)


def make_release(
    side: np.ndarray,
    membrane: tuple,
    near_object: np.ndarray,
    cut_tunnels: bool = True,
    max_island_edges: int = 4,
    voxel_size: float = 1.0,
    origin: tuple = (0.0, 0.0, 0.0),
    first_step: str = "loop test",
) -> tuple:
    """Check the pieces and repair what the loop criterion missed, step by step.

    side : (nx, ny, nz) int8 side labels (1, 2; 0 outside Omega); membrane : three cut arrays;
    near_object : voxels next to the object; cut_tunnels : whether the last step may add cuts.
    Steps, each only while a piece is not a ball: flip label islands to the surrounding side;
    restore the fewest membrane edges that reconnect crumbs; drop membrane islands that touch
    nothing (kept where dropping them opens a tunnel); then cut every remaining tunnel across
    its thinnest section (`cut_to_ball`), take back the cuts not needed (`trim_cuts`) and report
    where the others lie. There is no second loop test with a looser prefilter before the last
    step: one closed 125 of the 240 tunnels it met on the shared models at 2, 1.5 and 1 mm (124
    of them on the birdbath scan), but the last step alone makes less membrane there (10.3
    instead of 13.3 cm^2 at 1 mm) and the stage takes 77 instead of 129 s over all those runs
    (tools/bench_release.py). `first_step` names where `membrane` came from in the report's
    steps. Returns (side, parting, membrane, pieces, report).
    """
    steps = []
    parting = parting_of(side)
    membrane = tuple(np.asarray(m, bool) & ~p for m, p in zip(membrane, parting))

    def record(name, known=None, **extra):
        # `known`: the pieces' Betti numbers when already computed (or unchanged by the step)
        pieces = known if known is not None else check_pieces(side, tuple(p | m for p, m in zip(parting, membrane)))
        before = steps[-1]["tunnels"] if steps else None
        steps.append(
            dict(
                step=name,
                betti=[p["betti"] for p in pieces],
                tunnels=_tunnels(pieces),
                tunnels_closed=None if before is None else before - _tunnels(pieces),
                **extra,
            )
        )
        return pieces

    pieces = record(first_step)
    if not _is_ball(pieces):
        side, islands, voxels = flip_label_islands(side)
        parting = parting_of(side)
        membrane = tuple(m & ~p for m, p in zip(membrane, parting))
        pieces = record("label islands flipped", known=pieces if islands == 0 else None, islands=islands, voxels=voxels)
    if not _is_ball(pieces):
        membrane, restored = restore_crumbs(side, parting, membrane)
        pieces = record("crumbs reconnected", known=pieces if restored == 0 else None, membrane_edges_restored=restored)
    # membrane islands that touch neither the object nor another patch, unless they are needed
    trimmed, removed = remove_membrane_islands(side, parting, membrane, near_object, max_island_edges)
    if removed:
        trial = check_pieces(side, tuple(p | m for p, m in zip(parting, trimmed)))
        if _tunnels(trial) <= _tunnels(pieces) and sum(p["betti"][0] for p in trial) <= sum(
            p["betti"][0] for p in pieces
        ):
            membrane = trimmed
            pieces = record("membrane islands removed", known=trial, patches=removed)
    if cut_tunnels and not _is_ball(pieces):
        added, dropped = _cut_tunnels(side, parting, membrane, pieces)
        membrane = tuple(m | n for m, n in zip(membrane, added))
        pieces = record(
            "tunnels cut at their thinnest section",
            membrane_edges_added=int(sum(n.sum() for n in added)),
            cuts=patch_summary(added, side.shape, voxel_size, origin),
            unneeded_cuts_dropped=dropped,
        )
    report = {"steps": steps, "balls": _is_ball(pieces)}
    if not _is_ball(pieces):
        report["unresolved"] = [{"side": p["side"], "betti": p["betti"]} for p in pieces if p["betti"] != [1, 0, 0]]
    return side, parting, membrane, pieces, report


def _cut_tunnels(side: np.ndarray, parting: tuple, membrane: tuple, pieces: list) -> tuple:
    """The last step: each piece that is not a ball cut across the thinnest sections of its
    rings (`cut_to_ball`), the cuts it does not need taken back (`trim_cuts`). Returns (the new
    cuts, three arrays; patches taken back)."""
    added = [np.zeros_like(m) for m in membrane]
    dropped = 0
    for p in pieces:
        if p["betti"][1] or p["betti"][2]:
            piece = side == p["side"]
            base = tuple(q | m for q, m in zip(parting, membrane))
            new, n_dropped = trim_cuts(piece, base, cut_to_ball(piece, base), p["betti"][0])
            dropped += n_dropped
            for a in range(3):
                added[a] |= new[a]
    return added, dropped
