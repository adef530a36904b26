"""Kernels of the membrane stage: the loop test of Alderighi et al. on voxel escape paths."""

import numpy as np
from numba import njit, prange

from vdbmold.config import NUMBA, NUMBA_PARALLEL


@njit(**NUMBA)
def _trilinear(f, nx, ny, nz, ox, oy, oz, h, x, y, z):
    """Trilinear value of the flat C-order field f at a point (clamped to the grid)."""
    gx = min(max((x - ox) / h, 0.0), nx - 1.000001)
    gy = min(max((y - oy) / h, 0.0), ny - 1.000001)
    gz = min(max((z - oz) / h, 0.0), nz - 1.000001)
    i = int(gx)
    j = int(gy)
    k = int(gz)
    fx = gx - i
    fy = gy - j
    fz = gz - k
    sy = nz
    sx = ny * nz
    b = i * sx + j * sy + k
    c00 = f[b] * (1 - fx) + f[b + sx] * fx
    c01 = f[b + 1] * (1 - fx) + f[b + sx + 1] * fx
    c10 = f[b + sy] * (1 - fx) + f[b + sx + sy] * fx
    c11 = f[b + sy + 1] * (1 - fx) + f[b + sx + sy + 1] * fx
    c0 = c00 * (1 - fy) + c10 * fy
    c1 = c01 * (1 - fy) + c11 * fy
    return c0 * (1 - fz) + c1 * fz


@njit(**NUMBA)
def _project(f, nx, ny, nz, ox, oy, oz, h, p):
    """Two Newton steps of p onto the zero level of f (in place)."""
    for _ in range(2):
        v = _trilinear(f, nx, ny, nz, ox, oy, oz, h, p[0], p[1], p[2])
        gx = (
            _trilinear(f, nx, ny, nz, ox, oy, oz, h, p[0] + 0.5 * h, p[1], p[2])
            - _trilinear(f, nx, ny, nz, ox, oy, oz, h, p[0] - 0.5 * h, p[1], p[2])
        ) / h
        gy = (
            _trilinear(f, nx, ny, nz, ox, oy, oz, h, p[0], p[1] + 0.5 * h, p[2])
            - _trilinear(f, nx, ny, nz, ox, oy, oz, h, p[0], p[1] - 0.5 * h, p[2])
        ) / h
        gz = (
            _trilinear(f, nx, ny, nz, ox, oy, oz, h, p[0], p[1], p[2] + 0.5 * h)
            - _trilinear(f, nx, ny, nz, ox, oy, oz, h, p[0], p[1], p[2] - 0.5 * h)
        ) / h
        g2 = gx * gx + gy * gy + gz * gz
        if g2 < 1e-12:
            return
        p[0] -= v * gx / g2
        p[1] -= v * gy / g2
        p[2] -= v * gz / g2


@njit(**NUMBA)
def _path_length(parent, start):
    """Nodes on the path from `start` along parent pointers to its source (-1 ends it)."""
    m = 0
    cur = start
    while cur >= 0:
        m += 1
        cur = parent[cur]
    return m


@njit(**NUMBA)
def _append_path(buf, n, start, parent, nx, ny, nz, ox, oy, oz, h, reverse):
    """Voxel centres from `start` along parent pointers (to the exit voxel), appended to buf
    (reversed when `reverse`). Returns the new count, or -1 when buf is too small."""
    m = _path_length(parent, start)
    if n + m > buf.shape[0]:
        return -1
    cur = start
    sy = nz
    sx = ny * nz
    for s in range(m):
        i = cur // sx
        j = (cur % sx) // sy
        k = cur % sy
        idx = n + (m - 1 - s if reverse else s)
        buf[idx, 0] = ox + h * i
        buf[idx, 1] = oy + h * j
        buf[idx, 2] = oz + h * k
        cur = parent[cur]
    return n + m


@njit(**NUMBA)
def _append_node_path(buf, n, start, parent, coords, reverse):
    """The same along the parent pointers of a graph whose node positions are `coords`."""
    m = _path_length(parent, start)
    if n + m > buf.shape[0]:
        return -1
    cur = start
    for s in range(m):
        idx = n + (m - 1 - s if reverse else s)
        buf[idx, 0] = coords[cur, 0]
        buf[idx, 1] = coords[cur, 1]
        buf[idx, 2] = coords[cur, 2]
        cur = parent[cur]
    return n + m


@njit(**NUMBA)
def _append_hull_segment(buf, n, wu, wv, phi_h, nx, ny, nz, ox, oy, oz, h):
    """The exit-to-exit segment wu -> wv, sampled every half voxel and projected onto dH,
    appended to buf. Returns the new count, or -1 when buf is too small."""
    dx = wv[0] - wu[0]
    dy = wv[1] - wu[1]
    dz = wv[2] - wu[2]
    L = np.sqrt(dx * dx + dy * dy + dz * dz)
    steps = int(np.ceil(L / (0.5 * h))) + 1
    if n + steps + 1 > buf.shape[0]:
        return -1
    p = np.empty(3)
    for s in range(steps + 1):
        t = s / steps
        p[0] = wu[0] + t * dx
        p[1] = wu[1] + t * dy
        p[2] = wu[2] + t * dz
        _project(phi_h, nx, ny, nz, ox, oy, oz, h, p)
        buf[n, 0] = p[0]
        buf[n, 1] = p[1]
        buf[n, 2] = p[2]
        n += 1
    return n


@njit(**NUMBA)
def _fan_hits_object(buf, n, phi_m, nx, ny, nz, ox, oy, oz, h, end_margin):
    """Does the fan from the centroid of the closed loop buf[:n] meet the object? Each ray
    centroid -> loop point is marched by sphere tracing on phi_M, up to end_margin before the
    loop (a loop through nodes on M itself, as tet paths are, touches M at its ends).

    Every ray's first sample is phi_M at the centroid: it is read once, and a ray that one step
    of it covers reads nothing else (most rays of most loops: the knot's loops at 0.5 mm read
    380 samples for 330 rays)."""
    cx = 0.0
    cy = 0.0
    cz = 0.0
    for s in range(n):
        cx += buf[s, 0]
        cy += buf[s, 1]
        cz += buf[s, 2]
    cx /= n
    cy /= n
    cz /= n
    d0 = _trilinear(phi_m, nx, ny, nz, ox, oy, oz, h, cx, cy, cz)
    t0 = max(d0, 0.25 * h)
    for s in range(2 * n):
        # rays to every loop point and to the midpoint of every loop edge (rays < h apart)
        a = s // 2
        if s % 2 == 0:
            qx = buf[a, 0]
            qy = buf[a, 1]
            qz = buf[a, 2]
        else:
            b = (a + 1) % n
            qx = 0.5 * (buf[a, 0] + buf[b, 0])
            qy = 0.5 * (buf[a, 1] + buf[b, 1])
            qz = 0.5 * (buf[a, 2] + buf[b, 2])
        rx = qx - cx
        ry = qy - cy
        rz = qz - cz
        rl = np.sqrt(rx * rx + ry * ry + rz * rz)
        if rl == 0.0 or rl - end_margin <= 0.0:
            continue
        if d0 < 0.0:
            return True
        rx /= rl
        ry /= rl
        rz /= rl
        t = t0
        while t < rl - end_margin:
            d = _trilinear(phi_m, nx, ny, nz, ox, oy, oz, h, cx + t * rx, cy + t * ry, cz + t * rz)
            if d < 0.0:
                return True
            t += max(d, 0.25 * h)
    return False


@njit(**NUMBA_PARALLEL)
def loop_test_graph(
    cand_u: np.ndarray,
    cand_v: np.ndarray,
    parent: np.ndarray,
    coords: np.ndarray,
    exit_u: np.ndarray,
    exit_v: np.ndarray,
    phi_m: np.ndarray,
    phi_h: np.ndarray,
    shape: np.ndarray,
    origin: np.ndarray,
    h: float,
    max_loop: int,
    end_margin: float,
) -> np.ndarray:
    """The loop test on any graph (the tetrahedral reference): paths follow `parent` through
    node positions `coords`; exit_u/exit_v (c, 3) are the exit points; phi_M and phi_H are
    sampled on the voxel grid (flat fields, shape, origin, h); rays stop end_margin (mm) short
    of the loop. With voxel-centre nodes and no margin, the same answers as `loop_test`."""
    c = cand_u.shape[0]
    out = np.zeros(c, dtype=np.int8)
    nx, ny, nz = shape[0], shape[1], shape[2]
    ox, oy, oz = origin[0], origin[1], origin[2]
    for t in prange(c):
        buf = np.empty((max_loop, 3))
        n = _append_node_path(buf, 0, cand_u[t], parent, coords, False)
        if n >= 0:
            n = _append_hull_segment(buf, n, exit_u[t], exit_v[t], phi_h, nx, ny, nz, ox, oy, oz, h)
        if n >= 0:
            n = _append_node_path(buf, n, cand_v[t], parent, coords, True)
        if n < 0:
            out[t] = -1
        elif _fan_hits_object(buf, n, phi_m, nx, ny, nz, ox, oy, oz, h, end_margin):
            out[t] = 1
    return out


#: candidates per task of the loop test (each task has its own loop and segment buffers)
LOOP_CHUNK = 256


@njit(**NUMBA)
def loop_test(
    cand_u: np.ndarray,
    cand_v: np.ndarray,
    exit_u: np.ndarray,
    exit_v: np.ndarray,
    parent: np.ndarray,
    exit_points: np.ndarray,
    phi_m: np.ndarray,
    phi_h: np.ndarray,
    shape: np.ndarray,
    origin: np.ndarray,
    h: float,
    max_loop: int,
) -> np.ndarray:
    """The loop test for every candidate edge: 1 when the fan spanning the loop
    u -> w_u (u's path), w_u -> w_v (on dH), w_v -> v (v's path), v -> u meets the object, 0
    when not, -1 when the loop does not fit in max_loop points (then the edge is not cut).
    Returns (c,) int8.

    The candidates are taken in order of their exit pair, LOOP_CHUNK to a task, and a task
    projects the segment w_u -> w_v onto dH once for a run of candidates with the same pair
    (the knot at 0.5 mm: 906 k candidates, 116 k pairs)."""
    c = cand_u.shape[0]
    out = np.zeros(c, dtype=np.int8)
    nx, ny, nz = shape[0], shape[1], shape[2]
    ox, oy, oz = origin[0], origin[1], origin[2]
    key = exit_u * exit_points.shape[0] + exit_v
    order = np.argsort(key)
    n_chunks = (c + LOOP_CHUNK - 1) // LOOP_CHUNK
    for q in range(n_chunks):
        buf = np.empty((max_loop, 3))
        seg = np.empty((max_loop, 3))
        n_seg = -1
        last = -1
        for r in range(q * LOOP_CHUNK, min(c, (q + 1) * LOOP_CHUNK)):
            t = order[r]
            if key[t] != last:
                last = key[t]
                n_seg = _append_hull_segment(
                    seg, 0, exit_points[exit_u[t]], exit_points[exit_v[t]], phi_h, nx, ny, nz, ox, oy, oz, h
                )
            n = _append_path(buf, 0, cand_u[t], parent, nx, ny, nz, ox, oy, oz, h, np.bool_(False))
            if n < 0 or n_seg < 0 or n + n_seg > max_loop:
                out[t] = -1
                continue
            buf[n : n + n_seg] = seg[:n_seg]
            n = _append_path(buf, n + n_seg, cand_v[t], parent, nx, ny, nz, ox, oy, oz, h, np.bool_(True))
            if n < 0:
                out[t] = -1
            elif _fan_hits_object(buf, n, phi_m, nx, ny, nz, ox, oy, oz, h, 0.0):
                out[t] = 1
    return out


@njit(**NUMBA)
def candidate_edges(
    side: np.ndarray, exit_: np.ndarray, exit_points: np.ndarray, cut: np.ndarray, axis: int, threshold: float
) -> np.ndarray:
    """The candidate edges along `axis` (membrane_candidates): the flat index of each edge's
    lower voxel u, in C order, for edges between two voxels of one side (side > 0) with exits,
    not cut, whose exit points are more than `threshold` mm apart.

    Flat indices, the test written out in the loop: with the test in a helper taking the 3D
    arrays and (i, j, k) the same passes took ten times as long (the knot at 0.5 mm: 7.5 s
    against 0.7 s for the three axes)."""
    nx, ny, nz = side.shape
    ex, ey, ez = cut.shape
    fs = side.ravel()
    fe = exit_.ravel()
    fc = cut.ravel()
    step = ny * nz if axis == 0 else (nz if axis == 1 else 1)
    counts = np.zeros(ex, dtype=np.int64)
    for i in range(ex):
        counts[i] = _row_candidates(fs, fe, exit_points, fc, i, ny, nz, ey, ez, step, threshold, counts[:0])
    start = np.zeros(ex + 1, dtype=np.int64)
    for i in range(ex):
        start[i + 1] = start[i] + counts[i]
    u = np.empty(start[ex], dtype=np.int64)
    for i in range(ex):
        _row_candidates(fs, fe, exit_points, fc, i, ny, nz, ey, ez, step, threshold, u[start[i] : start[i + 1]])
    return u


@njit(**NUMBA)
def _row_candidates(fs, fe, exit_points, fc, i, ny, nz, ey, ez, step, threshold, out):
    """The candidates of plane i of the cut array (candidate_edges): their count, and their
    flat indices written to `out` when it has room for them (an empty `out` only counts)."""
    m = 0
    fill = out.shape[0] > 0
    for j in range(ey):
        c = (i * ey + j) * ez
        u = (i * ny + j) * nz
        for k in range(ez):
            s0 = fs[u + k]
            if s0 <= 0 or fc[c + k] or fs[u + k + step] != s0:
                continue
            e0 = fe[u + k]
            e1 = fe[u + k + step]
            if e0 < 0 or e1 < 0:
                continue
            dx = exit_points[e0, 0] - exit_points[e1, 0]
            dy = exit_points[e0, 1] - exit_points[e1, 1]
            dz = exit_points[e0, 2] - exit_points[e1, 2]
            if np.sqrt(dx * dx + dy * dy + dz * dz) > threshold:
                if fill:
                    out[m] = u + k
                m += 1
    return m
