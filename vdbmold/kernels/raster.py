"""Orthographic z-buffer rasterisation of triangles (for renders and visibility).

Triangles come in pixel coordinates: x, y in pixels (pixel (i, j) has its centre at
(i + 0.5, j + 0.5)) and a depth that grows away from the viewer. Each pixel keeps the nearest
triangle; both orientations are drawn (no back-face culling).
"""

import numpy as np
from numba import njit

from ..config import NUMBA


@njit(**NUMBA)
def zbuffer(tri_px, width, height):
    """Returns (depth (height, width) float64, +inf where empty; ids (height, width) int32, -1)."""
    depth = np.full((height, width), np.inf)
    ids = np.full((height, width), -1, dtype=np.int32)
    for t in range(tri_px.shape[0]):
        ax, ay, az = tri_px[t, 0, 0], tri_px[t, 0, 1], tri_px[t, 0, 2]
        bx, by, bz = tri_px[t, 1, 0], tri_px[t, 1, 1], tri_px[t, 1, 2]
        cx, cy, cz = tri_px[t, 2, 0], tri_px[t, 2, 1], tri_px[t, 2, 2]
        area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        if area == 0.0:
            continue
        x0 = max(int(np.floor(min(ax, bx, cx) - 0.5)), 0)
        x1 = min(int(np.ceil(max(ax, bx, cx) - 0.5)), width - 1)
        y0 = max(int(np.floor(min(ay, by, cy) - 0.5)), 0)
        y1 = min(int(np.ceil(max(ay, by, cy) - 0.5)), height - 1)
        for j in range(y0, y1 + 1):
            py = j + 0.5
            for i in range(x0, x1 + 1):
                px = i + 0.5
                w0 = ((bx - ax) * (py - ay) - (by - ay) * (px - ax)) / area
                w1 = ((cx - bx) * (py - by) - (cy - by) * (px - bx)) / area
                w2 = ((ax - cx) * (py - cy) - (ay - cy) * (px - cx)) / area
                if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                    continue
                z = w1 * az + w2 * bz + w0 * cz
                if z < depth[j, i]:
                    depth[j, i] = z
                    ids[j, i] = t
    return depth, ids
