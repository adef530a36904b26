"""Kernels of the parting stage: best pair of visibility masks, grid graph shortest paths."""

import numpy as np
from numba import njit

from vdbmold.config import NUMBA


@njit(**NUMBA)
def _popcount64(x):
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return (x * np.uint64(0x0101010101010101)) >> np.uint64(56)


@njit(**NUMBA)
def hidden_counts(masks: np.ndarray) -> np.ndarray:
    """For packed visibility masks (k, words) uint64, the number of samples hidden from both
    directions of every pair: (k, k) int64 (diagonal: hidden from that direction alone)."""
    k, words = masks.shape
    out = np.zeros((k, k), dtype=np.int64)
    for i in range(k):
        for j in range(i, k):
            c = 0
            for w in range(words):
                c += _popcount64(~(masks[i, w] | masks[j, w]))
            out[i, j] = c
            out[j, i] = c
    return out
