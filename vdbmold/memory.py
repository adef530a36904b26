"""How much memory a design will take, before any grid is allocated; the --max-memory check.

The pipeline's memory grows with the voxel count N: every stage keeps whole-grid arrays in the
design state (phi_M, phi_H, the escape fields, the cut flags, ...) and works with more of its
own. The estimate of a run's peak resident memory is

    base + triangles x MEMORY_BYTES_PER_TRIANGLE
         + max over the stages s that run of  N x (sum of the bytes per voxel the stages up to s
                                                    keep  +  the working bytes per voxel of s)

where what a stage keeps is counted from the dtypes of its arrays (KEPT: one byte a bool or an
int8, four a float32 or an int32), less what the pipeline frees or packs before the parts stage,
once no later stage reads it as an array (FREED_BEFORE_PARTS, PACKED_BEFORE_PARTS), and its
working bytes were measured (config.MEMORY_WORKING_BYTES_PER_VOXEL: tools/bench.py --memory,
docs/memory.md): the stage's peak RSS above the fixed part over the voxel count, less what is
kept, on knot_tube.obj at 150 mm, 0.75 to 0.35 mm. The parts stage (vdbmold/parts) has a measured
figure per analysis voxel and one per voxel of the fabrication grid
(config.MEMORY_PARTS_FAB_BYTES_PER_VOXEL); a refined design's escape stage and parts stage take
more per analysis voxel (config.MEMORY_REFINE_BYTES_PER_VOXEL). Memory is in MB of 2^20 bytes, as
peak_memory_mb.

A run whose estimate exceeds --max-memory (default config.MAX_MEMORY_SHARE of the machine's
physical memory, or of the container's limit when lower) stops before any grid-sized array exists,
with the voxel size that would fit: the estimate scales with N, about 1 / voxel^3.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import math
import os
import resource
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vdbmold import config
from vdbmold.errors import InputError
from vdbmold.grid import grid_shape
from vdbmold.params import fab_voxel_size

MB = 2**20

#: Whole-grid arrays each stage adds to the design state, bytes per voxel (their dtypes).
KEPT = {
    "solid": {"object_sdf (float32)": 4},
    "hull": {"hull_sdf (float32)": 4, "omega (bool)": 1},
    "escape": {
        "escape.distance (float32)": 4,
        "escape.exit (int32)": 4,
        "escape.parent (int32)": 4,
        "escape.side (int8)": 1,
        "parting_cuts (3 bool)": 3,
    },
    "cuts": {"loop_test_cuts (3 bool)": 3},
    "release": {"sides (int8)": 1, "cuts (3 bool)": 3, "cut_tags (3 int8)": 3, "membrane_cuts (3 bool)": 3},
}

#: What the pipeline frees before the parts stage (pipeline.FREE_BEFORE_PARTS), bytes per voxel:
#: no later stage and no file of the design folder reads it.
FREED_BEFORE_PARTS = {
    "omega (bool)": 1,
    "escape.exit (int32)": 4,
    "escape.parent (int32)": 4,
    "parting_cuts (3 bool)": 3,
    "loop_test_cuts (3 bool)": 3,
}

#: What the pipeline packs before the parts stage (pipeline.PACK_BEFORE_PARTS, Packed), bytes per
#: voxel: read by the design folder's files alone. A packed array keeps a bit per voxel and its
#: nonzero values: escape.distance is nonzero in Omega (a third of the knot's grid), counted here
#: as half of the grid; the flags are nonzero on the cut surfaces only.
PACKED_BEFORE_PARTS = {
    "escape.distance (float32)": 4 - (0.125 + 2),
    "escape.side (int8)": 1 - 0.125,
    "cuts (3 bool)": 3 - 0.375,
    "cut_tags (3 int8)": 3 - 0.375,
    "membrane_cuts (3 bool)": 3 - 0.375,
}


def physical_memory_mb() -> float | None:
    """The memory this process may use, MB: the machine's physical memory, or the container's
    limit (cgroup v2 memory.max, v1 memory.limit_in_bytes) when that is lower; None if unknown."""
    total = None
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / MB
    except (ValueError, OSError, AttributeError):
        try:
            for line in Path("/proc/meminfo").read_text().splitlines():
                if line.startswith("MemTotal:"):
                    total = int(line.split()[1]) / 1024
        except OSError:
            pass
    for f in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(f).read_text().strip()
        except OSError:
            continue
        if text.isdigit() and int(text) < 2**60:
            limit = int(text) / MB
            total = limit if total is None else min(total, limit)
    return total


def limit_mb(max_memory: float | None) -> tuple[float, str]:
    """(limit MB, where it comes from) for the parameter max_memory (MB, or None: the default)."""
    if max_memory is not None:
        return float(max_memory), "--max-memory"
    phys = physical_memory_mb()
    if phys is None:
        return math.inf, "no limit (the machine's memory is unknown)"
    return config.MAX_MEMORY_SHARE * phys, f"{config.MAX_MEMORY_SHARE:.0%} of {phys / 1024:.1f} GB of memory"


def stage_bytes_per_voxel(params: dict, voxel_size: float, stages: Sequence[str]) -> dict:
    """{stage: peak bytes per (analysis) voxel above the fixed part} of the stages that run
    (`stages`: their names in pipeline order, pipeline.STAGE_NAMES or some of them; the parts
    only with params["parts"])."""
    working = config.MEMORY_WORKING_BYTES_PER_VOXEL
    refined = int(params.get("refine") or 1) > 1
    out = {}
    kept = 0.0
    for stage in stages:
        if stage == "parts":
            if not params.get("parts", True):
                continue
            kept -= sum(FREED_BEFORE_PARTS.values()) + sum(PACKED_BEFORE_PARTS.values())
            # the fabrication stage works on the analysis lattice (the pieces, the checks) and on the
            # fabrication grid: (h / h_fab)^3 of its voxels per analysis voxel
            fab = fab_voxel_size(params, voxel_size)
            out[stage] = kept + working[stage] + config.MEMORY_PARTS_FAB_BYTES_PER_VOXEL * (voxel_size / fab) ** 3
        else:
            kept += sum(KEPT.get(stage, {}).values())
            out[stage] = kept + working.get(stage, 0.0)
        if refined:
            out[stage] += config.MEMORY_REFINE_BYTES_PER_VOXEL.get(stage, 0.0)
    return out


def estimate(shape: Sequence[int], voxel_size: float, triangles: int, params: dict, stages: Sequence[str]) -> dict:
    """The estimated peak memory (MB) of a design on a grid of `shape` from an input of `triangles`:
    the peak, its stage, the fixed part (not grid-sized) and each stage's peak."""
    n = math.prod(int(x) for x in shape)
    base = config.MEMORY_BASE_MB + triangles * config.MEMORY_BYTES_PER_TRIANGLE / MB
    fixed = {}
    per_stage = {}
    for s, b in stage_bytes_per_voxel(params, voxel_size, stages).items():
        fixed[s] = base + (config.MEMORY_PARTS_BASE_MB if s == "parts" else 0.0)
        per_stage[s] = (b, fixed[s] + b * n / MB)
    if not per_stage:
        fixed["load"], per_stage["load"] = base, (0.0, base)
    peak = max(per_stage, key=lambda s: per_stage[s][1])
    return {
        "peak_mb": round(per_stage[peak][1], 1),
        "peak_stage": peak,
        "voxels": n,
        "bytes_per_voxel": round(per_stage[peak][0], 1),
        "fixed_mb": round(fixed[peak], 1),
        "stages_mb": {s: round(v[1], 1) for s, v in per_stage.items()},
    }


def fitting_voxel_size(
    extent: np.ndarray, voxel_size: float, triangles: int, params: dict, limit: float, stages: Sequence[str]
) -> float | None:
    """The smallest voxel size (two significant digits, rounded up) at which the estimate fits
    `limit` MB on a box of `extent` (3,) mm; None when even a coarse grid does not fit."""
    est = estimate(grid_shape(extent, voxel_size), voxel_size, triangles, params, stages)
    grid_part = est["peak_mb"] - est["fixed_mb"]  # the peak stage's grid-sized MB
    room = limit - est["fixed_mb"]
    if room <= 0 or grid_part <= 0:
        return None
    # the grid-sized part scales with N ~ 1 / v^3; step up from that guess until it fits
    v = voxel_size * (grid_part / room) ** (1 / 3)
    for _ in range(400):
        v = _round_up(v)
        if estimate(grid_shape(extent, v), v, triangles, params, stages)["peak_mb"] <= limit:
            return v
        v *= 1.01
    return None


def _round_up(v: float) -> float:
    """v rounded up to two significant digits."""
    e = math.floor(math.log10(v)) - 1
    return float(f"{math.ceil(v / 10**e - 1e-9) * 10**e:.{max(0, -e)}f}")


def check(
    est: dict, extent: np.ndarray, voxel_size: float, triangles: int, params: dict, stages: Sequence[str]
) -> tuple:
    """Refuse (InputError) a design whose estimate exceeds its memory limit. Returns (limit MB,
    where the limit comes from)."""
    limit, source = limit_mb(params.get("max_memory"))
    if est["peak_mb"] <= limit:
        return limit, source
    fit = fitting_voxel_size(extent, voxel_size, triangles, params, limit, stages)
    shape = grid_shape(extent, voxel_size)
    advice = (
        f"use --voxel-size {fit:.2g} or larger, or raise --max-memory"
        if fit is not None
        else f"even a coarse grid needs more than the {_fmt_mb(est['fixed_mb'])} that do not depend on it; "
        "raise --max-memory"
    )
    n = est["voxels"]
    count = f"{n / 1e6:.1f} M voxels" if n >= 1e5 else f"{n} voxels"
    raise InputError(
        f"a {voxel_size:.3g} mm voxel gives a {shape[0]}x{shape[1]}x{shape[2]} grid ({count}) needing about "
        f"{_fmt_mb(est['peak_mb'])} at its peak ({est['peak_stage']} stage), more than the {_fmt_mb(limit)} "
        f"allowed ({source}); {advice}"
    )


def _fmt_mb(mb: float) -> str:
    return f"{mb / 1024:.1f} GB" if mb >= 1024 else f"{mb:.0f} MB"


def peak_memory_mb() -> float:
    """Peak resident memory of this process so far, MB (the one measure design.json, the batch
    table and the benchmark report). Linux counts it from the last `reset_peak`."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _status_mb(key: str) -> float:
    """A memory figure of /proc/self/status (VmRSS, VmHWM), MB; NaN where there is none."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def resident_mb() -> float:
    """This process's resident memory now, MB (Linux VmRSS; NaN elsewhere)."""
    return _status_mb("VmRSS")


def window_peak_mb() -> float:
    """This process's peak resident memory since the last `reset_peak`, MB (Linux VmHWM; NaN
    elsewhere): a stage's own peak, when its start reset it."""
    return _status_mb("VmHWM")


def reset_peak() -> None:
    """Start a new peak-memory window (Linux: writing 5 to /proc/self/clear_refs resets VmHWM,
    and the peak getrusage reports with it)."""
    with contextlib.suppress(OSError), open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def return_freed() -> None:
    """Hand the memory of freed arrays back to the system before a stage that peaks: collect
    unreachable cycles, then ask glibc's allocator to give back the free pages it keeps
    (malloc_trim; arrays below its mmap threshold live in its heaps and stay resident after
    they are freed). On the knot at 0.5 mm, after the analysis: 1561 -> 1357 MB in 0.02 s.
    Nothing where the C library is not glibc."""
    gc.collect()
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").malloc_trim(0)


class Packed:
    """A whole-grid array kept in a fraction of its bytes while no stage reads it (the parts
    stage's peak), for the design folder's files: a bit per voxel, set where the value is not
    zero, and the nonzero values in order. Lossless bit for bit (a value counts as zero only
    when all its bytes are, so -0.0 is kept). np.asarray(packed) makes the array again (read-only),
    as every function that takes an array does; on the knot at 0.5 mm the escape distances
    (nonzero in Omega) take 57 MB instead of 166, the cut flags 5 MB instead of 41 each."""

    __slots__ = ("_bits", "_values", "dtype", "shape")

    def __init__(self, array: np.ndarray) -> None:
        a = np.ascontiguousarray(array)
        self.shape, self.dtype = a.shape, a.dtype
        flat = a.reshape(-1)
        if a.dtype.itemsize in (1, 2, 4, 8):
            nonzero = flat.view(np.dtype(f"u{a.dtype.itemsize}")) != 0
        else:
            nonzero = flat.view(np.uint8).reshape(len(flat), -1).any(axis=1)
        self._bits = np.packbits(nonzero)
        self._values = flat[nonzero]

    @classmethod
    def of(cls, value: object) -> object:
        """`value` packed: an array, or a tuple or list of arrays (the three axes' cut flags)."""
        if isinstance(value, (tuple, list)):
            return tuple(cls.of(v) for v in value)
        return value if isinstance(value, cls) or not isinstance(value, np.ndarray) else cls(value)

    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def nbytes(self) -> int:
        """Bytes it keeps (not the array's)."""
        return int(self._bits.nbytes + self._values.nbytes)

    def __array__(self, dtype=None, copy=None):
        out = np.zeros(self.size, dtype=self.dtype)
        out[np.unpackbits(self._bits, count=self.size).view(bool)] = self._values
        out = out.reshape(self.shape)
        out.setflags(write=False)
        return out if dtype is None else out.astype(dtype, copy=False)

    def __repr__(self) -> str:
        return f"Packed({self.dtype}, {self.shape}, {self.nbytes / MB:.1f} MB)"
