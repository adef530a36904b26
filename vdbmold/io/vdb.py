"""The one module that imports OpenVDB.

Debian 12's ``python3-openvdb`` (OpenVDB 10) provides the module ``pyopenvdb``; OpenVDB 12 and
later call it ``openvdb``. Both are accepted. ``pyopenvdb`` 10 is built against numpy 1.x: next to
numpy 2 it imports with a warning and later segfaults inside ``copyToArray`` and
``convertToPolygons``, so we refuse that combination up front with a message instead.

What is used here: mesh -> narrow-band level set (``createLevelSetFromPolygons``, exact
distances to the closest triangle inside the band), level set -> mesh (``convertToPolygons``),
dense copies in and out, and ``.vdb`` files. Everything else (offsets, booleans, extension of
the distance beyond the band) is array arithmetic elsewhere in vdbmold.
"""

from __future__ import annotations

import hashlib
import uuid
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType

import numpy as np

from vdbmold.errors import EnvironmentProblem, InputError
from vdbmold.grid import Grid

_MODULE = None

_FIX = (
    "install it with: apt-get install python3-openvdb, then link "
    "/usr/lib/python3/dist-packages/pyopenvdb*.so into the virtual environment "
    "(tools/setup.sh does both)"
)


def openvdb() -> ModuleType:
    """The OpenVDB Python module, imported once; raises EnvironmentProblem with a fix.

    Loaded late, on first use: OpenVDB comes from the OS, not from the package's dependencies,
    under one of two module names, and a missing or mismatched one must be told with its fix
    when a grid is first needed, not as an ImportError when vdbmold is imported."""
    global _MODULE
    if _MODULE is not None:
        return _MODULE
    try:
        import openvdb as mod  # OpenVDB >= 12
    except ImportError:
        try:
            import pyopenvdb as mod  # OpenVDB <= 11 (Debian 12: 10.0.1)
        except ImportError as exc:
            raise EnvironmentProblem(f"OpenVDB for Python is not importable ({exc}); {_FIX}") from None
    version = tuple(getattr(mod, "LIBRARY_VERSION", (0, 0, 0)))
    if version < (12, 0, 0) and int(np.__version__.split(".")[0]) >= 2:
        raise EnvironmentProblem(
            f"OpenVDB {'.'.join(map(str, version))} is built for numpy 1.x but numpy "
            f"{np.__version__} is installed, which crashes it; run: pip install 'numpy<2'"
        )
    _MODULE = mod
    return mod


def library_version() -> str:
    return ".".join(str(v) for v in openvdb().LIBRARY_VERSION)


def _transform(grid: Grid):
    """OpenVDB transform of `grid`: index (0,0,0) at grid.origin (row-vector matrix)."""
    vdb = openvdb()
    h = grid.voxel_size
    m = np.eye(4)
    m[:3, :3] *= h
    m[3, :3] = grid.origin
    return vdb.createLinearTransform(m.tolist())


def mesh_to_level_set(vertices: np.ndarray, faces: np.ndarray, grid: Grid, half_width: float) -> np.ndarray:
    """Narrow-band signed distance of a triangle mesh, as a dense array on `grid`.

    Parameters
    ----------
    vertices : (n, 3) float, mm
    faces : (m, 3) int
    grid : Grid
    half_width : float, voxels

    Returns
    -------
    (nx, ny, nz) float32, mm. Inside the band, the distance to the closest triangle (exact);
    outside it, +-half_width * voxel_size. The sign is OpenVDB's and is only meaningful for a
    closed mesh; the magnitude is right for any mesh.
    """
    vdb = openvdb()
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError("mesh_to_level_set needs (n, 3) vertices and (m, 3) faces")
    if len(faces) == 0:
        raise InputError("mesh_to_level_set needs at least one triangle")
    # Points go in index space (voxel units) so the level set is built on our grid exactly;
    # distances come back in voxels and are scaled to mm.
    # pyopenvdb reads the buffers as C-ordered whatever their strides: copy to C order
    # (a Fortran-ordered array silently gives a wrong level set).
    pts = np.ascontiguousarray((vertices - np.asarray(grid.origin)) / grid.voxel_size, dtype=np.float32)
    tris = np.ascontiguousarray(faces, dtype=np.int32)
    level_set = vdb.FloatGrid.createLevelSetFromPolygons(
        pts, triangles=tris, transform=vdb.createLinearTransform(1.0), halfWidth=float(half_width)
    )
    out = np.empty(grid.shape, dtype=np.float32)
    level_set.copyToArray(out, ijk=(0, 0, 0))
    out *= np.float32(grid.voxel_size)
    return out


def level_set_to_mesh(
    sdf: np.ndarray, grid: Grid, isovalue: float = 0.0, adaptivity: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of the `isovalue` level of a dense signed distance array (mm).

    Returns (vertices (n, 3) float64 mm, faces (m, 3) int64); quads are split in two.
    """
    vdb = openvdb()
    sdf = np.ascontiguousarray(sdf, dtype=np.float32)
    g = vdb.FloatGrid(background=float(np.abs(sdf).max()) + 1.0)
    g.copyFromArray(sdf, ijk=(0, 0, 0), tolerance=0.0)
    g.transform = _transform(grid)
    g.gridClass = vdb.GridClass.LEVEL_SET
    points, triangles, quads = g.convertToPolygons(isovalue=float(isovalue), adaptivity=float(adaptivity))
    quads = np.asarray(quads, dtype=np.int64).reshape(-1, 4)
    tris = np.concatenate(
        [np.asarray(triangles, dtype=np.int64).reshape(-1, 3), quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]
    )
    # OpenVDB emits faces wound clockwise seen from outside; flip to the usual CCW.
    return np.asarray(points, dtype=np.float64), tris[:, ::-1].copy()


def write_grids(path: str | Path, grids: Iterable[tuple]) -> None:
    """Write dense arrays as one ``.vdb`` file.

    grids : iterable of (name, array, kind) with kind "level_set" (float, background = the
    largest |value|), "float" (background 0) or "int" (stored as float, background 0).
    """
    vdb = openvdb()
    out = []
    for name, array, kind, grid in grids:
        array = np.ascontiguousarray(array, dtype=np.float32)
        if kind == "level_set":
            g = vdb.FloatGrid(background=float(np.abs(array).max()))
            g.gridClass = vdb.GridClass.LEVEL_SET
        else:
            g = vdb.FloatGrid(background=0.0)
            g.gridClass = vdb.GridClass.FOG_VOLUME if kind == "float" else vdb.GridClass.UNKNOWN
        g.copyFromArray(array, ijk=(0, 0, 0), tolerance=0.0)
        g.transform = _transform(grid)
        g.name = name
        g.prune()
        out.append(g)
    vdb.write(str(path), grids=out)
    _stamp_content_uuid(path)


# The .vdb header (io/Archive.cc, writeHeader): magic (int64), file format version (uint32),
# library major and minor version (uint32 each), has-grid-offsets flag (char), then the file's
# UUID as 36 ASCII characters, which OpenVDB draws at random for every file it writes.
_VDB_MAGIC = 0x56444220
_UUID_AT = 8 + 4 + 4 + 4 + 1
_UUID_LEN = 36


def _stamp_content_uuid(path) -> None:
    """Replace the random UUID of a .vdb file written by OpenVDB with one derived from the
    file's content, so that the same grids make the same bytes (OpenVDB uses the UUID to tell
    whether two files are the same: equal content, equal UUID, is what it means). A header
    that is not the expected one is left alone."""
    with open(path, "r+b") as f:
        data = bytearray(f.read())
        head = bytes(data[_UUID_AT : _UUID_AT + _UUID_LEN])
        if (
            len(data) < _UUID_AT + _UUID_LEN
            or int.from_bytes(data[:8], "little") != _VDB_MAGIC
            or head.count(b"-") != 4
        ):
            return
        data[_UUID_AT : _UUID_AT + _UUID_LEN] = b"0" * _UUID_LEN
        digest = hashlib.sha256(data).digest()
        stamp = str(uuid.UUID(bytes=digest[:16], version=4)).encode()  # the random UUID's format
        f.seek(_UUID_AT)
        f.write(stamp)


def read_grid(path: str | Path, name: str) -> tuple[np.ndarray, Grid]:
    """Read one grid back as (dense float32 array, Grid)."""
    vdb = openvdb()
    g = vdb.read(str(path), name)
    lo, hi = g.evalActiveVoxelBoundingBox()
    h = g.transform.voxelSize()[0]
    origin = g.transform.indexToWorld((0, 0, 0))
    shape = tuple(int(hi[a] + 1) for a in range(3))
    arr = np.empty(shape, dtype=np.float32)
    g.copyToArray(arr, ijk=(0, 0, 0))
    return arr, Grid(float(h), tuple(float(o) for o in origin), shape)
