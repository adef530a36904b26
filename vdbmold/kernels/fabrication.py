"""Kernels of the fabrication stage (vdbmold/parts)."""

import numpy as np
from numba import njit, prange

from vdbmold.config import NUMBA, NUMBA_PARALLEL
from vdbmold.kernels.runs import z_runs
from vdbmold.kernels.unionfind import find as _find
from vdbmold.kernels.unionfind import union as _union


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
def blend_upsampled(G, coarse, factor, inside, ph, keep):
    """Outside `inside`, G blended towards the trilinear interpolation s of `coarse` at
    (i, j, k) / factor: G <- (1 - a) G + a s, a = smoothstep((ph - keep) / keep) (ph the hull's
    distance, so that G stays itself within `keep` of H and becomes s beyond 2 keep). In place;
    one pass, no full-grid temporaries."""
    nx, ny, nz = G.shape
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
                if inside[i, j, k]:
                    continue
                t = (ph[i, j, k] - keep) / keep
                t = min(max(t, 0.0), 1.0)
                a = t * t * (3.0 - 2.0 * t)
                if a == 0.0:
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
                G[i, j, k] = (1.0 - a) * G[i, j, k] + a * (c0 * (1 - tz) + c1 * tz)
    return G


@njit(**NUMBA_PARALLEL)
def gradient_norm(G, h):
    """|grad G| at every voxel, float32, by np.gradient's differences (central inside, one-sided
    at the border), in one pass without the three component grids."""
    nx, ny, nz = G.shape
    out = np.empty((nx, ny, nz), dtype=np.float32)
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                if i == 0:
                    gx = (G[1, j, k] - G[0, j, k]) / h
                elif i == nx - 1:
                    gx = (G[i, j, k] - G[i - 1, j, k]) / h
                else:
                    gx = (G[i + 1, j, k] - G[i - 1, j, k]) / (2.0 * h)
                if j == 0:
                    gy = (G[i, 1, k] - G[i, 0, k]) / h
                elif j == ny - 1:
                    gy = (G[i, j, k] - G[i, j - 1, k]) / h
                else:
                    gy = (G[i, j + 1, k] - G[i, j - 1, k]) / (2.0 * h)
                if k == 0:
                    gz = (G[i, j, 1] - G[i, j, 0]) / h
                elif k == nz - 1:
                    gz = (G[i, j, k] - G[i, j, k - 1]) / h
                else:
                    gz = (G[i, j, k + 1] - G[i, j, k - 1]) / (2.0 * h)
                out[i, j, k] = np.sqrt(gx * gx + gy * gy + gz * gz)
    return out


@njit(**NUMBA_PARALLEL)
def flange_field(sdf_p, G, gnorm, width, wall, inner):
    """max(-sdf_p - inner, sdf_p - width, |G| / max(|grad G|, 1e-3) - wall) at every voxel,
    float32, in one pass: the flange's signed field (parts/shell.py)."""
    nx, ny, nz = G.shape
    out = np.empty((nx, ny, nz), dtype=np.float32)
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                s = sdf_p[i, j, k]
                v = max(-s - inner, s - width)
                d = abs(G[i, j, k]) / max(gnorm[i, j, k], 1e-3) - wall
                out[i, j, k] = max(v, d)
    return out


@njit(**NUMBA)
def joined_runs(mask, value):
    """The runs along z of the voxels where mask == value (runs.z_runs: ptr, lo, hi), each joined
    (union-find) to the runs it overlaps in the rows before it along x and along y: `parent`, whose
    roots are the 6-connected components."""
    nx, ny, nz = mask.shape
    nrows = nx * ny
    ptr, lo, hi = z_runs(mask, value)
    parent = np.arange(ptr[nrows])
    for r in range(nrows):
        i = r // ny
        j = r % ny
        for other in range(2):
            if other == 0:
                if i == 0:
                    continue
                o = r - ny
            else:
                if j == 0:
                    continue
                o = r - 1
            a, a_end = ptr[r], ptr[r + 1]
            b, b_end = ptr[o], ptr[o + 1]
            while a < a_end and b < b_end:
                if lo[a] < hi[b] and lo[b] < hi[a]:
                    _union(parent, a, b)
                if hi[a] < hi[b]:
                    a += 1
                else:
                    b += 1
    return ptr, lo, hi, parent


@njit(**NUMBA)
def count_components(mask):
    """The number of 6-connected components of the True voxels of `mask` (nx, ny, nz), from its
    runs along z: each run is joined (union-find) to the runs it overlaps in the rows before it
    along x and along y. Memory goes with the runs, not the voxels (scipy's int32 labels of a
    piece's doubled lattice at 0.5 mm took a gigabyte), and the voxels are read once, in order."""
    ptr, lo, hi, parent = joined_runs(mask, True)
    nruns = len(parent)
    n = 0
    for q in range(nruns):
        if _find(parent, q) == q:
            n += 1
    return n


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
def seeded_mask(solid, seeds, at, min_size):
    """The regions of the voxels not in `solid` (6-connected) that hold a voxel of `seeds` (a
    bool mask over a box of the grid, its voxel 0 at the grid's voxel `at` (3,) int64: a piece's
    box, not a whole grid of it), do not reach the grid's border and have at least `min_size`
    voxels. From the
    runs of the free voxels along z: each run joined (union-find) to those it overlaps in the
    rows before it along x and y, a region open where one of its runs lies on the grid's border,
    seeded where one holds a seed. The voxels are read twice, in order (a breadth-first walk from
    every seed took 12 of the 49 s of the parts' checks on the knot at 0.5 mm); memory goes with
    the runs and the output, a byte a voxel (int32 labels took four).
    Returns (mask (nx, ny, nz) bool; sizes (n + 1,) int64, sizes[c] the voxels of the c-th
    enclosed seeded region, whatever its size; sizes[0] = 0)."""
    nx, ny, nz = solid.shape
    nrows = nx * ny
    ptr, lo, hi, parent = joined_runs(solid, False)
    nruns = len(parent)
    is_open = np.zeros(nruns, dtype=np.bool_)
    seeded = np.zeros(nruns, dtype=np.bool_)
    size = np.zeros(nruns, dtype=np.int64)
    root = np.empty(nruns, dtype=np.int64)
    si, sj, sk = at[0], at[1], at[2]
    bx, by, bz = seeds.shape
    for r in range(nrows):
        i = r // ny
        j = r % ny
        edge_row = i == 0 or j == 0 or i == nx - 1 or j == ny - 1
        in_box = si <= i < si + bx and sj <= j < sj + by
        for q in range(ptr[r], ptr[r + 1]):
            c = _find(parent, q)
            root[q] = c
            if edge_row or lo[q] == 0 or hi[q] == nz:
                is_open[c] = True
            size[c] += hi[q] - lo[q]
            if in_box and not seeded[c]:
                for k in range(max(lo[q], sk), min(hi[q], sk + bz)):
                    if seeds[i - si, j - sj, k - sk]:
                        seeded[c] = True
                        break
    ident = np.zeros(nruns, dtype=np.int32)
    sizes = np.zeros(nruns + 1, dtype=np.int64)
    n = 0
    for q in range(nruns):
        if root[q] == q and seeded[q] and not is_open[q]:
            n += 1
            ident[q] = n
            sizes[n] = size[q]
    sizes = sizes[: n + 1]
    mask = np.zeros((nx, ny, nz), dtype=np.bool_)
    for r in range(nrows):
        i = r // ny
        j = r % ny
        for q in range(ptr[r], ptr[r + 1]):
            v = ident[root[q]]
            if v > 0 and sizes[v] >= min_size:
                for k in range(lo[q], hi[q]):
                    mask[i, j, k] = True
    return mask, sizes


@njit(**NUMBA)
def _member(N, x, y, z):
    """Whether doubled point (x, y, z) stands for a cell of the voxel complex of N: every voxel at
    its corners (floor and ceil of half its coordinates) in N."""
    for i in range(x // 2, (x + 1) // 2 + 1):
        for j in range(y // 2, (y + 1) // 2 + 1):
            for k in range(z // 2, (z + 1) // 2 + 1):
                if not N[i, j, k]:
                    return False
    return True


@njit(**NUMBA)
def euler_excess(D, N):
    """Where the doubled field's negative set adds Euler characteristic to the voxel complex of N
    (the voxels F < 0 that D doubles). A doubled point is `extra` where D < 0 but its cell is not
    all in N; the complex's own doubled set is D < 0 without the extra points (where every corner
    is in N the interpolated field is negative, and cut stars are positive in both). Every cell of
    the doubled cubical complex (point, link, square, cube) that holds an extra point and has all
    its points in D < 0 is in the one set only: it is counted once, (-1)^dim, at the analysis voxel
    of its lower corner (half its lower corner's coordinates). Returns (nx, ny, nz) int16 of N's
    shape: its sum is chi(D < 0) - chi(complex); places where the smooth field changes the
    topology are the clusters of non-zero voxels whose sum is not 0."""
    X, Y, Z = D.shape
    out = np.zeros(N.shape, dtype=np.int16)
    for x in range(X):
        for y in range(Y):
            for z in range(Z):
                if not D[x, y, z] < 0 or _member(N, x, y, z):
                    continue
                # the 27 cells holding (x, y, z): lower corner q = p - o, extent e >= o
                for ex in range(2):
                    for ey in range(2):
                        for ez in range(2):
                            sign = 1 - 2 * ((ex + ey + ez) % 2)
                            for ox in range(ex + 1):
                                for oy in range(ey + 1):
                                    for oz in range(ez + 1):
                                        qx, qy, qz = x - ox, y - oy, z - oz
                                        if qx < 0 or qy < 0 or qz < 0 or qx + ex >= X or qy + ey >= Y or qz + ez >= Z:
                                            continue
                                        ok = True
                                        first = True  # (x, y, z) is the cell's first extra point
                                        for a in range(qx, qx + ex + 1):
                                            for b in range(qy, qy + ey + 1):
                                                for c in range(qz, qz + ez + 1):
                                                    if not D[a, b, c] < 0:
                                                        ok = False
                                                    elif first and (a, b, c) < (x, y, z) and not _member(N, a, b, c):
                                                        first = False
                                        if ok and first:
                                            out[qx // 2, qy // 2, qz // 2] += sign
    return out


@njit(**NUMBA_PARALLEL)
def cubical_counts(s):
    """(V, E, F, C) of a voxel set's cubical complex: its voxels, the links between 6-neighbours
    in it, the squares of four and the cubes of eight, in one pass over the grid (the numpy
    version took a boolean temporary per term, on the pieces' doubled lattices)."""
    nx, ny, nz = s.shape
    V = 0
    E = 0
    F = 0
    C = 0
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                if not s[i, j, k]:
                    continue
                V += 1
                xi = i + 1 < nx and s[i + 1, j, k]
                yj = j + 1 < ny and s[i, j + 1, k]
                zk = k + 1 < nz and s[i, j, k + 1]
                E += xi + yj + zk
                xy = xi and yj and s[i + 1, j + 1, k]
                xz = xi and zk and s[i + 1, j, k + 1]
                yz = yj and zk and s[i, j + 1, k + 1]
                F += xy + xz + yz
                if xy and xz and yz and s[i + 1, j + 1, k + 1]:
                    C += 1
    return V, E, F, C


@njit(**NUMBA)
def _face_flag(a0, b, c, d):
    """A checkerboard face: its diagonals alike and unlike each other (a0, d one diagonal)."""
    return a0 == d and b == c and a0 != b


@njit(**NUMBA)
def _ambiguity_flags(s, i, j, k):
    """Bits of the faces and the cell whose lower corner is voxel (i, j, k) of the sign pattern
    s < 0: bit a for the face normal to axis a (a checkerboard), bit 3 for the 2x2x2 cell (two
    opposite corners unlike the other six)."""
    nx, ny, nz = s.shape
    a0 = s[i, j, k] < 0
    if i + 1 < nx and j + 1 < ny and k + 1 < nz:
        c100, c010, c001 = s[i + 1, j, k] < 0, s[i, j + 1, k] < 0, s[i, j, k + 1] < 0
        c110, c101 = s[i + 1, j + 1, k] < 0, s[i + 1, j, k + 1] < 0
        c011, c111 = s[i, j + 1, k + 1] < 0, s[i + 1, j + 1, k + 1] < 0
        cnt = a0 + c100 + c010 + c001 + c110 + c101 + c011 + c111
        if cnt == 0 or cnt == 8:
            return 0  # (most cells)
        out = 0
        if _face_flag(a0, c010, c001, c011):
            out |= 1
        if _face_flag(a0, c100, c001, c101):
            out |= 2
        if _face_flag(a0, c100, c010, c110):
            out |= 4
        if cnt == 2 or cnt == 6:
            w = cnt == 2  # the four diagonals, (0, dj, dk) to (1, 1 - dj, 1 - dk), both `w`
            if (
                (a0 == w and c111 == w)
                or (c001 == w and c110 == w)
                or (c010 == w and c101 == w)
                or (c011 == w and c100 == w)
            ):
                out |= 8
        return out
    out = 0  # a face in the grid's last layers, without its cell
    if j + 1 < ny and k + 1 < nz and _face_flag(a0, s[i, j + 1, k] < 0, s[i, j, k + 1] < 0, s[i, j + 1, k + 1] < 0):
        out |= 1
    if i + 1 < nx and k + 1 < nz and _face_flag(a0, s[i + 1, j, k] < 0, s[i, j, k + 1] < 0, s[i + 1, j, k + 1] < 0):
        out |= 2
    if i + 1 < nx and j + 1 < ny and _face_flag(a0, s[i + 1, j, k] < 0, s[i, j + 1, k] < 0, s[i + 1, j + 1, k] < 0):
        out |= 4
    return out


@njit(**NUMBA_PARALLEL)
def _ambiguity_bits(s):
    """_ambiguity_flags of every voxel (uint8) of the sign pattern s < 0 (s a field, or int8 -1
    where a mask is set: no mask of the field is made): the cells whose eight corners agree
    (most) are told apart on rows of the grid and skipped; the grid's last layers (faces without
    a cell) take the general test."""
    nx, ny, nz = s.shape
    flags = np.zeros((nx, ny, nz), dtype=np.uint8)
    for i in prange(nx):
        for j in range(ny):
            if i + 1 < nx and j + 1 < ny:
                r00, r10, r01, r11 = s[i, j], s[i + 1, j], s[i, j + 1], s[i + 1, j + 1]
                for k in range(nz - 1):
                    cnt = (
                        np.uint8(r00[k] < 0)
                        + np.uint8(r10[k] < 0)
                        + np.uint8(r01[k] < 0)
                        + np.uint8(r11[k] < 0)
                        + np.uint8(r00[k + 1] < 0)
                        + np.uint8(r10[k + 1] < 0)
                        + np.uint8(r01[k + 1] < 0)
                        + np.uint8(r11[k + 1] < 0)
                    )
                    if cnt != 0 and cnt != 8:
                        flags[i, j, k] = _ambiguity_flags(s, i, j, k)
                flags[i, j, nz - 1] = _ambiguity_flags(s, i, j, nz - 1)
            else:
                for k in range(nz):
                    flags[i, j, k] = _ambiguity_flags(s, i, j, k)
    return flags


@njit(**NUMBA)
def _marked(flags, i, j, k):
    """Whether voxel (i, j, k) is a corner of an ambiguous face or cell (the bits of the eight
    faces and cells with a lower corner at (i, j, k) - (di, dj, dk)): a face normal to x holds it
    when it lies in the face's plane (di = 0)."""
    for di in range(2):
        a = i - di
        if a < 0:
            continue
        for dj in range(2):
            b = j - dj
            if b < 0:
                continue
            for dk in range(2):
                c = k - dk
                if c < 0:
                    continue
                f = flags[a, b, c]
                if f != 0 and ((f & 1 and di == 0) or (f & 2 and dj == 0) or (f & 4 and dk == 0) or f & 8):
                    return True
    return False


@njit(**NUMBA)
def _marked_row(flags, i, j, row):
    """_marked for every voxel of row (i, j) into `row` (bool, nz): the voxels whose lower
    neighbours' four flag rows are all zero at k and k - 1 (most) are skipped without the test.
    Returns how many are marked."""
    nx, ny, nz = flags.shape
    zero = np.uint8(0)
    r00 = flags[i, j]
    r10 = flags[i - 1, j] if i > 0 else r00
    r01 = flags[i, j - 1] if j > 0 else r00
    r11 = flags[i - 1, j - 1] if i > 0 and j > 0 else r00
    n = 0
    before = zero
    for k in range(nz):
        here = r00[k] | r10[k] | r01[k] | r11[k]
        if here == zero and before == zero:
            row[k] = False
        else:
            row[k] = _marked(flags, i, j, k)
            if row[k]:
                n += 1
        before = here
    return n


@njit(**NUMBA_PARALLEL)
def ambiguity_marks(s):
    """The voxels at the corners of the ambiguous faces and cells of a sign pattern (True:
    negative), as fields.ambiguous_corners defines them: (nx, ny, nz) bool. Two passes (the bits
    of each voxel's faces and cell, then each voxel gathers those it is a corner of): two bytes a
    voxel besides the output."""
    nx, ny, nz = s.shape
    flags = _ambiguity_bits(np.where(s, np.int8(-1), np.int8(1)))
    mark = np.empty((nx, ny, nz), dtype=np.bool_)
    for i in prange(nx):
        for j in range(ny):
            _marked_row(flags, i, j, mark[i, j])
    return mark


@njit(**NUMBA_PARALLEL)
def separate_field(F, inside, outside):
    """fields.separate in place: at the corners of F's ambiguous faces and cells (F < 0 the
    negative voxels), F becomes `inside` where negative and `outside` where not. Returns the
    number of voxels set."""
    nx, ny, nz = F.shape
    flags = _ambiguity_bits(F)  # (of F < 0, without that mask: the doubled fields are the parts' largest)
    count = 0
    rows = np.empty((nx, nz), dtype=np.bool_)  # a row buffer per slab
    for i in prange(nx):
        row = rows[i]
        for j in range(ny):
            n = _marked_row(flags, i, j, row)
            if n > 0:
                for k in range(nz):
                    if row[k]:
                        F[i, j, k] = inside if F[i, j, k] < 0 else outside
                count += n
    return count


@njit(**NUMBA_PARALLEL)
def doubled_field(F):
    """F on the lattice twice as fine (2n - 1 points per axis): the original values at the even
    points, at the others the mean of the two values either side along x, then along y, then
    along z, in float32 (fields.doubled's order, so the values are the same to the bit)."""
    nx, ny, nz = F.shape
    out = np.empty((2 * nx - 1, 2 * ny - 1, 2 * nz - 1), dtype=np.float32)
    half = np.float32(0.5)
    for x in prange(2 * nx - 1):
        i0 = x // 2
        i1 = (x + 1) // 2
        for y in range(2 * ny - 1):
            j0 = y // 2
            j1 = (y + 1) // 2
            for z in range(2 * nz - 1):
                k0 = z // 2
                k1 = (z + 1) // 2
                # along x at the four (j, k) corners, then along y, then along z
                v00 = F[i0, j0, k0] if i0 == i1 else half * (F[i0, j0, k0] + F[i1, j0, k0])
                if j0 == j1:
                    w0 = v00
                else:
                    v10 = F[i0, j1, k0] if i0 == i1 else half * (F[i0, j1, k0] + F[i1, j1, k0])
                    w0 = half * (v00 + v10)
                if k0 == k1:
                    out[x, y, z] = w0
                else:
                    v01 = F[i0, j0, k1] if i0 == i1 else half * (F[i0, j0, k1] + F[i1, j0, k1])
                    if j0 == j1:
                        w1 = v01
                    else:
                        v11 = F[i0, j1, k1] if i0 == i1 else half * (F[i0, j1, k1] + F[i1, j1, k1])
                        w1 = half * (v01 + v11)
                    out[x, y, z] = half * (w0 + w1)
    return out


@njit(**NUMBA_PARALLEL)
def resample_trilinear(field, start, step, shape):
    """`field` at the points start + step * (i, j, k) of its own index space (a grid of `shape`
    points), by trilinear interpolation, the field extended by its border values beyond it
    (scipy.ndimage.map_coordinates, order 1, mode "nearest"). Returns float32."""
    nx, ny, nz = field.shape
    out = np.empty((shape[0], shape[1], shape[2]), dtype=np.float32)
    for i in prange(shape[0]):
        x = min(max(start[0] + step * i, 0.0), nx - 1.0)
        x0 = min(int(x), nx - 2) if nx > 1 else 0
        tx = x - x0 if nx > 1 else 0.0
        x1 = x0 + 1 if nx > 1 else 0
        for j in range(shape[1]):
            y = min(max(start[1] + step * j, 0.0), ny - 1.0)
            y0 = min(int(y), ny - 2) if ny > 1 else 0
            ty = y - y0 if ny > 1 else 0.0
            y1 = y0 + 1 if ny > 1 else 0
            for k in range(shape[2]):
                z = min(max(start[2] + step * k, 0.0), nz - 1.0)
                z0 = min(int(z), nz - 2) if nz > 1 else 0
                tz = z - z0 if nz > 1 else 0.0
                z1 = z0 + 1 if nz > 1 else 0
                c00 = field[x0, y0, z0] * (1.0 - tz) + field[x0, y0, z1] * tz
                c01 = field[x0, y1, z0] * (1.0 - tz) + field[x0, y1, z1] * tz
                c10 = field[x1, y0, z0] * (1.0 - tz) + field[x1, y0, z1] * tz
                c11 = field[x1, y1, z0] * (1.0 - tz) + field[x1, y1, z1] * tz
                c0 = c00 * (1.0 - ty) + c01 * ty
                c1 = c10 * (1.0 - ty) + c11 * ty
                out[i, j, k] = c0 * (1.0 - tx) + c1 * tx
    return out


@njit(**NUMBA_PARALLEL)
def outside_zone(D, zone, value):
    """On the doubled lattice D (2n - 1 points per axis of the voxel mask `zone`, n per axis),
    every point whose voxels (the one or two nearest along each axis: a point between two voxels
    belongs to both) are all outside the zone raised to at least `value` (in place); returns how
    many points lie outside the zone."""
    nx, ny, nz = D.shape
    count = 0
    for x in prange(nx):
        i0 = x // 2
        i1 = (x + 1) // 2
        n = 0
        for y in range(ny):
            j0 = y // 2
            j1 = (y + 1) // 2
            for z in range(nz):
                k0 = z // 2
                k1 = (z + 1) // 2
                if not (
                    zone[i0, j0, k0]
                    or zone[i1, j0, k0]
                    or zone[i0, j1, k0]
                    or zone[i1, j1, k0]
                    or zone[i0, j0, k1]
                    or zone[i1, j0, k1]
                    or zone[i0, j1, k1]
                    or zone[i1, j1, k1]
                ):
                    if D[x, y, z] < value:
                        D[x, y, z] = value
                    n += 1
        count += n
    return count


@njit(**NUMBA_PARALLEL)
def piece_region_field(g, phi_m, phi_h, unreached, half, layer, overlap, margin):
    """silicone.PieceFields.field in one pass (float32 throughout, the same maxima):
    E = max(g, -phi_m - layer, phi_h - overlap), raised to `margin` where
    F = max(g, -phi_m, phi_h) (at least `half` on the unreached voxels) is not negative."""
    nx, ny, nz = g.shape
    out = np.empty((nx, ny, nz), dtype=np.float32)
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                a = g[i, j, k]
                m = -phi_m[i, j, k]
                p = phi_h[i, j, k]
                f = max(max(a, m), p)
                if unreached[i, j, k]:
                    f = max(f, half)
                e = max(max(a, m - layer), p - overlap)
                if f >= 0:
                    e = max(e, margin)
                out[i, j, k] = e
    return out
