"""The counts a slicer checks on an indexed triangle mesh (edges used twice, unpaired edges,
bodies, Euler characteristic, the fans round each vertex) and its face-connected components,
by hashing its edges and joining faces with union-find (parts/meshes.py)."""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA
from vdbmold.kernels.unionfind import find as _find
from vdbmold.kernels.unionfind import union as _union


@njit(**NUMBA)
def mesh_topology(faces: np.ndarray, n_vertices: int) -> tuple[int, int, int, int, np.ndarray]:
    """The counts a slicer checks, in one pass over an indexed triangle mesh (no sorting).

    faces : (m, 3) int64. Returns (edge_problems, unpaired, bodies, euler, fan_root):
    edge_problems - directed edges used more than once (a fold, or faces the wrong way round);
    unpaired - directed edges whose reverse is missing (holes, or edges of more than two faces);
    bodies - face-connected components; euler - V - E + F (V counts used vertices, E undirected
    edges); fan_root (3m,) - for every corner, the representative of its fan around its vertex
    (corners of one vertex with different roots are fans that only touch there)."""
    m = faces.shape[0]
    cap = 1
    while cap < 6 * m + 16:
        cap *= 2
    keys = np.full(cap, -1, dtype=np.int64)
    vals = np.full(cap, -1, dtype=np.int64)  # corner index
    counts = np.zeros(cap, dtype=np.int64)
    mask = cap - 1
    edge_problems = 0
    for f in range(m):
        for i in range(3):
            a = faces[f, i]
            b = faces[f, (i + 1) % 3]
            key = a * n_vertices + b
            slot = (key * 0x9E3779B97F4A7C15) & mask
            while keys[slot] != -1 and keys[slot] != key:
                slot = (slot + 1) & mask
            if keys[slot] == key:
                counts[slot] += 1
                edge_problems += 1
            else:
                keys[slot] = key
                vals[slot] = 3 * f + i
                counts[slot] = 1
    # pairs, bodies (faces joined across an edge), fans (corners joined across an edge)
    face_parent = np.arange(m)
    corner_parent = np.arange(3 * m)
    unpaired = 0
    und_edges = 0
    for f in range(m):
        for i in range(3):
            a = faces[f, i]
            b = faces[f, (i + 1) % 3]
            rkey = b * n_vertices + a
            slot = (rkey * 0x9E3779B97F4A7C15) & mask
            while keys[slot] != -1 and keys[slot] != rkey:
                slot = (slot + 1) & mask
            if keys[slot] != rkey:
                unpaired += 1
                und_edges += 2  # counted as half below
                continue
            if a < b:
                und_edges += 2
            other = vals[slot]  # the corner (face g, position j) whose edge goes b -> a
            g = other // 3
            _union(face_parent, f, g)
            # around vertex b: this face's corner at b (position i + 1) and g's corner at b (j)
            _union(corner_parent, 3 * f + (i + 1) % 3, other)
    bodies = 0
    for f in range(m):
        if _find(face_parent, f) == f:
            bodies += 1
    used = np.zeros(n_vertices, dtype=np.bool_)
    for f in range(m):
        for i in range(3):
            used[faces[f, i]] = True
    V = 0
    for v in range(n_vertices):
        if used[v]:
            V += 1
    fan_root = np.empty(3 * m, dtype=np.int64)
    for c in range(3 * m):
        fan_root[c] = _find(corner_parent, c)
    E = und_edges // 2
    return edge_problems, unpaired, bodies, V - E + m, fan_root


@njit(**NUMBA)
def face_labels(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """A component label (a representative face) per face: faces joined across shared edges."""
    m = faces.shape[0]
    cap = 1
    while cap < 6 * m + 16:
        cap *= 2
    keys = np.full(cap, -1, dtype=np.int64)
    vals = np.full(cap, -1, dtype=np.int64)
    mask = cap - 1
    parent = np.arange(m)
    for f in range(m):
        for i in range(3):
            a = faces[f, i]
            b = faces[f, (i + 1) % 3]
            lo = min(a, b)
            hi = max(a, b)
            key = lo * n_vertices + hi
            slot = (key * 0x9E3779B97F4A7C15) & mask
            while keys[slot] != -1 and keys[slot] != key:
                slot = (slot + 1) & mask
            if keys[slot] == key:
                _union(parent, f, vals[slot])
            else:
                keys[slot] = key
                vals[slot] = f
    out = np.empty(m, dtype=np.int64)
    for f in range(m):
        out[f] = _find(parent, f)
    return out
