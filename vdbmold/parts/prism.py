"""The outer boundary H as an exact convex mesh, and the prism P around it (paper section 5).

H = conv(M) + r is the convex hull of the object's hull vertices each grown by a sphere of
radius r (a Minkowski sum of two convex sets is the hull of the pairwise sums of their
vertices). The sphere is a polyhedron with enough segments that its chord error is below a
tenth of a voxel; the analysis' phi_H is the exact rounded offset, the mesh lies within that
error inside it.

P is aligned with the resin pouring direction u: its flat bases are orthogonal to u, shaped
like the silhouette of H seen along u grown by the shell wall t (the 2-D hull of the projected
vertices of H, each grown by a circle of radius t), and it spans H along u plus t at each end.
Its signed distance is the largest of its face-plane distances (exact inside and on the faces;
a lower bound outside, near its edges), which is what the shell and flange fields need.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import ConvexHull

from vdbmold.analysis.hull import convex_hull_mesh
from vdbmold.errors import StageError
from vdbmold.geometry import orthonormal_basis
from vdbmold.grid import Grid
from vdbmold.kernels.part_fields import planes_max
from vdbmold.parts.meshes import _manifold3d

if TYPE_CHECKING:  # manifold3d is imported late (meshes._manifold3d): for the annotations only
    from manifold3d import Manifold


def sphere_segments(radius: float, tolerance: float) -> int:
    """Segments around a circle of `radius` whose chord error is below `tolerance`."""
    if radius <= 0:
        return 8
    c = max(-1.0, min(1.0, 1.0 - tolerance / radius))
    return int(np.clip(np.ceil(np.pi / max(np.arccos(c), 1e-6)), 16, 96))


def hull_manifold(vertices: np.ndarray, radius: float, tolerance: float) -> Manifold:
    """H as a manifold3d.Manifold: conv(vertices) grown by a polyhedral sphere."""
    mf = _manifold3d()
    hv, _ = convex_hull_mesh(vertices)
    n = sphere_segments(radius, tolerance)
    sph = np.asarray(mf.Manifold.sphere(radius, n).to_mesh64().vert_properties)[:, :3]
    pts = (hv[:, None, :] + sph[None, :, :]).reshape(-1, 3)
    H = mf.Manifold.hull_points(pts)
    if H.is_empty():
        raise StageError("the outer boundary H could not be built as a mesh (a flat object?)")
    return H


@dataclass
class Prism:
    """P: the plane equations of its faces (outward normals, offsets), its basis and extent."""

    up: np.ndarray  # (3,) u, unit
    basis: np.ndarray  # (3, 3) rows e1, e2, u
    normals: np.ndarray  # (k, 3) outward unit normals
    offsets: np.ndarray  # (k,) n . x <= offset inside
    low: float  # extent along u, mm
    high: float
    base: np.ndarray  # (b, 2) the base polygon in (e1, e2) coordinates, counter-clockwise
    manifold: object

    def sdf(self, points: np.ndarray) -> np.ndarray:
        """max over faces of n . x - offset (mm): negative inside."""
        p = np.asarray(points, dtype=np.float64)
        return (p @ self.normals.T - self.offsets).max(axis=-1)

    def sdf_grid(self, grid: Grid) -> np.ndarray:
        """The plane-max distance on every voxel centre of `grid`, float32."""

        return planes_max(
            np.asarray(grid.origin, dtype=np.float64),
            float(grid.voxel_size),
            np.asarray(grid.shape, dtype=np.int64),
            np.ascontiguousarray(self.normals),
            np.ascontiguousarray(self.offsets),
        )

    def corners(self) -> np.ndarray:
        """The prism's vertices (2b, 3), mm."""
        e1, e2, u = self.basis
        lo = self.base[:, :1] * e1 + self.base[:, 1:] * e2 + self.low * u
        hi = self.base[:, :1] * e1 + self.base[:, 1:] * e2 + self.high * u
        return np.concatenate([lo, hi])


def fewer_edges(poly: np.ndarray, tolerance: float) -> np.ndarray:
    """A convex polygon (b, 2, counter-clockwise) with fewer edges that contains it: an edge is
    dropped by extending its two neighbours until they meet, as long as that corner stands at
    most `tolerance` off the dropped edge."""
    P = [np.asarray(q, dtype=np.float64) for q in poly]
    while len(P) > 8:
        n = len(P)
        best, best_cost, best_pt = None, tolerance, None
        for i in range(n):
            a0, a1 = P[i - 1], P[i]  # the edge before
            b0, b1 = P[(i + 1) % n], P[(i + 2) % n]  # the edge after; the edge (P[i], P[i+1]) goes
            da, db = a1 - a0, b1 - b0
            den = da[0] * db[1] - da[1] * db[0]
            if abs(den) < 1e-12:
                continue
            t = ((b0[0] - a0[0]) * db[1] - (b0[1] - a0[1]) * db[0]) / den
            if t < 1.0:  # the lines meet behind the edge: not a convex extension
                continue
            c = a0 + t * da
            e = P[(i + 1) % n] - P[i]
            off = abs(e[0] * (c - P[i])[1] - e[1] * (c - P[i])[0]) / max(np.linalg.norm(e), 1e-12)
            if off < best_cost:
                best, best_cost, best_pt = i, off, c
        if best is None:
            break
        i = best
        j = (i + 1) % n
        P[i] = best_pt
        del P[j]
    return np.array(P)


def prism(H_vertices: np.ndarray, up: np.ndarray, wall: float, segments: int = 24) -> Prism:
    """The prism around H (vertices (n, 3) of its mesh) along `up`, grown by `wall` mm."""
    mf = _manifold3d()
    u = np.asarray(up, dtype=np.float64)
    u = u / np.linalg.norm(u)
    basis = orthonormal_basis(u)
    e1, e2 = basis[0], basis[1]
    P = np.asarray(H_vertices, dtype=np.float64)
    q = np.stack([P @ e1, P @ e2], axis=1)
    ang = 2 * np.pi * np.arange(segments) / segments
    circle = wall * np.stack([np.cos(ang), np.sin(ang)], axis=1) / np.cos(np.pi / segments)  # circumscribed
    hull2 = ConvexHull(q)
    grown = (q[hull2.vertices][:, None, :] + circle[None]).reshape(-1, 2)
    h2 = ConvexHull(grown)
    base = fewer_edges(grown[h2.vertices], 0.02 * wall)  # counter-clockwise (as scipy orders 2-D hulls)
    low = float((P @ u).min() - wall)
    high = float((P @ u).max() + wall)
    pts3 = np.concatenate(
        [base[:, :1] * e1 + base[:, 1:] * e2 + low * u, base[:, :1] * e1 + base[:, 1:] * e2 + high * u]
    )
    man = mf.Manifold.hull_points(pts3)
    # face planes: the base edges' outward normals, and the two caps
    nxt = np.roll(base, -1, axis=0)
    edge = nxt - base
    n2 = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
    n2 /= np.linalg.norm(n2, axis=1, keepdims=True)
    normals = n2[:, :1] * e1 + n2[:, 1:] * e2
    offsets = np.einsum("ij,ij->i", n2, base)
    normals = np.concatenate([normals, [u, -u]])
    offsets = np.concatenate([offsets, [high, -low]])
    return Prism(up=u, basis=basis, normals=normals, offsets=offsets, low=low, high=high, base=base, manifold=man)
