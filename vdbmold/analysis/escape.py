"""Stage 4-5: weighted escape distances from dH into Omega, exit points, sides, the parting cut.

Every voxel x of Omega gets the length of its cheapest path to an escape target w on dH, with
cost density c = 1 / (phi_M^2 + epsilon) (travel near the object is expensive, so paths leave it
along the distance gradient), starting at 0 (`--escape-bias none`) or at lambda_w (`offset`:
hull.offset_bias). Targets within the seam zone are excluded. With the distance come the exit
target (an index into the hull boundary voxels), its side (1 or 2), and a parent pointer per
voxel that walks the path back to the exit (the membrane stage needs the paths).

Solvers (`--escape-solver`), chosen through SOLVERS:
- fmm: weighted fast marching, |grad T| = c, first-order upwind on 6 neighbours (isotropic up to
  the first-order error; the design's choice);
- dijkstra: 26-neighbour Dijkstra, edge cost = length / (phi_mid^2 + eps) at the edge midpoint
  (the paper's discrete method on a voxel graph).
Both carry exit labels with the front (kernels/shortest_paths.py).

The parting cut: a grid edge between two 6-neighbour voxels of Omega is cut when their sides
differ. Cut flags are three boolean arrays (x-, y- and z-edges), the extractor's input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vdbmold.errors import InputError, StageError
from vdbmold.grid import Grid
from vdbmold.kernels.shortest_paths import dijkstra26, fast_marching


@dataclass
class Escape:
    distance: np.ndarray  # (nx, ny, nz) float32, escape distance (1/mm units), 0 outside Omega
    exit: np.ndarray  # (nx, ny, nz) int32, hull boundary voxel index, -1 outside Omega
    side: np.ndarray  # (nx, ny, nz) int8, 1 or 2 in Omega, 0 elsewhere
    parent: np.ndarray  # (nx, ny, nz) int32, linear grid index of the next voxel towards the exit, -1 at exits
    sources: int  # escape targets used
    unreached: int  # Omega voxels no target reaches (separate pockets), given side 0


SOLVERS = {"fmm": fast_marching, "dijkstra": dijkstra26}


def escape_distances(
    omega: np.ndarray,
    phi_m: np.ndarray,
    source_ijk: np.ndarray,
    source_side: np.ndarray,
    source_bias: np.ndarray,
    grid: Grid,
    eps: float,
    solver: str = "fmm",
) -> Escape:
    """Escape distances, exits, sides and parents on Omega.

    omega : (nx, ny, nz) bool; phi_m : (nx, ny, nz) float32 mm
    source_ijk : (s, 3) int — escape targets (voxels of Omega on dH)
    source_side : (s,) 1 or 2; source_bias : (s,) float, starting distance
    """
    if solver not in SOLVERS:
        raise InputError(f"--escape-solver must be one of {', '.join(SOLVERS)}, got '{solver}'")
    if eps <= 0:
        raise InputError(f"epsilon must be > 0, got {eps}")
    if len(source_ijk) == 0:
        raise StageError("no escape targets are left outside the seam zone; use a smaller --seam-zone")
    domain = np.ascontiguousarray(omega, dtype=bool).copy()
    # the kernels skip bounds checks: keep the grid border out of the domain
    domain[[0, -1], :, :] = False
    domain[:, [0, -1], :] = False
    domain[:, :, [0, -1]] = False
    src_ijk = np.asarray(source_ijk, dtype=np.int64).reshape(-1, 3)
    src = np.ravel_multi_index(tuple(src_ijk.T), grid.shape).astype(np.int64)
    if not np.all(domain.ravel()[src]):
        raise StageError("an escape target lies outside the silicone volume or on the grid border (internal error)")
    flat = domain.ravel()
    phi = np.ascontiguousarray(phi_m, dtype=np.float32).ravel()
    lab = np.arange(len(src), dtype=np.int32)
    dist, exit_, parent = SOLVERS[solver](
        flat,
        np.asarray(grid.shape, dtype=np.int64),
        phi,
        float(eps),
        float(grid.voxel_size),
        src,
        np.asarray(source_bias, dtype=np.float64),
        lab,
    )
    shape = grid.shape
    reached = exit_ >= 0
    side = np.zeros(len(flat), dtype=np.int8)
    side[reached] = np.asarray(source_side, dtype=np.int8)[exit_[reached]]
    distance = np.where(reached, dist, 0.0).astype(np.float32).reshape(shape)
    unreached = int((flat & ~reached).sum()) + int(omega.sum() - flat.sum())
    return Escape(
        distance=distance,
        exit=exit_.reshape(shape),
        side=side.reshape(shape),
        parent=parent.reshape(shape),
        sources=int(len(src)),
        unreached=unreached,
    )


def parting_cut(side: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cut flags on grid edges: (cut_x (nx-1, ny, nz), cut_y, cut_z) bool, an edge cut when its
    two voxels are both in Omega (side > 0) and on different sides."""
    cuts = []
    for a in range(3):
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[a] = slice(0, -1)
        hi[a] = slice(1, None)
        s0 = side[tuple(lo)]
        s1 = side[tuple(hi)]
        cuts.append((s0 > 0) & (s1 > 0) & (s0 != s1))
    return tuple(cuts)


def path_to_exit(parent: np.ndarray, ijk: tuple | np.ndarray) -> np.ndarray:
    """The voxels (m, 3) from `ijk` along parent pointers to its exit (inclusive)."""
    shape = parent.shape
    cur = int(np.ravel_multi_index(tuple(int(c) for c in ijk), shape))
    out = [cur]
    flat = parent.ravel()
    while flat[cur] >= 0 and len(out) <= parent.size:
        cur = int(flat[cur])
        out.append(cur)
    return np.stack(np.unravel_index(np.array(out), shape), axis=1)
