"""Kernels of the fabrication stage (vdbmold/parts)."""

import numpy as np
from numba import njit, prange

from ..config import NUMBA, NUMBA_PARALLEL
from .unionfind import find as _find, union as _union


@njit(**NUMBA_PARALLEL)
def planes_max(origin, h, shape, normals, offsets):
    """max_j (n_j . x - o_j) at every voxel centre x = origin + h * (i, j, k): the signed
    distance of a convex polytope given by its face planes (exact inside and over its faces).
    Returns (nx, ny, nz) float32."""
    out = np.empty((shape[0], shape[1], shape[2]), dtype=np.float32)
    m = normals.shape[0]
    for i in prange(shape[0]):
        x = origin[0] + h * i
        for j in range(shape[1]):
            y = origin[1] + h * j
            for k in range(shape[2]):
                z = origin[2] + h * k
                best = -1e30
                for p in range(m):
                    d = normals[p, 0] * x + normals[p, 1] * y + normals[p, 2] * z - offsets[p]
                    if d > best:
                        best = d
                out[i, j, k] = best
    return out


@njit(**NUMBA_PARALLEL)
def upsample_where(coarse, factor, mask, out):
    """out[i, j, k] = trilinear interpolation of `coarse` at (i, j, k) / factor wherever
    mask[i, j, k]; elsewhere out is left as it is."""
    nx, ny, nz = out.shape
    cx, cy, cz = coarse.shape
    for i in prange(nx):
        fx = i / factor
        x0 = min(int(fx), cx - 2)
        tx = fx - x0
        for j in range(ny):
            fy = j / factor
            y0 = min(int(fy), cy - 2)
            ty = fy - y0
            for k in range(nz):
                if not mask[i, j, k]:
                    continue
                fz = k / factor
                z0 = min(int(fz), cz - 2)
                tz = fz - z0
                c00 = coarse[x0, y0, z0] * (1 - tx) + coarse[x0 + 1, y0, z0] * tx
                c10 = coarse[x0, y0 + 1, z0] * (1 - tx) + coarse[x0 + 1, y0 + 1, z0] * tx
                c01 = coarse[x0, y0, z0 + 1] * (1 - tx) + coarse[x0 + 1, y0, z0 + 1] * tx
                c11 = coarse[x0, y0 + 1, z0 + 1] * (1 - tx) + coarse[x0 + 1, y0 + 1, z0 + 1] * tx
                c0 = c00 * (1 - ty) + c10 * ty
                c1 = c01 * (1 - ty) + c11 * ty
                out[i, j, k] = c0 * (1 - tz) + c1 * tz
    return out


@njit(**NUMBA)
def mesh_topology(faces, n_vertices):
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
def face_labels(faces, n_vertices):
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


@njit(**NUMBA)
def border_reach(solid):
    """The voxels not in `solid` that a 6-connected walk from the grid's border reaches, without
    entering `solid` (a flood fill, one pass; ndimage.label of the complement took 0.4 s a call on
    the knot's check grid). Returns (nx, ny, nz) bool."""
    nx, ny, nz = solid.shape
    reach = np.zeros((nx, ny, nz), dtype=np.bool_)
    stack = np.empty(nx * ny * nz, dtype=np.int64)
    top = 0
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if (i == 0 or j == 0 or k == 0 or i == nx - 1 or j == ny - 1 or k == nz - 1) and not solid[i, j, k]:
                    reach[i, j, k] = True
                    stack[top] = (i * ny + j) * nz + k
                    top += 1
    while top > 0:
        top -= 1
        c = stack[top]
        k = c % nz
        j = (c // nz) % ny
        i = c // (ny * nz)
        for d in range(6):
            a, b, e = i, j, k
            if d == 0:
                a = i - 1
            elif d == 1:
                a = i + 1
            elif d == 2:
                b = j - 1
            elif d == 3:
                b = j + 1
            elif d == 4:
                e = k - 1
            else:
                e = k + 1
            if a < 0 or b < 0 or e < 0 or a >= nx or b >= ny or e >= nz:
                continue
            if solid[a, b, e] or reach[a, b, e]:
                continue
            reach[a, b, e] = True
            stack[top] = (a * ny + b) * nz + e
            top += 1
    return reach
