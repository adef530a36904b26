"""Small geometry helpers that several stages share: frames and directions on the sphere.

Directions are unit vectors in the input's frame; nothing here depends on a grid.
"""

from __future__ import annotations

import numpy as np

from vdbmold.errors import InputError


def candidate_directions(k: int) -> np.ndarray:
    """(k, 3) unit vectors: +-x, +-y, +-z, then a Fibonacci sphere (deterministic)."""
    if k < 2:
        raise InputError(f"need at least 2 candidate directions, got {k}")
    axes = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    if k <= 6:
        return axes[:k]
    n = k - 6
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    r = np.sqrt(1 - z * z)
    fib = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    return np.concatenate([axes, fib])


def view_basis(
    direction: np.ndarray, up: tuple[float, float, float] = (0.0, 0.0, 1.0)
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right, up and forward unit vectors of a camera looking along `direction`."""
    f = np.asarray(direction, dtype=np.float64)
    f = f / np.linalg.norm(f)
    u = np.asarray(up, dtype=np.float64)
    if abs(f @ u) > 0.99:
        u = np.array([0.0, 1.0, 0.0]) if abs(f[1]) < 0.99 else np.array([1.0, 0.0, 0.0])
    r = np.cross(f, u)
    r /= np.linalg.norm(r)
    return r, np.cross(r, f), f


def orthonormal_basis(u: np.ndarray) -> np.ndarray:
    """Rows e1, e2, u: a right-handed orthonormal basis whose third axis is u."""
    u = np.asarray(u, dtype=np.float64)
    u = u / np.linalg.norm(u)
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, u)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(u, e1), u])
