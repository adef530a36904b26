"""STL with numpy alone: read (binary or ASCII, checked against itself) and written (binary:
deterministic bytes, little-endian float32 vertices and unit face normals computed from those
float32 vertices (in float64 arithmetic), zero for a face degenerate in float32: what a reader
that recomputes a facet's normal from its stored vertices (admesh, a slicer) finds).

A binary STL is an 80-byte header, a triangle count N and N records of 50 bytes; its size must be
84 + 50 N. An ASCII STL starts with "solid" and lists three "vertex x y z" lines per facet. A file
that is neither says which way it fails: truncated (the header's N against the bytes there), a
header that claims more triangles than the file could hold, or text that is not an STL.
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np

from vdbmold.errors import InputError

#: One binary STL record: normal, three vertices, attribute byte count.
RECORD = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])


def stl_bytes(vertices: np.ndarray, faces: np.ndarray, header: str) -> bytes:
    """The binary STL of a triangle mesh (vertices (n, 3) mm, faces (m, 3)), `header` (ASCII, at
    most 80 characters kept) in its header."""
    t = np.asarray(vertices, dtype=np.float32)[np.asarray(faces, dtype=np.int64)]
    t64 = t.astype(np.float64)  # the stored vertices, exactly
    n = np.cross(t64[:, 1] - t64[:, 0], t64[:, 2] - t64[:, 0])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    rec = np.zeros(len(t), dtype=RECORD)
    rec["n"] = np.where(ln > 0, n / np.maximum(ln, 1e-300), 0.0)
    rec["v"] = t
    return header.encode()[:80].ljust(80, b" ") + struct.pack("<I", len(t)) + rec.tobytes()


def write_stl(path: str | Path, vertices: np.ndarray, faces: np.ndarray, header: str) -> None:
    """Write `stl_bytes` to `path`."""
    Path(path).write_bytes(stl_bytes(vertices, faces, header))


def read_stl(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (3m, 3) float64, faces (m, 3) int64) of an STL file, three vertices per face in
    the file's order (as written: welding is the loader's job). InputError naming what is wrong
    with the file when it is not a whole STL."""
    path = Path(path)
    data = path.read_bytes()
    if len(data) >= 84:
        n = int(struct.unpack("<I", data[80:84])[0])
        if len(data) == 84 + 50 * n:
            return _binary(data, n)
    if data.lstrip()[:5].lower() == b"solid":
        ascii_mesh = _ascii(data)
        if ascii_mesh is not None:
            return ascii_mesh
    raise InputError(f"{path} is not a readable STL: {_why(data)}")


def _binary(data: bytes, n: int) -> tuple[np.ndarray, np.ndarray]:
    rec = np.frombuffer(data, dtype=RECORD, count=n, offset=84)
    vertices = rec["v"].reshape(-1, 3).astype(np.float64)
    return vertices, np.arange(3 * n, dtype=np.int64).reshape(-1, 3)


#: one "vertex x y z" line of an ASCII STL
_VERTEX = rb"^\s*vertex\s+(\S+)\s+(\S+)\s+(\S+)\s*$"


def _ascii(data: bytes) -> tuple[np.ndarray, np.ndarray] | None:
    """The triangles of an ASCII STL, or None when the text is not one (no vertex lines, a count
    that is not a multiple of three, a coordinate that is not a number)."""
    rows = re.findall(_VERTEX, data, re.M)
    if not rows or len(rows) % 3:
        return None
    try:
        vertices = np.array(rows, dtype=np.float64)
    except ValueError:
        return None
    return vertices, np.arange(len(vertices), dtype=np.int64).reshape(-1, 3)


def _why(data: bytes) -> str:
    """What is wrong with bytes that are neither a binary nor an ASCII STL, in words."""
    size = len(data)
    if data.lstrip()[:5].lower() == b"solid":
        return (
            "it starts as an ASCII STL ('solid') but its facets are not three 'vertex x y z' lines each, "
            "or a coordinate is not a number; it may be cut short or written by a broken exporter"
        )
    if size < 84:
        return f"{size} bytes are too few for a binary STL (its header and triangle count alone take 84)"
    n = int(struct.unpack("<I", data[80:84])[0])
    whole = (size - 84) // 50
    if size < 84 + 50 * n:
        what = "truncated" if 84 + 50 * n <= 100 * size else "truncated, or not an STL at all"
        return (
            f"{what}: the header says {n} triangles ({84 + 50 * n} bytes), the file holds {size} bytes "
            f"({whole} whole triangles); copy it again, or export it again"
        )
    return (
        f"the header says {n} triangles ({84 + 50 * n} bytes) but the file holds {size} bytes; it is not a "
        "binary STL (or one with a wrong count), nor an ASCII one"
    )
