"""The topology of a triangle mesh from its face array alone, in plain numpy (fast on
million-triangle scans): its edges and how many faces use each, whether its winding is
consistent, its connected parts, its boundary loops and their shape.

The loader's diagnosis (io/load.py) and repairs (io/repair.py) use them, and so does the solid
stage's search for flat openings (analysis/solid.flat_caps).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def duplicate_faces(faces: np.ndarray) -> np.ndarray:
    """Index of the first copy of each distinct face (vertex order ignored), sorted."""
    srt = np.sort(faces, axis=1)
    n = int(faces.max()) + 1
    if n < 2**20:  # one int64 key per face: much faster than a row-wise unique
        keys = (srt[:, 0] * n + srt[:, 1]) * n + srt[:, 2]
        _, first = np.unique(keys, return_index=True)
    else:
        _, first = np.unique(srt, axis=0, return_index=True)
    return np.sort(first)


def consistent_winding(directed: np.ndarray, inverse: np.ndarray, counts: np.ndarray) -> bool:
    """True when every edge shared by two faces is walked once each way (the arrays of
    `edge_table`)."""
    fwd = np.where(directed[:, 0] < directed[:, 1], 1.0, -1.0)
    balance = np.bincount(inverse, weights=fwd, minlength=len(counts))
    return bool(np.all(balance[counts == 2] == 0))


def edge_table(faces: np.ndarray) -> tuple:
    """(directed, keys, uniq, inverse, counts): the directed edges (3 m, 2) of the faces in
    order, their undirected keys, the distinct keys, each edge's index into them and how many
    faces use each."""
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    lo = directed.min(axis=1)
    hi = directed.max(axis=1)
    n = int(faces.max()) + 1
    keys = lo * n + hi
    uniq, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    return directed, keys, uniq, inverse, counts


def components(n_vertices: int, faces: np.ndarray) -> tuple:
    """(n, label per vertex, label per face): the vertex-connected parts (a vertex that no face
    uses is a part of its own)."""
    e = faces[:, [0, 1, 1, 2]].reshape(-1, 2)
    g = coo_matrix((np.ones(len(e), dtype=np.int8), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    n, labels = connected_components(g, directed=False)
    return n, labels, labels[faces[:, 0]]


def boundary_loops(faces: np.ndarray, table: tuple | None = None) -> list:
    """Ordered boundary loops, as (k, 2) arrays of directed edges (a, b) that belong to a face.

    A vertex where several loops touch is walked greedily; every boundary edge ends up in
    exactly one loop. `table` is `edge_table(faces)` when the caller has it.
    """
    directed, keys, uniq, inverse, counts = table if table is not None else edge_table(faces)
    bnd = directed[counts[inverse] == 1]
    if len(bnd) == 0:
        return []
    order = np.argsort(bnd[:, 0], kind="stable")
    bnd = bnd[order]
    starts = {}
    for idx, a in enumerate(bnd[:, 0].tolist()):
        starts.setdefault(a, []).append(idx)
    used = np.zeros(len(bnd), dtype=bool)
    loops = []
    for first in range(len(bnd)):
        if used[first]:
            continue
        loop = []
        e = first
        while e is not None and not used[e]:
            used[e] = True
            a, b = int(bnd[e, 0]), int(bnd[e, 1])
            loop.append((a, b))
            nxt = None
            for cand in starts.get(b, ()):
                if not used[cand]:
                    nxt = cand
                    break
            e = nxt
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def loop_shape(vertices: np.ndarray, loop: np.ndarray) -> tuple[float, float]:
    """(diameter mm, flatness = rms distance to the best plane / diameter) of a boundary loop."""
    p = vertices[loop[:, 0]]
    diameter = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    if len(p) < 4 or diameter == 0:
        return diameter, 0.0
    s = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    return diameter, float(s[-1] / np.sqrt(len(p)) / diameter)
