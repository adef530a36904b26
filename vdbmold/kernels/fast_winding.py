"""Fast generalized winding numbers of triangle soups (Barnes-Hut, second order).

The generalized winding number of a point q is w(q) = sum_t weight_t * Omega_t(q) / (4 pi), with
Omega_t the signed solid angle of triangle t seen from q (Van Oosterom and Strackee 1983). It is
1 inside and 0 outside a closed outward surface, and it degrades gracefully on open, overlapping
and noisy surfaces (Jacobson, Kavan and Sorkine-Hornung, "Robust inside-outside segmentation
using generalized winding numbers", SIGGRAPH 2013).

Evaluated naively it costs O(triangles) per point. Here, after Barill, Dickson, Schmidt, Levin
and Jacobson, "Fast winding numbers for soups and clouds" (SIGGRAPH 2018): the triangles are
sorted along a Morton curve and split in halves into a binary tree; every node keeps its
weighted area vector N = sum w_t a_t n_t, its centre p (area-weighted centroid), its radius and
the second moment M = sum (w_t a_t n_t) (c_t - p)^T. A node farther than BETA radii from q is
replaced by its Taylor expansion to second order,

    4 pi w ~ N . r / d^3 + tr(M) / d^3 - 3 r^T M r / d^5,    r = p - q, d = |r|,

(exact to second order, since the first moment of a triangle is at its centroid); nearer nodes
are opened, and leaves are summed exactly. The kernels take plain arrays; `WindingTree` (at the
end) checks its input, sorts the triangles along the Morton curve, builds the tree and evaluates
it. It lives here, beside its kernels, so that the loader's repairs (io/repair.py) and the
analysis (analysis/winding.py, analysis/solid.py) share it without io importing the analysis.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from vdbmold.config import NUMBA, NUMBA_PARALLEL
from vdbmold.errors import InputError

LEAF_SIZE = 8
#: A node is expanded when the query point is farther than BETA times its radius (Barill: 2).
BETA = 2.0
_STACK = 128


@njit(**NUMBA)
def solid_angle(
    ax: float, ay: float, az: float, bx: float, by: float, bz: float, cx: float, cy: float, cz: float
) -> float:
    """Signed solid angle of the triangle (a, b, c) seen from the origin (Van Oosterom-Strackee):
    positive when the triangle's normal (b - a) x (c - a) points away from the origin."""
    la = np.sqrt(ax * ax + ay * ay + az * az)
    lb = np.sqrt(bx * bx + by * by + bz * bz)
    lc = np.sqrt(cx * cx + cy * cy + cz * cz)
    det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
    den = (
        la * lb * lc
        + (ax * bx + ay * by + az * bz) * lc
        + (bx * cx + by * cy + bz * cz) * la
        + (cx * ax + cy * ay + cz * az) * lb
    )
    return 2.0 * np.arctan2(det, den)


@njit(**NUMBA)
def build_tree(tri: np.ndarray, weight: np.ndarray, leaf_size: int) -> tuple:
    """Binary tree over triangles already sorted along a space-filling curve.

    tri : (m, 3, 3) float64, weight : (m,) float64. Returns (start, end, left, right, centre,
    normal, moment, radius): node i covers triangles start[i]:end[i]; left/right are child
    indices (-1 at leaves); node 0 is the root; children come after their parent.
    """
    m = tri.shape[0]
    cap = 4 * (m // leaf_size + 1) + 1  # leaves hold leaf_size / 2 .. leaf_size triangles
    start = np.empty(cap, np.int64)
    end = np.empty(cap, np.int64)
    left = np.full(cap, -1, np.int64)
    right = np.full(cap, -1, np.int64)
    n = 1
    start[0] = 0
    end[0] = m
    i = 0
    while i < n:  # breadth-first: nodes are created in order, children after parents
        s = start[i]
        e = end[i]
        if e - s > leaf_size:
            mid = (s + e) // 2
            left[i] = n
            start[n] = s
            end[n] = mid
            right[i] = n + 1
            start[n + 1] = mid
            end[n + 1] = e
            n += 2
        i += 1
    centre = np.zeros((n, 3))
    normal = np.zeros((n, 3))
    moment = np.zeros((n, 3, 3))
    radius = np.zeros(n)
    mass = np.zeros(n)
    for i in range(n - 1, -1, -1):
        if left[i] < 0:
            # a leaf: area vectors, centroids, exact bounding radius
            for t in range(start[i], end[i]):
                ux = tri[t, 1, 0] - tri[t, 0, 0]
                uy = tri[t, 1, 1] - tri[t, 0, 1]
                uz = tri[t, 1, 2] - tri[t, 0, 2]
                vx = tri[t, 2, 0] - tri[t, 0, 0]
                vy = tri[t, 2, 1] - tri[t, 0, 1]
                vz = tri[t, 2, 2] - tri[t, 0, 2]
                nx = 0.5 * (uy * vz - uz * vy)
                ny = 0.5 * (uz * vx - ux * vz)
                nz = 0.5 * (ux * vy - uy * vx)
                wa = np.sqrt(nx * nx + ny * ny + nz * nz) * abs(weight[t]) + 1e-300
                mass[i] += wa
                for k in range(3):
                    centre[i, k] += wa * (tri[t, 0, k] + tri[t, 1, k] + tri[t, 2, k]) / 3.0
                normal[i, 0] += weight[t] * nx
                normal[i, 1] += weight[t] * ny
                normal[i, 2] += weight[t] * nz
            for k in range(3):
                centre[i, k] /= mass[i]
            for t in range(start[i], end[i]):
                ux = tri[t, 1, 0] - tri[t, 0, 0]
                uy = tri[t, 1, 1] - tri[t, 0, 1]
                uz = tri[t, 1, 2] - tri[t, 0, 2]
                vx = tri[t, 2, 0] - tri[t, 0, 0]
                vy = tri[t, 2, 1] - tri[t, 0, 1]
                vz = tri[t, 2, 2] - tri[t, 0, 2]
                nv = (
                    weight[t] * 0.5 * (uy * vz - uz * vy),
                    weight[t] * 0.5 * (uz * vx - ux * vz),
                    weight[t] * 0.5 * (ux * vy - uy * vx),
                )
                for k in range(3):
                    ck = (tri[t, 0, k] + tri[t, 1, k] + tri[t, 2, k]) / 3.0 - centre[i, k]
                    for j in range(3):
                        moment[i, j, k] += nv[j] * ck
                for v in range(3):
                    dx = tri[t, v, 0] - centre[i, 0]
                    dy = tri[t, v, 1] - centre[i, 1]
                    dz = tri[t, v, 2] - centre[i, 2]
                    radius[i] = max(radius[i], np.sqrt(dx * dx + dy * dy + dz * dz))
        else:
            ca = left[i]
            cb = right[i]
            mass[i] = mass[ca] + mass[cb]
            for k in range(3):
                centre[i, k] = (mass[ca] * centre[ca, k] + mass[cb] * centre[cb, k]) / mass[i]
                normal[i, k] = normal[ca, k] + normal[cb, k]
            ra = 0.0
            rb = 0.0
            for k in range(3):
                ra += (centre[ca, k] - centre[i, k]) ** 2
                rb += (centre[cb, k] - centre[i, k]) ** 2
            # the exact bounding radius about the new centre (the sum of the children's bounds
            # grows loose up the tree and opens far too many nodes)
            rr = 0.0
            for t in range(start[i], end[i]):
                for v in range(3):
                    dx = tri[t, v, 0] - centre[i, 0]
                    dy = tri[t, v, 1] - centre[i, 1]
                    dz = tri[t, v, 2] - centre[i, 2]
                    rr = max(rr, dx * dx + dy * dy + dz * dz)
            radius[i] = min(np.sqrt(rr), max(np.sqrt(ra) + radius[ca], np.sqrt(rb) + radius[cb]))
            # moments about the new centre: M = M_c + N_c (p_c - p)^T for each child c
            for j in range(3):
                for k in range(3):
                    moment[i, j, k] = (
                        moment[ca, j, k]
                        + normal[ca, j] * (centre[ca, k] - centre[i, k])
                        + moment[cb, j, k]
                        + normal[cb, j] * (centre[cb, k] - centre[i, k])
                    )
    return start[:n], end[:n], left[:n], right[:n], centre, normal, moment, radius


@njit(**NUMBA)
def _winding_one(qx, qy, qz, tri, weight, start, end, left, right, centre, normal, moment, radius, beta2, stack):
    total = 0.0
    top = 0
    stack[0] = 0
    top = 1
    while top > 0:
        top -= 1
        i = stack[top]
        rx = centre[i, 0] - qx
        ry = centre[i, 1] - qy
        rz = centre[i, 2] - qz
        d2 = rx * rx + ry * ry + rz * rz
        if d2 > beta2 * radius[i] * radius[i]:
            d = np.sqrt(d2)
            inv3 = 1.0 / (d2 * d)
            t1 = (normal[i, 0] * rx + normal[i, 1] * ry + normal[i, 2] * rz) * inv3
            tr = moment[i, 0, 0] + moment[i, 1, 1] + moment[i, 2, 2]
            rmr = 0.0
            for j in range(3):
                rj = rx if j == 0 else (ry if j == 1 else rz)
                rmr += rj * (moment[i, j, 0] * rx + moment[i, j, 1] * ry + moment[i, j, 2] * rz)
            total += t1 + tr * inv3 - 3.0 * rmr * inv3 / d2
        elif left[i] < 0:
            for t in range(start[i], end[i]):
                total += weight[t] * solid_angle(
                    tri[t, 0, 0] - qx,
                    tri[t, 0, 1] - qy,
                    tri[t, 0, 2] - qz,
                    tri[t, 1, 0] - qx,
                    tri[t, 1, 1] - qy,
                    tri[t, 1, 2] - qz,
                    tri[t, 2, 0] - qx,
                    tri[t, 2, 1] - qy,
                    tri[t, 2, 2] - qz,
                )
        else:
            if top + 2 > stack.shape[0]:
                # cannot happen for trees of fewer than 2^120 leaves; keep the kernel total
                return np.nan
            stack[top] = left[i]
            stack[top + 1] = right[i]
            top += 2
    return total / (4.0 * np.pi)


@njit(**NUMBA_PARALLEL)
def winding_numbers(
    points: np.ndarray,
    tri: np.ndarray,
    weight: np.ndarray,
    start: np.ndarray,
    end: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    centre: np.ndarray,
    normal: np.ndarray,
    moment: np.ndarray,
    radius: np.ndarray,
    beta: float,
) -> np.ndarray:
    """Winding numbers (n,) float64 of points (n, 3) for the tree `build_tree` made."""
    n = points.shape[0]
    out = np.empty(n)
    chunk = 256
    nchunks = (n + chunk - 1) // chunk
    beta2 = beta * beta
    for c in prange(nchunks):
        stack = np.empty(_STACK, np.int64)
        for p in range(c * chunk, min(n, (c + 1) * chunk)):
            out[p] = _winding_one(
                points[p, 0],
                points[p, 1],
                points[p, 2],
                tri,
                weight,
                start,
                end,
                left,
                right,
                centre,
                normal,
                moment,
                radius,
                beta2,
                stack,
            )
    return out


@njit(**NUMBA_PARALLEL)
def winding_exact(points: np.ndarray, tri: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """The same sum without a tree: O(points x triangles), for tests and tiny inputs."""
    n = points.shape[0]
    out = np.empty(n)
    for p in prange(n):
        qx = points[p, 0]
        qy = points[p, 1]
        qz = points[p, 2]
        s = 0.0
        for t in range(tri.shape[0]):
            s += weight[t] * solid_angle(
                tri[t, 0, 0] - qx,
                tri[t, 0, 1] - qy,
                tri[t, 0, 2] - qz,
                tri[t, 1, 0] - qx,
                tri[t, 1, 1] - qy,
                tri[t, 1, 2] - qz,
                tri[t, 2, 0] - qx,
                tri[t, 2, 1] - qy,
                tri[t, 2, 2] - qz,
            )
        out[p] = s / (4.0 * np.pi)
    return out


@njit(**NUMBA)
def splat_area_vectors(
    tri: np.ndarray, weight: np.ndarray, origin: np.ndarray, h: float, shape: np.ndarray
) -> np.ndarray:
    """Weighted area vectors of triangles spread trilinearly from their centroids onto the voxel
    centres of a grid: (3, nx, ny, nz) float32, in voxel units (mm^2 / h^2). Centroids outside
    the grid are clamped to its border. (float32: a few hundred contributions per voxel.)"""
    out = np.zeros((3, shape[0], shape[1], shape[2]), dtype=np.float32)
    for t in range(tri.shape[0]):
        ux = tri[t, 1, 0] - tri[t, 0, 0]
        uy = tri[t, 1, 1] - tri[t, 0, 1]
        uz = tri[t, 1, 2] - tri[t, 0, 2]
        vx = tri[t, 2, 0] - tri[t, 0, 0]
        vy = tri[t, 2, 1] - tri[t, 0, 1]
        vz = tri[t, 2, 2] - tri[t, 0, 2]
        s = 0.5 * weight[t] / (h * h)
        a = (s * (uy * vz - uz * vy), s * (uz * vx - ux * vz), s * (ux * vy - uy * vx))
        x = np.empty(3)
        i0 = np.empty(3, np.int64)
        for k in range(3):
            x[k] = ((tri[t, 0, k] + tri[t, 1, k] + tri[t, 2, k]) / 3.0 - origin[k]) / h
            x[k] = min(max(x[k], 0.0), shape[k] - 1.000001)
            i0[k] = int(np.floor(x[k]))
            x[k] -= i0[k]
        for corner in range(8):
            oi = corner & 1
            oj = (corner >> 1) & 1
            ok = (corner >> 2) & 1
            wgt = (x[0] if oi else 1.0 - x[0]) * (x[1] if oj else 1.0 - x[1]) * (x[2] if ok else 1.0 - x[2])
            for c in range(3):
                out[c, i0[0] + oi, i0[1] + oj, i0[2] + ok] += wgt * a[c]
    return out


@njit(**NUMBA)
def mark_near(tri: np.ndarray, origin: np.ndarray, h: float, shape: np.ndarray) -> np.ndarray:
    """Voxels whose centre lies in the bounding box of a triangle grown to whole voxels (every
    voxel within ~0.9 voxel of a triangle, and some farther): (nx, ny, nz) bool."""
    out = np.zeros((shape[0], shape[1], shape[2]), dtype=np.bool_)
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    for t in range(tri.shape[0]):
        for k in range(3):
            a = (min(tri[t, 0, k], tri[t, 1, k], tri[t, 2, k]) - origin[k]) / h
            b = (max(tri[t, 0, k], tri[t, 1, k], tri[t, 2, k]) - origin[k]) / h
            lo[k] = max(int(np.floor(a)), 0)
            hi[k] = min(int(np.ceil(b)), shape[k] - 1)
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for k in range(lo[2], hi[2] + 1):
                    out[i, j, k] = True
    return out


def _morton(points: np.ndarray, bits: int = 21) -> np.ndarray:
    """Morton (z-order) keys of points (n, 3), uint64."""
    lo = points.min(axis=0)
    span = max(float(np.ptp(points, axis=0).max()), 1e-300)
    q = ((points - lo) / span * (2**bits - 1)).astype(np.uint64)

    def spread(x):
        x = x & np.uint64(0x1FFFFF)
        x = (x | (x << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
        x = (x | (x << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
        x = (x | (x << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
        x = (x | (x << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
        x = (x | (x << np.uint64(2))) & np.uint64(0x1249249249249249)
        return x

    return spread(q[:, 0]) | (spread(q[:, 1]) << np.uint64(1)) | (spread(q[:, 2]) << np.uint64(2))


class WindingTree:
    """Winding numbers of a weighted triangle soup at any points.

    Parameters
    ----------
    vertices : (n, 3) float64, mm
    faces : (m, 3) int
    weights : (m,) float64, optional — per-triangle weight (default 1)
    beta : float — a cluster is expanded beyond this many radii (BETA)
    """

    def __init__(
        self, vertices: np.ndarray, faces: np.ndarray, weights: np.ndarray | None = None, beta: float = BETA
    ) -> None:
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise InputError("winding numbers need (n, 3) vertices and (m, 3) faces, at least one")
        w = np.ones(len(f)) if weights is None else np.asarray(weights, dtype=np.float64)
        if w.shape != (len(f),):
            raise InputError(f"need one weight per face ({len(f)}), got {w.shape}")
        if beta <= 1:
            raise InputError(f"beta must be > 1 cluster radius, got {beta}")
        tri = v[f]
        order = np.argsort(_morton(tri.mean(axis=1)), kind="stable")
        self.tri = np.ascontiguousarray(tri[order])
        self.weight = np.ascontiguousarray(w[order])
        self.beta = float(beta)
        self.nodes = build_tree(self.tri, self.weight, LEAF_SIZE)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(k,) float64 winding numbers of points (k, 3), mm."""
        p = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        if len(p) == 0:
            return np.zeros(0)
        return winding_numbers(p, self.tri, self.weight, *self.nodes, self.beta)

    def exact(self, points: np.ndarray) -> np.ndarray:
        """The same without the expansion (every triangle summed): for checks on small inputs."""
        p = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        return winding_exact(p, self.tri, self.weight)
