"""Orthographic z-buffer rasterisation of triangles (for renders and visibility).

Triangles come in pixel coordinates: x, y in pixels (pixel (i, j) has its centre at
(i + 0.5, j + 0.5)) and a depth that grows away from the viewer. Each pixel keeps the nearest
triangle; both orientations are drawn (no back-face culling).
"""

import numpy as np
from numba import njit, prange

from vdbmold.config import NUMBA, NUMBA_PARALLEL


@njit(**NUMBA)
def _zbuffer_into(px, faces, depth, ids, with_ids):
    """z-buffer of triangles given by projected vertices px (n, 3) and faces, into depth (and
    the nearest triangle's index into ids when with_ids)."""
    height, width = depth.shape
    for t in range(faces.shape[0]):
        a = faces[t, 0]
        b = faces[t, 1]
        c = faces[t, 2]
        ax, ay, az = px[a, 0], px[a, 1], px[a, 2]
        bx, by, bz = px[b, 0], px[b, 1], px[b, 2]
        cx, cy, cz = px[c, 0], px[c, 1], px[c, 2]
        area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        if area == 0.0:
            continue
        inv = 1.0 / area
        x0 = max(int(np.floor(min(ax, bx, cx) - 0.5)), 0)
        x1 = min(int(np.ceil(max(ax, bx, cx) - 0.5)), width - 1)
        y0 = max(int(np.floor(min(ay, by, cy) - 0.5)), 0)
        y1 = min(int(np.ceil(max(ay, by, cy) - 0.5)), height - 1)
        for j in range(y0, y1 + 1):
            py = j + 0.5
            for i in range(x0, x1 + 1):
                pxx = i + 0.5
                w0 = ((bx - ax) * (py - ay) - (by - ay) * (pxx - ax)) * inv
                if w0 < 0.0:
                    continue
                w1 = ((cx - bx) * (py - by) - (cy - by) * (pxx - bx)) * inv
                if w1 < 0.0:
                    continue
                w2 = 1.0 - w0 - w1
                if w2 < 0.0:
                    continue
                z = w1 * az + w2 * bz + w0 * cz
                if z < depth[j, i]:
                    depth[j, i] = z
                    if with_ids:
                        ids[j, i] = t


@njit(**NUMBA)
def zbuffer(px: np.ndarray, faces: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Depth (height, width) float64 (+inf where empty) and the nearest triangle's index
    (int32, -1 where empty), for vertices px (n, 3) in pixel coordinates and faces (m, 3)."""
    depth = np.full((height, width), np.inf)
    ids = np.full((height, width), -1, dtype=np.int32)
    _zbuffer_into(px, faces, depth, ids, np.bool_(True))
    return depth, ids


@njit(**NUMBA_PARALLEL)
def visibility(
    vertices: np.ndarray, faces: np.ndarray, points: np.ndarray, bases: np.ndarray, pixel: float, slack: float
) -> np.ndarray:
    """Which points escape toward the viewer, for many orthographic views at once.

    vertices : (n, 3) float64; faces : (m, 3) int64; points : (s, 3) float64 (already offset
    off the surface); bases : (k, 3, 3) — per view the rows right, up, forward (forward points
    away from the viewer); pixel : mm. Returns (k, s) bool: a point is visible when it is no
    deeper than the z-buffer at its pixel plus `slack` mm.
    """
    k = bases.shape[0]
    n = vertices.shape[0]
    s = points.shape[0]
    out = np.zeros((k, s), dtype=np.bool_)
    for d in prange(k):
        r = bases[d, 0]
        u = bases[d, 1]
        f = bases[d, 2]
        px = np.empty((n, 3))
        lox = np.inf
        loy = np.inf
        hix = -np.inf
        hiy = -np.inf
        for v in range(n):
            x = vertices[v, 0] * r[0] + vertices[v, 1] * r[1] + vertices[v, 2] * r[2]
            y = vertices[v, 0] * u[0] + vertices[v, 1] * u[1] + vertices[v, 2] * u[2]
            px[v, 0] = x
            px[v, 1] = y
            px[v, 2] = vertices[v, 0] * f[0] + vertices[v, 1] * f[1] + vertices[v, 2] * f[2]
            lox = min(lox, x)
            loy = min(loy, y)
            hix = max(hix, x)
            hiy = max(hiy, y)
        lox -= 4 * pixel
        loy -= 4 * pixel
        width = int(np.ceil((hix + 4 * pixel - lox) / pixel)) + 1
        height = int(np.ceil((hiy + 4 * pixel - loy) / pixel)) + 1
        for v in range(n):
            px[v, 0] = (px[v, 0] - lox) / pixel
            px[v, 1] = (px[v, 1] - loy) / pixel
        depth = np.full((height, width), np.inf)
        _zbuffer_into(px, faces, depth, np.empty((0, 0), dtype=np.int32), np.bool_(False))
        for p in range(s):
            x = points[p, 0] * r[0] + points[p, 1] * r[1] + points[p, 2] * r[2]
            y = points[p, 0] * u[0] + points[p, 1] * u[1] + points[p, 2] * u[2]
            z = points[p, 0] * f[0] + points[p, 1] * f[1] + points[p, 2] * f[2]
            i = int(np.floor((x - lox) / pixel))
            j = int(np.floor((y - loy) / pixel))
            if i < 0 or j < 0 or i >= width or j >= height:
                out[d, p] = True
            else:
                out[d, p] = z <= depth[j, i] + slack
    return out
