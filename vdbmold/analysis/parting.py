"""Stage 2: the two parting (draw) directions.

k candidate directions (the six axis directions first, then a Fibonacci sphere). For each, the
part of the object's surface that can be pulled out along it: a surface sample p is visible from
d when the ray p + t d (t > 0), started a hair off the surface along the normal, escapes. The
test uses vdbmold's z-buffer seen from d (kernels/raster.py); faces parallel to d (zero draft)
release, and so do faces up to DRAFT_TOLERANCE_DEG past parallel (silicone bends that much).
Surface samples are area-uniform, so counts are areas. The pair (d1, d2) that minimises the area hidden from both is found by an
exhaustive search over packed bit masks (kernels/pair_search.py); ties go to the more nearly
opposite pair, then to the earlier candidate (axes first), so a box parts along an axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vdbmold import config
from vdbmold.errors import InputError
from vdbmold.geometry import candidate_directions, view_basis
from vdbmold.kernels.pair_search import hidden_counts
from vdbmold.kernels.raster import visibility


def sample_surface(
    vertices: np.ndarray, faces: np.ndarray, n: int, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, float]:
    """Area-uniform samples: (points (n, 3), normals (n, 3), area per sample mm^2)."""
    v = np.asarray(vertices, dtype=np.float64)
    tri = v[np.asarray(faces)]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(cr, axis=1) / 2
    total = area.sum()
    rng = np.random.default_rng(seed)
    # stratified: each triangle gets floor(expected) samples, the remainder by area
    expected = area / total * n
    count = np.floor(expected).astype(np.int64)
    rest = n - count.sum()
    if rest > 0:
        frac = expected - count
        extra = rng.choice(len(area), size=rest, replace=False, p=frac / frac.sum())
        count[extra] += 1
    fid = np.repeat(np.arange(len(area)), count)
    u = rng.random((len(fid), 2))
    flip = u.sum(axis=1) > 1
    u[flip] = 1 - u[flip]
    t = tri[fid]
    pts = t[:, 0] + u[:, :1] * (t[:, 1] - t[:, 0]) + u[:, 1:] * (t[:, 2] - t[:, 0])
    nrm = cr[fid] / np.maximum(2 * area[fid], 1e-300)[:, None]
    return pts, nrm, total / max(len(fid), 1)


def visible_many(
    vertices: np.ndarray,
    faces: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    directions: np.ndarray,
    pixel: float,
) -> np.ndarray:
    """Which samples escape along each direction: (k, n) bool, all views in parallel.

    pixel : z-buffer pixel size, mm. A sample is offset by two pixels along its normal, so that
    faces parallel to the direction (zero draft) count as releasing; the offset would also let a
    face slightly past parallel slip out of the silhouette, so at most
    config.DRAFT_TOLERANCE_DEG of negative draft is allowed.
    """
    bases = np.empty((len(directions), 3, 3))
    for i, d in enumerate(directions):
        bases[i] = view_basis(-np.asarray(d, dtype=np.float64))
    q = np.ascontiguousarray(points + 2 * pixel * normals)
    vis = visibility(
        np.ascontiguousarray(vertices, dtype=np.float64),
        np.ascontiguousarray(faces, dtype=np.int64),
        q,
        bases,
        float(pixel),
        0.5 * pixel,
    )
    facing = np.asarray(directions, dtype=np.float64) @ np.asarray(normals).T
    return vis & (facing >= -np.sin(np.radians(config.DRAFT_TOLERANCE_DEG)))


@dataclass
class PartingDirections:
    d1: np.ndarray
    d2: np.ndarray
    hidden_fraction: float  # of the surface area, hidden from both
    best_single: np.ndarray
    best_single_hidden_fraction: float
    candidates: np.ndarray  # (k, 3)
    visible: np.ndarray  # (k, n) bool, per candidate and sample
    samples: tuple  # (points, normals, area per sample)
    pair: tuple  # indices into candidates

    def to_dict(self) -> dict:
        return {
            "parting": [self.d1.tolist(), self.d2.tolist()],
            "hidden_area_fraction": self.hidden_fraction,
            "best_single": {
                "direction": self.best_single.tolist(),
                "hidden_area_fraction": self.best_single_hidden_fraction,
            },
            "candidates": int(len(self.candidates)),
        }


def best_pair(visible: np.ndarray, candidates: np.ndarray) -> tuple[tuple[int, int], np.ndarray]:
    """Indices (i, j) of the pair hiding the fewest samples, with the tie rules above."""
    k, n = visible.shape
    words = (n + 63) // 64
    padded = np.zeros((k, words * 64), dtype=bool)
    padded[:, :n] = visible
    padded[:, n:] = True  # padding bits count as visible
    masks = np.packbits(padded, axis=1, bitorder="little").view(np.uint64).reshape(k, words)
    hidden = hidden_counts(np.ascontiguousarray(masks))
    iu, ju = np.triu_indices(k, 1)
    h = hidden[iu, ju]
    dots = np.einsum("ij,ij->i", candidates[iu], candidates[ju])
    order = np.lexsort((iu, dots, h))  # fewest hidden, then most opposite, then earliest
    best = order[0]
    return (int(iu[best]), int(ju[best])), hidden


def parting_directions(
    vertices: np.ndarray,
    faces: np.ndarray,
    k: int = 256,
    samples: int = 20000,
    pixel: float | None = None,
    seed: int = 0,
) -> PartingDirections:
    """The pair of draw directions that leaves the least surface hidden (docs/method.md, stage 2)."""
    v = np.asarray(vertices, dtype=np.float64)
    if samples < 100:
        raise InputError(f"need at least 100 surface samples, got {samples}")
    cands = candidate_directions(k)
    pts, nrm, a = sample_surface(v, faces, samples, seed)
    if pixel is None:
        pixel = float(np.ptp(v, axis=0).max()) / 320.0
    vis = visible_many(v, faces, pts, nrm, cands, pixel)
    (i, j), hidden = best_pair(vis, cands)
    n = vis.shape[1]
    single = int(np.argmin(np.diag(hidden)))
    return PartingDirections(
        d1=cands[i],
        d2=cands[j],
        hidden_fraction=float(hidden[i, j] / n),
        best_single=cands[single],
        best_single_hidden_fraction=float(hidden[single, single] / n),
        candidates=cands,
        visible=vis,
        samples=(pts, nrm, a),
        pair=(i, j),
    )
