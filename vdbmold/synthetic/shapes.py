"""Shapes that vdbmold generates itself: the default model and test primitives.

All return (vertices (n, 3) float64 mm, faces (m, 3) int64), closed, outward-oriented.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from skimage import measure

from vdbmold.errors import InputError
from vdbmold.io import stl


def _frames(points):
    """Rotation-minimising frames along a closed polyline (double reflection, Wang et al. 2008),
    with the closing twist spread evenly so the tube closes without a seam."""
    n = len(points)
    tang = np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    a = np.cross(tang[0], [0.0, 0.0, 1.0])
    if np.linalg.norm(a) < 1e-6:
        a = np.cross(tang[0], [1.0, 0.0, 0.0])
    normals = np.empty_like(points)
    normals[0] = a / np.linalg.norm(a)
    for i in range(n):
        j = (i + 1) % n
        v1 = points[j] - points[i]
        c1 = v1 @ v1
        r_l = normals[i] - (2 / c1) * (v1 @ normals[i]) * v1
        t_l = tang[i] - (2 / c1) * (v1 @ tang[i]) * v1
        v2 = tang[j] - t_l
        c2 = v2 @ v2
        r = r_l - (2 / c2) * (v2 @ r_l) * v2 if c2 > 1e-20 else r_l
        if j == 0:
            closing = r
        else:
            normals[j] = r / np.linalg.norm(r)
    # angle between the transported frame after one loop and the start frame
    b0 = np.cross(tang[0], normals[0])
    twist = np.arctan2(closing @ b0, closing @ normals[0])
    angles = -twist * np.arange(n) / n
    binormals = np.cross(tang, normals)
    normals, binormals = (
        np.cos(angles)[:, None] * normals + np.sin(angles)[:, None] * binormals,
        -np.sin(angles)[:, None] * normals + np.cos(angles)[:, None] * binormals,
    )
    return tang, normals, binormals


def tube(points: np.ndarray, radius: float | np.ndarray, sides: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A closed tube of `radius` around a closed polyline `points` (n, 3)."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 3:
        raise InputError("tube needs a closed polyline of at least 3 points, (n, 3)")
    if radius <= 0 or sides < 3:
        raise InputError("tube needs radius > 0 and sides >= 3")
    n = len(points)
    _, nrm, bin_ = _frames(points)
    phi = 2 * np.pi * np.arange(sides) / sides
    ring = np.cos(phi)[None, :, None] * nrm[:, None] + np.sin(phi)[None, :, None] * bin_[:, None]
    verts = (points[:, None] + radius * ring).reshape(-1, 3)
    i = np.arange(n)[:, None]
    j = np.arange(sides)[None, :]
    a = i * sides + j
    b = ((i + 1) % n) * sides + j
    c = ((i + 1) % n) * sides + (j + 1) % sides
    d = i * sides + (j + 1) % sides
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    # make the orientation outward (positive signed volume)
    tri = verts[faces]
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
    if vol < 0:
        faces = faces[:, ::-1]
    return verts, faces.astype(np.int64)


def torus_knot_tube(
    p: int = 2, q: int = 3, size: float = 150.0, tube_ratio: float = 0.18, samples: int = 240, sides: int = 20
) -> tuple[np.ndarray, np.ndarray]:
    """A (p, q) torus knot as a tube, scaled so its longest side is `size` mm.

    The trefoil (2, 3) is vdbmold's default model: it has no parting that releases two plain
    silicone halves, so it needs membranes.
    """
    if np.gcd(p, q) != 1:
        raise InputError(f"a torus knot needs coprime p and q, got ({p}, {q})")
    t = 2 * np.pi * np.arange(samples) / samples
    big, small = 2.0, 1.0
    rr = big + small * np.cos(q * t)
    pts = np.column_stack([rr * np.cos(p * t), rr * np.sin(p * t), -small * np.sin(q * t)])
    v, f = tube(pts, tube_ratio * (big + small), sides)
    ext = np.ptp(v, axis=0).max()
    return v * (size / ext), f


def torus(
    major: float = 40.0, minor: float = 12.0, major_sections: int = 96, minor_sections: int = 48, axis: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """A torus around `axis` (0, 1 or 2) through the origin."""
    t = 2 * np.pi * np.arange(major_sections) / major_sections
    circle = np.column_stack([major * np.cos(t), major * np.sin(t), np.zeros_like(t)])
    v, f = tube(circle, minor, minor_sections)
    order = {2: [0, 1, 2], 0: [2, 0, 1], 1: [1, 2, 0]}[axis]
    v = v[:, order]
    return v, f


def linked_rings(major: float = 30.0, minor: float = 8.0, sections: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Two tori linked like chain links (one in the xy plane, one in the xz plane)."""
    v1, f1 = torus(major, minor, sections, sections // 2, axis=2)
    v2, f2 = torus(major, minor, sections, sections // 2, axis=1)
    v2 = v2 + np.array([major, 0.0, 0.0])
    return np.concatenate([v1, v2]), np.concatenate([f1, f2 + len(v1)])


def write_stl(path: str | Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """A generated shape as binary STL (io/stl.py)."""
    stl.write_stl(path, vertices, faces, "vdbmold generated shape")


def implicit_mesh(
    sdf: Callable[..., np.ndarray], lo: tuple, hi: tuple, h: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Closed mesh of {sdf < 0}: sdf(X, Y, Z) on a grid of spacing h over [lo, hi] (padded),
    by marching cubes (scikit-image), oriented outward."""
    lo = np.asarray(lo, dtype=np.float64) - 2 * h
    hi = np.asarray(hi, dtype=np.float64) + 2 * h
    axes = [np.arange(lo[a], hi[a] + h / 2, h) for a in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    f = sdf(X, Y, Z)
    v, faces, _, _ = measure.marching_cubes(f, 0.0, spacing=(h, h, h))
    v = v + lo
    tri = v[faces]
    vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
    if vol < 0:
        faces = faces[:, ::-1]
    return v, faces.astype(np.int64)


def _box(X, Y, Z, c, half):
    q = np.stack([np.abs(X - c[0]) - half[0], np.abs(Y - c[1]) - half[1], np.abs(Z - c[2]) - half[2]])
    return np.linalg.norm(np.maximum(q, 0), axis=0) + np.minimum(q.max(axis=0), 0)


def crown(
    prongs: int = 5,
    radius: float = 30.0,
    wall: float = 6.0,
    height: float = 20.0,
    prong_height: float = 15.0,
    prong_radius: float = 4.0,
    h: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """A ring (a tube wall) with `prongs` round prongs standing on its top rim, base at z = 0."""
    if prongs < 1:
        raise InputError(f"a crown needs at least one prong, got {prongs}")

    def sdf(X, Y, Z):
        r = np.sqrt(X**2 + Y**2)
        ring = np.maximum(np.abs(r - radius) - wall / 2, np.abs(Z - height / 2) - height / 2)
        d = ring
        for k in range(prongs):
            a = 2 * np.pi * k / prongs
            px, py = radius * np.cos(a), radius * np.sin(a)
            rr = np.sqrt((X - px) ** 2 + (Y - py) ** 2)
            top = height + prong_height
            prong = np.maximum(rr - prong_radius, np.abs(Z - (height + top) / 2 + 1.0) - (top - height) / 2 - 1.0)
            d = np.minimum(d, prong)
        return d

    ext = radius + wall + prong_radius
    return implicit_mesh(sdf, (-ext, -ext, 0.0), (ext, ext, height + prong_height), h)


def u_shape(
    width: float = 60.0, height: float = 50.0, thickness: float = 12.0, depth: float = 20.0, h: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """A U standing upright (arms along +z), base at z = 0."""

    def sdf(X, Y, Z):
        base = _box(X, Y, Z, (0, 0, thickness / 2), (width / 2, depth / 2, thickness / 2))
        left = _box(X, Y, Z, (-(width - thickness) / 2, 0, height / 2), (thickness / 2, depth / 2, height / 2))
        right = _box(X, Y, Z, ((width - thickness) / 2, 0, height / 2), (thickness / 2, depth / 2, height / 2))
        return np.minimum(base, np.minimum(left, right))

    return implicit_mesh(sdf, (-width / 2, -depth / 2, 0.0), (width / 2, depth / 2, height), h)


def vessel(
    height: float = 90.0, radius: float = 32.0, wall: float = 4.0, base: float = 6.0, h: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """A vase standing on a flat base at z = 0: a belly, a narrower neck and a flared lip, open at
    the top, a wall `wall` mm thick and a solid bottom `base` mm thick (a solid of revolution)."""
    if not (0 < wall < radius and 0 < base < height):
        raise InputError("a vessel needs 0 < wall < radius and 0 < base < height")

    def outer(z):
        t = np.clip(z / height, 0.0, 1.0)
        # belly at a third of the height, neck at 80 %, lip flaring at the top
        return radius * (
            0.72 + 0.28 * np.sin(np.pi * np.clip(t / 0.8, 0, 1)) ** 1.5 + 0.35 * np.clip((t - 0.8) / 0.2, 0, 1) ** 2
        )

    def sdf(X, Y, Z):
        r = np.sqrt(X**2 + Y**2)
        ro = outer(Z)
        body = np.maximum(np.maximum(r - ro, -Z), Z - height)
        cavity = np.maximum(r - (ro - wall), base - Z)
        return np.maximum(body, -cavity)

    ext = radius * 1.4
    # the lattice is shifted off the flat faces (z = 0, base, height): no degenerate triangles
    return implicit_mesh(sdf, (-ext, -ext, -0.37 * h), (ext, ext, height), h)


def _smooth_union(a, b, k):
    """Polynomial smooth minimum of two distance fields (blend width k mm)."""
    hh = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b * (1 - hh) + a * hh - k * hh * (1 - hh)


def critter(h: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A small animal sitting on a flat base at z = 0 (about 100 x 50 x 85 mm): a body, a head
    that overhangs it, two ears and a tail, blended smoothly; undercuts under the head and the
    tail, and nothing hidden from a scanner above the table but the base."""

    def capsule(X, Y, Z, a, b, r):
        a = np.asarray(a, float)
        b = np.asarray(b, float)
        ab = b - a
        t = np.clip(((X - a[0]) * ab[0] + (Y - a[1]) * ab[1] + (Z - a[2]) * ab[2]) / (ab @ ab), 0, 1)
        return np.sqrt((X - a[0] - t * ab[0]) ** 2 + (Y - a[1] - t * ab[1]) ** 2 + (Z - a[2] - t * ab[2]) ** 2) - r

    def sdf(X, Y, Z):
        body = (np.sqrt((X / 34.0) ** 2 + (Y / 22.0) ** 2 + ((Z - 22.0) / 26.0) ** 2) - 1.0) * 22.0
        head = np.sqrt((X - 30.0) ** 2 + Y**2 + (Z - 52.0) ** 2) - 15.0
        ears = np.minimum(
            capsule(X, Y, Z, (30, 6, 60), (36, 10, 82), 4.5), capsule(X, Y, Z, (30, -6, 60), (36, -10, 82), 4.5)
        )
        tail = np.sqrt((X + 36.0) ** 2 + Y**2 + (Z - 24.0) ** 2) - 7.0
        d = _smooth_union(body, head, 6.0)
        d = _smooth_union(d, ears, 3.0)
        d = _smooth_union(d, tail, 4.0)
        return np.maximum(d, -Z)

    return implicit_mesh(sdf, (-46.0, -26.0, -0.37 * h), (48.0, 26.0, 88.0), h)
