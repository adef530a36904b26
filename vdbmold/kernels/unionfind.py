"""Union-find on an int array of parents (path halving; the smaller root wins, so the result
does not depend on the order of the unions), shared by the pouring and fabrication kernels."""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA


@njit(**NUMBA)
def find(parent: np.ndarray, x: int) -> int:
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@njit(**NUMBA)
def union(parent: np.ndarray, a: int, b: int) -> None:
    ra = find(parent, a)
    rb = find(parent, b)
    if ra != rb:
        if ra < rb:
            parent[rb] = ra
        else:
            parent[ra] = rb
