"""Stage 6: additional membranes (Alderighi et al. 2019, section 5).

For a grid edge (u, v) between two voxels of Omega that escape to the same side, form the loop
u -> w_u (u's escape path), w_u -> w_v (the exit-to-exit segment projected onto dH),
w_v -> v (v's path), v -> u. When a fan spanning the loop (from its centroid) meets the object,
the silicone would wrap the object there: the edge is cut (a membrane). Only edges whose exits
are more than `prefilter` voxels apart can pass, which prunes almost every edge first; the
candidates are tested in parallel (kernels/loop_test.py: rays from the centroid to the loop, marched
by sphere tracing on phi_M, so nothing thinner than the loop spacing is skipped).
"""

from __future__ import annotations

import numpy as np

from vdbmold.grid import Grid
from vdbmold.kernels.loop_test import candidate_edges, loop_test

#: candidates: edges whose two exit points are farther apart than this many voxels
PREFILTER_VOXELS = 3.0


def membrane_candidates(
    side: np.ndarray,
    exit_: np.ndarray,
    exit_points: np.ndarray,
    parting_cuts: tuple,
    grid: Grid,
    prefilter: float = PREFILTER_VOXELS,
) -> list:
    """Per axis, (ijk, u, v, exit of u, exit of v) of the uncut same-side edges whose exits lie
    more than `prefilter` voxels apart: u, v the flat indices of the edge's two voxels, ijk u's
    index arrays (one pass over the grid per axis, kernels/loop_test.candidate_edges)."""
    out = []
    shape = grid.shape
    side = np.ascontiguousarray(side, dtype=np.int8)
    exit_ = np.ascontiguousarray(exit_, dtype=np.int32)
    pts = np.ascontiguousarray(exit_points, dtype=np.float64)
    flat_exit = exit_.ravel()
    for a in range(3):
        u = candidate_edges(
            side, exit_, pts, np.ascontiguousarray(parting_cuts[a], dtype=bool), a, float(prefilter * grid.voxel_size)
        )
        ijk = np.unravel_index(u, shape)
        v = u + int(np.prod(shape[a + 1 :]))
        out.append((ijk, u, v, flat_exit[u], flat_exit[v]))
    return out


def additional_membranes(
    side: np.ndarray,
    exit_: np.ndarray,
    parent: np.ndarray,
    exit_points: np.ndarray,
    object_sdf: np.ndarray,
    hull_sdf: np.ndarray,
    parting_cuts: tuple,
    grid: Grid,
    prefilter: float = PREFILTER_VOXELS,
) -> tuple[tuple, dict]:
    """Cut flags of the additional membranes (three arrays like the parting cut) and a report."""
    shape = grid.shape
    phi_m = np.ascontiguousarray(object_sdf, dtype=np.float32).ravel()
    phi_h = np.ascontiguousarray(hull_sdf, dtype=np.float32).ravel()
    par = np.ascontiguousarray(parent, dtype=np.int32).ravel()
    max_loop = 8 * int(sum(shape))
    cuts = []
    n_cand = 0
    n_long = 0
    for a, (ijk, u, v, eu, ev) in enumerate(
        membrane_candidates(side, exit_, exit_points, parting_cuts, grid, prefilter)
    ):
        cut = np.zeros(parting_cuts[a].shape, dtype=bool)
        n_cand += len(u)
        if len(u):
            res = loop_test(
                u,
                v,
                eu.astype(np.int64),
                ev.astype(np.int64),
                par,
                np.ascontiguousarray(exit_points, dtype=np.float64),
                phi_m,
                phi_h,
                np.asarray(shape, np.int64),
                np.asarray(grid.origin, np.float64),
                float(grid.voxel_size),
                max_loop,
            )
            cut[tuple(x[res == 1] for x in ijk)] = True
            n_long += int((res < 0).sum())
        cuts.append(cut)
    report = {
        "candidates": int(n_cand),
        "membrane_edges": int(sum(c.sum() for c in cuts)),
        "loops_too_long": n_long,
        "prefilter_voxels": prefilter,
    }
    return tuple(cuts), report
