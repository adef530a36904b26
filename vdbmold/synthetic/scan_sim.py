"""A synthetic scanner: what a range scanner or a photogrammetry rig delivers for a closed model.

vdbmold makes its own test data for scans (the shared real scans may not be redistributed, and
only a synthetic one comes with the truth to compare with). Deterministic from a seed.

* `range_scans`: several raw range scans of one object, aligned but not merged. Each scan is an
  orthographic range image seen from one scanner position (never from below the table), made with
  vdbmold's z-buffer: one sample per pixel where the object is hit, two triangles per 2 x 2 block
  of hits unless the depth jumps (an occluding edge) or the surface is seen too obliquely, range
  noise along the line of sight, and a small rigid misalignment per scan; plus stray triangles
  inside the object (the inner layers and spikes that real scans carry). Each scan is an open patch
  with many boundary loops; the patches lie on top of each other where the scanners saw the same
  part; the underside is never seen.
* `remove_base`: a photogrammetry scan of an object that stood on a table: the faces that look
  down near the bottom are gone, the rim left ragged (many small boundary loops), the rest noisy.
"""

from __future__ import annotations

import numpy as np

from vdbmold.analysis.parting import sample_surface
from vdbmold.errors import InputError
from vdbmold.geometry import view_basis
from vdbmold.kernels.fast_winding import WindingTree
from vdbmold.kernels.raster import zbuffer


def scanner_directions(n: int, seed: int = 0, elevations: tuple = (12.0, 35.0, 60.0)) -> np.ndarray:
    """(n, 3) unit view directions (from the scanner towards the object), evenly round the object
    with jitter, at elevations cycling through `elevations` degrees above the table (never below)."""
    if n < 1:
        raise InputError(f"need at least one scanner position, got {n}")
    rng = np.random.default_rng(seed)
    az = 2 * np.pi * (np.arange(n) + rng.uniform(-0.2, 0.2, n)) / n
    el = np.radians(np.asarray(elevations, dtype=np.float64)[np.arange(n) % len(elevations)] + rng.uniform(-4, 4, n))
    el = np.clip(el, np.radians(2.0), np.radians(88.0))
    pos = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return -pos


def range_image(
    vertices: np.ndarray,
    faces: np.ndarray,
    direction: np.ndarray,
    pixel: float,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
    max_angle_deg: float = 80.0,
    return_source: bool = False,
) -> tuple:
    """One range scan: (vertices (n, 3), faces (m, 3)) of the surface seen along `direction`,
    sampled every `pixel` mm, triangles facing the scanner; with `return_source`, also the model
    face each scan vertex lies on (n,)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    r, u, fw = view_basis(direction)
    p = np.stack([v @ r, v @ u, v @ fw], axis=1)
    lo = p[:, :2].min(axis=0) - 2 * pixel
    hi = p[:, :2].max(axis=0) + 2 * pixel
    width, height = (np.ceil((hi - lo) / pixel).astype(np.int64) + 1).tolist()
    px = np.empty_like(p)
    px[:, :2] = (p[:, :2] - lo) / pixel
    px[:, 2] = p[:, 2]
    depth, ids = zbuffer(np.ascontiguousarray(px), np.ascontiguousarray(f), int(width), int(height))
    hit = ids >= 0
    if rng is not None and noise > 0:
        depth = depth + rng.normal(0.0, noise, depth.shape)
    # pixel (i, j) of the buffer is row j (y), column i (x), centre at (i + 0.5, j + 0.5)
    jj, ii = np.nonzero(hit)
    index = np.full(depth.shape, -1, dtype=np.int64)
    index[jj, ii] = np.arange(len(jj))
    x = lo[0] + (ii + 0.5) * pixel
    y = lo[1] + (jj + 0.5) * pixel
    pts = x[:, None] * r + y[:, None] * u + depth[jj, ii][:, None] * fw
    a = index[:-1, :-1]
    b = index[:-1, 1:]
    c = index[1:, 1:]
    d = index[1:, :-1]
    tris = []
    for t in ((a, b, c), (a, c, d)):
        ok = (t[0] >= 0) & (t[1] >= 0) & (t[2] >= 0)
        tris.append(np.stack([t[0][ok], t[1][ok], t[2][ok]], axis=1))
    tri = np.concatenate(tris)
    if len(tri) == 0:
        return (pts[:0], tri, ids[jj, ii][:0]) if return_source else (pts[:0], tri)
    # drop occluding edges (depth jumps) and surfaces seen too obliquely
    q = pts[tri]
    nrm = np.cross(q[:, 1] - q[:, 0], q[:, 2] - q[:, 0])
    nn = np.linalg.norm(nrm, axis=1)
    cos = np.abs(nrm @ fw) / np.maximum(nn, 1e-300)
    keep = cos > np.cos(np.radians(max_angle_deg))
    tri = tri[keep]
    nrm = nrm[keep]
    # face the scanner (outward for a surface seen from outside)
    flip = nrm @ fw > 0
    tri[flip] = tri[flip][:, ::-1]
    used = np.zeros(len(pts), dtype=bool)
    used[tri.ravel()] = True
    remap = np.cumsum(used) - 1
    if return_source:
        return pts[used], remap[tri], ids[jj, ii][used]
    return pts[used], remap[tri]


def _rotation(axis, angle):
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def stray_triangles(
    vertices: np.ndarray,
    faces: np.ndarray,
    n: int,
    rng: np.random.Generator,
    size: float = 2.0,
    depth: tuple = (2.0, 6.0),
) -> tuple[np.ndarray, np.ndarray]:
    """`n` small random sheets (a few triangles each, about `size` mm) inside a closed model,
    `depth` mm below its surface: the inner layers and spikes a raw scan carries."""
    if n <= 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    pts, nrm, _ = sample_surface(vertices, faces, 4 * n, seed=int(rng.integers(2**31)))
    c = pts - nrm * rng.uniform(depth[0], depth[1], len(pts))[:, None]
    inside = WindingTree(vertices, faces)(c) > 0.5
    c = c[inside][:n]
    out_v, out_f = [], []
    for k, centre in enumerate(c):
        m = 2 + int(rng.integers(3))
        tv = centre + rng.normal(0.0, size / 2, (m + 2, 3))
        base = k and sum(len(x) for x in out_v)
        out_v.append(tv)
        out_f.append(np.array([(0, i, i + 1) for i in range(1, m + 1)], dtype=np.int64) + base)
    if not out_v:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(out_v), np.concatenate(out_f)


def range_scans(
    vertices: np.ndarray,
    faces: np.ndarray,
    scans: int = 10,
    triangles: int = 60000,
    noise: float = 0.15,
    misalign_mm: float = 0.25,
    misalign_deg: float = 0.1,
    stray: int = 20,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Overlapping raw range scans of a closed model, aligned but not merged.

    Parameters
    ----------
    vertices, faces : the closed model, mm
    scans : int — scanner positions (round the object, never from below)
    triangles : int — about this many triangles per scan (sets the sampling step)
    noise : float, mm — range noise (standard deviation, along the line of sight)
    misalign_mm, misalign_deg : float — standard deviation of each scan's rigid misalignment
    stray : int — small sheets of stray triangles inside the object
    seed : int

    Returns (vertices (n, 3), faces (m, 3), patch (m,) int: the scan of each face, -1 for strays).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    rng = np.random.default_rng(seed)
    dirs = scanner_directions(scans, seed)
    centre = (v.min(axis=0) + v.max(axis=0)) / 2
    # the sampling step: a coarse image of the first view gives the seen area
    probe = np.ptp(v, axis=0).max() / 150
    pv, pf = range_image(v, f, dirs[0], probe)
    seen = max(len(pf), 1) * probe**2 / 2
    pixel = float(np.sqrt(seen / (triangles / 2)))
    out_v, out_f, patch = [], [], []
    n = 0
    for s, d in enumerate(dirs):
        sv, sf = range_image(v, f, d, pixel, noise, rng)
        rot = _rotation(rng.normal(size=3), np.radians(rng.normal(0, misalign_deg)))
        sv = (sv - centre) @ rot.T + centre + rng.normal(0, misalign_mm, 3)
        out_v.append(sv)
        out_f.append(sf + n)
        patch.append(np.full(len(sf), s))
        n += len(sv)
    tv, tf = stray_triangles(v, f, stray, rng)
    out_v.append(tv)
    out_f.append(tf + n)
    patch.append(np.full(len(tf), -1))
    return np.concatenate(out_v), np.concatenate(out_f), np.concatenate(patch)


def remove_base(
    vertices: np.ndarray,
    faces: np.ndarray,
    height: float = 0.3,
    rim: float = 2.0,
    rim_drop: float = 0.2,
    noise: float = 0.1,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """A scan of an object that stood on a table: faces below `height` mm above its lowest point
    that look down are gone; faces within `rim` mm above that which do not look up (the outer
    wall near the table, not a floor seen from above) are dropped at random with probability
    `rim_drop` (a ragged rim of many small holes); vertices get `noise` mm of noise.
    Returns (vertices, faces)."""
    v = np.asarray(vertices, dtype=np.float64).copy()
    f = np.asarray(faces, dtype=np.int64)
    rng = np.random.default_rng(seed)
    tri = v[f]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    z = tri[:, :, 2].min(axis=1) - v[:, 2].min()
    base = (z < height) & (nrm[:, 2] < -0.5)
    ragged = (z < height + rim) & (nrm[:, 2] < 0.5) & (rng.random(len(f)) < rim_drop)
    keep = ~(base | ragged)
    v += rng.normal(0.0, noise, v.shape)
    f = f[keep]
    used = np.zeros(len(v), dtype=bool)
    used[f.ravel()] = True
    remap = np.cumsum(used) - 1
    return v[used], remap[f]
