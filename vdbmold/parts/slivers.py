"""Sliver triangles collapsed before a part is written.

A binary STL stores float32 vertices and a normal per facet; a reader (admesh, a slicer)
recomputes the normal from the stored vertices in float32 arithmetic. For a triangle whose
height is a tiny fraction of its longest edge (a needle: two vertices a few micrometres apart,
left where manifold3d's booleans cut near an existing vertex or where slicer_mesh moves a
vertex a tenth of a micrometre apart), the float32 cross product loses its direction to
rounding: admesh "fixed" 179-262 normals per STL of the default design, every one such a
triangle or one of the micrometre triangles next to them.

Each triangle whose quality q = 2 area / (longest edge)^2 (about the sine of its smallest
angle), measured on its float32 vertices, is below SLIVER_QUALITY has its shortest edge
collapsed when that edge is shorter than SLIVER_EDGE mm (so the surface moves by at most that):
its two ends become one vertex, the two triangles on the edge go. A collapse is made only
where it keeps the surface a closed 2-manifold of the same topology (the link condition: the
ends' common neighbours are exactly the two triangles' apexes) and turns no triangle over.
A sliver left (its short edge too long to collapse, or a cap: a vertex next to the middle of
its longest edge) has its longest edge flipped, where the two triangles across it become
better ones, the new edge is not one of the mesh's already, and the surface moves by less
than SLIVER_EDGE (the height of the tetrahedron of the four corners over the new triangles).
"""

from __future__ import annotations

import numpy as np

from vdbmold.kernels.slivers import collapse_pass, face_quality, flip_pass, vertex_faces

#: Triangles below this quality (2 area / longest edge^2) are slivers: their float32 normal is
#: unreliable below about 1e-4 (float32's 6e-8 relative rounding over the cancellation).
SLIVER_QUALITY = 1e-3
#: A sliver's shortest edge is collapsed when it is shorter than this (mm).
SLIVER_EDGE = 0.02


def quality(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """2 area / longest edge^2 of each triangle, on its float32-rounded vertices (0 for a
    degenerate one)."""
    t = np.asarray(vertices, dtype=np.float32).astype(np.float64)[faces]
    e = np.linalg.norm(t[:, [1, 2, 0]] - t, axis=2)
    a2 = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    return a2 / np.maximum(e.max(axis=1) ** 2, 1e-300)


def collapse_slivers(
    vertices: np.ndarray, faces: np.ndarray, passes: int = 4
) -> tuple[np.ndarray, np.ndarray, int, int]:
    """(vertices, faces, collapses and flips made, slivers left) of a closed oriented mesh with
    its slivers' short edges collapsed and longest edges flipped (the module's docstring), by the
    passes of kernels/slivers.py; unused vertices dropped. No vertex moves."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    vr = v.astype(np.float32).astype(np.float64)
    f = np.array(faces, dtype=np.int64)
    made = 0
    for _ in range(passes):
        bad = np.flatnonzero(face_quality(vr, f) < SLIVER_QUALITY)
        if len(bad) == 0:
            break
        n = collapse_pass(v, f, bad, *vertex_faces(f, len(v)), SLIVER_EDGE)
        f = _live(f)
        bad = np.flatnonzero(face_quality(vr, f) < SLIVER_QUALITY)
        n += flip_pass(v, vr, f, bad, *vertex_faces(f, len(v)), SLIVER_EDGE)
        made += n
        if n == 0:
            break
    left = int(np.count_nonzero(face_quality(vr, f) < SLIVER_QUALITY))
    used = np.zeros(len(v), dtype=bool)
    used[f.ravel()] = True
    remap = np.cumsum(used) - 1
    return v[used], remap[f], made, left


def _live(f: np.ndarray) -> np.ndarray:
    """The faces with three distinct corners (a collapse leaves its two triangles dead)."""
    return f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])]
