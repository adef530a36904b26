"""The ambiguous faces and cells of a sign pattern on a voxel grid (checkerboard faces, cells
with two opposite corners unlike the other six), the voxels at their corners, and a field kept
apart across them (parts/fields.ambiguous_corners, parts/fields.separate)."""

import numpy as np
from numba import njit, prange

from vdbmold.config import NUMBA, NUMBA_PARALLEL


@njit(**NUMBA)
def _face_flag(a0, b, c, d):
    """A checkerboard face: its diagonals alike and unlike each other (a0, d one diagonal)."""
    return a0 == d and b == c and a0 != b


@njit(**NUMBA)
def _ambiguity_flags(s, i, j, k):
    """Bits of the faces and the cell whose lower corner is voxel (i, j, k) of the sign pattern
    s < 0: bit a for the face normal to axis a (a checkerboard), bit 3 for the 2x2x2 cell (two
    opposite corners unlike the other six)."""
    nx, ny, nz = s.shape
    a0 = s[i, j, k] < 0
    if i + 1 < nx and j + 1 < ny and k + 1 < nz:
        c100, c010, c001 = s[i + 1, j, k] < 0, s[i, j + 1, k] < 0, s[i, j, k + 1] < 0
        c110, c101 = s[i + 1, j + 1, k] < 0, s[i + 1, j, k + 1] < 0
        c011, c111 = s[i, j + 1, k + 1] < 0, s[i + 1, j + 1, k + 1] < 0
        cnt = a0 + c100 + c010 + c001 + c110 + c101 + c011 + c111
        if cnt == 0 or cnt == 8:
            return 0  # (most cells)
        out = 0
        if _face_flag(a0, c010, c001, c011):
            out |= 1
        if _face_flag(a0, c100, c001, c101):
            out |= 2
        if _face_flag(a0, c100, c010, c110):
            out |= 4
        if cnt == 2 or cnt == 6:
            w = cnt == 2  # the four diagonals, (0, dj, dk) to (1, 1 - dj, 1 - dk), both `w`
            if (
                (a0 == w and c111 == w)
                or (c001 == w and c110 == w)
                or (c010 == w and c101 == w)
                or (c011 == w and c100 == w)
            ):
                out |= 8
        return out
    out = 0  # a face in the grid's last layers, without its cell
    if j + 1 < ny and k + 1 < nz and _face_flag(a0, s[i, j + 1, k] < 0, s[i, j, k + 1] < 0, s[i, j + 1, k + 1] < 0):
        out |= 1
    if i + 1 < nx and k + 1 < nz and _face_flag(a0, s[i + 1, j, k] < 0, s[i, j, k + 1] < 0, s[i + 1, j, k + 1] < 0):
        out |= 2
    if i + 1 < nx and j + 1 < ny and _face_flag(a0, s[i + 1, j, k] < 0, s[i, j + 1, k] < 0, s[i + 1, j + 1, k] < 0):
        out |= 4
    return out


@njit(**NUMBA)
def _ambiguity_bits(s):
    """_ambiguity_flags of every voxel (uint8) of the sign pattern s < 0 (s a field, or int8 -1
    where a mask is set: no mask of the field is made): the cells whose eight corners agree
    (most) are told apart on rows of the grid and skipped; the grid's last layers (faces without
    a cell) take the general test."""
    nx, ny, nz = s.shape
    flags = np.zeros((nx, ny, nz), dtype=np.uint8)
    for i in range(nx):
        for j in range(ny):
            if i + 1 < nx and j + 1 < ny:
                r00, r10, r01, r11 = s[i, j], s[i + 1, j], s[i, j + 1], s[i + 1, j + 1]
                for k in range(nz - 1):
                    cnt = (
                        np.uint8(r00[k] < 0)
                        + np.uint8(r10[k] < 0)
                        + np.uint8(r01[k] < 0)
                        + np.uint8(r11[k] < 0)
                        + np.uint8(r00[k + 1] < 0)
                        + np.uint8(r10[k + 1] < 0)
                        + np.uint8(r01[k + 1] < 0)
                        + np.uint8(r11[k + 1] < 0)
                    )
                    if cnt != 0 and cnt != 8:
                        flags[i, j, k] = _ambiguity_flags(s, i, j, k)
                flags[i, j, nz - 1] = _ambiguity_flags(s, i, j, nz - 1)
            else:
                for k in range(nz):
                    flags[i, j, k] = _ambiguity_flags(s, i, j, k)
    return flags


@njit(**NUMBA)
def _marked(flags, i, j, k):
    """Whether voxel (i, j, k) is a corner of an ambiguous face or cell (the bits of the eight
    faces and cells with a lower corner at (i, j, k) - (di, dj, dk)): a face normal to x holds it
    when it lies in the face's plane (di = 0)."""
    for di in range(2):
        a = i - di
        if a < 0:
            continue
        for dj in range(2):
            b = j - dj
            if b < 0:
                continue
            for dk in range(2):
                c = k - dk
                if c < 0:
                    continue
                f = flags[a, b, c]
                if f != 0 and ((f & 1 and di == 0) or (f & 2 and dj == 0) or (f & 4 and dk == 0) or f & 8):
                    return True
    return False


@njit(**NUMBA)
def _marked_row(flags, i, j, row):
    """_marked for every voxel of row (i, j) into `row` (bool, nz): the voxels whose lower
    neighbours' four flag rows are all zero at k and k - 1 (most) are skipped without the test.
    Returns how many are marked."""
    nx, ny, nz = flags.shape
    zero = np.uint8(0)
    r00 = flags[i, j]
    r10 = flags[i - 1, j] if i > 0 else r00
    r01 = flags[i, j - 1] if j > 0 else r00
    r11 = flags[i - 1, j - 1] if i > 0 and j > 0 else r00
    n = 0
    before = zero
    for k in range(nz):
        here = r00[k] | r10[k] | r01[k] | r11[k]
        if here == zero and before == zero:
            row[k] = False
        else:
            row[k] = _marked(flags, i, j, k)
            if row[k]:
                n += 1
        before = here
    return n


@njit(**NUMBA_PARALLEL)
def ambiguity_marks(s: np.ndarray) -> np.ndarray:
    """The voxels at the corners of the ambiguous faces and cells of a sign pattern (True:
    negative), as fields.ambiguous_corners defines them: (nx, ny, nz) bool. Two passes (the bits
    of each voxel's faces and cell, then each voxel gathers those it is a corner of): two bytes a
    voxel besides the output."""
    nx, ny, nz = s.shape
    flags = _ambiguity_bits(np.where(s, np.int8(-1), np.int8(1)))
    mark = np.empty((nx, ny, nz), dtype=np.bool_)
    for i in prange(nx):
        for j in range(ny):
            _marked_row(flags, i, j, mark[i, j])
    return mark


@njit(**NUMBA)
def separate_field(F: np.ndarray, inside: float, outside: float) -> int:
    """fields.separate in place: at the corners of F's ambiguous faces and cells (F < 0 the
    negative voxels), F becomes `inside` where negative and `outside` where not. Returns the
    number of voxels set."""
    nx, ny, nz = F.shape
    flags = _ambiguity_bits(F)  # (of F < 0, without that mask: the doubled fields are the parts' largest)
    count = 0
    rows = np.empty((nx, nz), dtype=np.bool_)  # a row buffer per slab
    for i in range(nx):
        row = rows[i]
        for j in range(ny):
            n = _marked_row(flags, i, j, row)
            if n > 0:
                for k in range(nz):
                    if row[k]:
                        F[i, j, k] = inside if F[i, j, k] < 0 else outside
                count += n
    return count
