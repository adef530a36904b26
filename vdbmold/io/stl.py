"""Binary STL written with numpy alone: deterministic bytes, little-endian float32 vertices and
unit face normals computed from them in float64 (zero for a degenerate face)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

#: One binary STL record: normal, three vertices, attribute byte count.
RECORD = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])


def stl_bytes(vertices: np.ndarray, faces: np.ndarray, header: str) -> bytes:
    """The binary STL of a triangle mesh (vertices (n, 3) mm, faces (m, 3)), `header` (ASCII, at
    most 80 characters kept) in its header."""
    t = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    rec = np.zeros(len(t), dtype=RECORD)
    rec["n"] = np.where(ln > 0, n / np.maximum(ln, 1e-300), 0.0)
    rec["v"] = t
    return header.encode()[:80].ljust(80, b" ") + struct.pack("<I", len(t)) + rec.tobytes()


def write_stl(path: str | Path, vertices: np.ndarray, faces: np.ndarray, header: str) -> None:
    """Write `stl_bytes` to `path`."""
    Path(path).write_bytes(stl_bytes(vertices, faces, header))
