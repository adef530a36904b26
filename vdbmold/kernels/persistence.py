"""Kernel of the pouring stage: max -> saddle pairs of a height function on a surface mesh, with
the area of each pocket, by a union-find sweep from the top (0-dimensional persistence of the
superlevel sets; the same pairs as GUDHI's lower-star persistence of -height)."""

import numpy as np
from numba import njit, prange

from vdbmold.config import NUMBA, NUMBA_PARALLEL
from vdbmold.kernels.unionfind import find as _find


@njit(**NUMBA)
def sweep_pairs(
    height: np.ndarray, area: np.ndarray, indptr: np.ndarray, indices: np.ndarray
) -> tuple[np.ndarray, np.ndarray, int]:
    """Pairs (max vertex, saddle vertex, pocket area) of the superlevel-set components.

    height : (n,) float64; area : (n,) float64 per-vertex area; indptr, indices : CSR vertex
    adjacency. Vertices are added from the highest down; when a vertex joins two components,
    the one with the lower maximum dies there (its pocket: the area it had gathered, all above
    the saddle). Returns (pairs (p, 2) int64, pocket area (p,) float64, global max vertex).
    Ties in height are broken by vertex index, like a simulation of simplicity.
    """
    n = height.shape[0]
    order = np.argsort(-height, kind="mergesort")
    parent = np.arange(n)
    top = np.arange(n)  # the maximum vertex of each root's component
    comp_area = np.zeros(n)
    done = np.zeros(n, dtype=np.bool_)
    pairs = np.empty((n, 2), dtype=np.int64)
    parea = np.empty(n)
    p = 0
    for t in range(n):
        v = order[t]
        done[v] = True
        comp_area[v] = area[v]
        for e in range(indptr[v], indptr[v + 1]):
            w = indices[e]
            if not done[w]:
                continue
            rv = _find(parent, v)
            rw = _find(parent, w)
            if rv == rw:
                continue
            # the component whose maximum is lower dies at v
            tv = top[rv]
            tw = top[rw]
            if height[tv] > height[tw] or (height[tv] == height[tw] and tv < tw):
                old, young = rv, rw
            else:
                old, young = rw, rv
            if top[young] != v:  # a pocket dies at v (v alone is no maximum, it just joins)
                pairs[p, 0] = top[young]
                pairs[p, 1] = v
                parea[p] = comp_area[young]
                p += 1
            parent[young] = old
            comp_area[old] += comp_area[young]
    root = _find(parent, order[0])
    return pairs[:p].copy(), parea[:p].copy(), top[root]


@njit(**NUMBA_PARALLEL)
def trapped_areas(
    points: np.ndarray,
    area: np.ndarray,
    indptr: np.ndarray,
    indices: np.ndarray,
    directions: np.ndarray,
    tan_tilt: float,
    min_area: float,
) -> tuple[np.ndarray, np.ndarray]:
    """For each direction g, the area of the pockets that trap air: max -> saddle pairs of the
    height <p, g> whose pocket is at least min_area and deeper than what tilting by the angle
    with tangent tan_tilt drains (depth > horizontal max-to-saddle distance x tan_tilt).
    Returns (k,) float64 areas and (k,) int64 pocket counts."""
    k = directions.shape[0]
    out = np.zeros(k)
    count = np.zeros(k, dtype=np.int64)
    for d in prange(k):
        g = directions[d]
        h = points @ g
        pairs, parea, _ = sweep_pairs(h, area, indptr, indices)
        s = 0.0
        c = 0
        for i in range(pairs.shape[0]):
            if parea[i] < min_area:
                continue
            a = pairs[i, 0]
            b = pairs[i, 1]
            depth = h[a] - h[b]
            dx = points[a] - points[b]
            along = dx[0] * g[0] + dx[1] * g[1] + dx[2] * g[2]
            horiz = np.sqrt(max((dx * dx).sum() - along * along, 0.0))
            if depth > horiz * tan_tilt:
                s += parea[i]
                c += 1
        out[d] = s
        count[d] = c
    return out, count
