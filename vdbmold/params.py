"""Validation of design parameters, before any work starts."""

from __future__ import annotations

import math

import numpy as np

from vdbmold import config
from vdbmold.errors import InputError


def _num(params, name, lo=None, hi=None, lo_open=False, hi_open=False, integer=False):
    v = params[name]
    if v is None:
        return
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{name.replace('_', '-')} must be a number, got {v!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{name.replace('_', '-')} must be finite, got {v}")
    if integer and x != int(x):
        raise InputError(f"{name.replace('_', '-')} must be a whole number, got {v}")
    ok = True
    if lo is not None:
        ok &= x > lo if lo_open else x >= lo
    if hi is not None:
        ok &= x < hi if hi_open else x <= hi
    if not ok:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        rng = f"{lb}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{rb}"
        raise InputError(f"{name.replace('_', '-')} must be in {rng}, got {v}")
    params[name] = int(x) if integer else x


def validate(params: dict) -> dict:
    """Defaults filled in, types normalised, ranges checked; returns a new dict."""
    unknown = set(params) - set(config.DEFAULTS)
    if unknown:
        raise InputError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
    p = dict(config.DEFAULTS)
    p.update({k: v for k, v in params.items() if v is not None or k in ("voxel_size", "fab_voxel_size")})
    _num(p, "silicone_thickness", 0, lo_open=True)
    _num(p, "shell_thickness", 0, lo_open=True)
    _num(p, "voxel_size", 0, lo_open=True)
    _num(p, "resolution", 8, 2000, integer=True)
    _num(p, "epsilon", 0, lo_open=True)
    _num(p, "seam_zone", 0, 0.5, hi_open=True)
    _num(p, "directions", 2, 100000, integer=True)
    _num(p, "tilt_deg", 0, 45)
    _num(p, "max_invented", 0, 1)
    _num(p, "debris", 0, 1, hi_open=True)
    _num(p, "samples", 100, 10**7, integer=True)
    _num(p, "smoothing_iterations", 0, 1000, integer=True)
    _num(p, "refine", 1, config.REFINE_MAX, integer=True)
    _num(p, "fab_voxel_size", 0, lo_open=True)
    _num(p, "membrane_wall", 0.2, 20)
    _num(p, "registration_amplitude", 0, 20)
    _num(p, "registration_feature", 1, 1000)
    _num(p, "seed", 0, 2**32 - 1, integer=True)
    _num(p, "pour_diameter", 1, 50)
    _num(p, "vent_diameter", 0.5, 20)
    _num(p, "bolt_diameter", 1, 30)
    _num(p, "flange_width", 0, 200)
    _num(p, "plate_thickness", 0.5, 50)
    _num(p, "silicone_density", 0.1, 10)
    _num(p, "resin_density", 0.1, 10)
    if p["max_memory"] is not None:
        from vdbmold.memory import parse_memory

        p["max_memory"] = parse_memory(p["max_memory"])
    for name in ("membranes", "parts", "registration"):
        if not isinstance(p[name], (bool, np.bool_)):
            raise InputError(f"{name} must be true or false, got {p[name]!r}")
        p[name] = bool(p[name])
    if p["flange_width"] and p["flange_width"] < 2 * p["bolt_diameter"] + 2:
        raise InputError(
            f"flange-width must be at least twice the bolt diameter plus 2 mm "
            f"({2 * p['bolt_diameter'] + 2:g} mm for {p['bolt_diameter']:g} mm bolts), "
            f"got {p['flange_width']:g}"
        )
    for name, allowed in config.CHOICES.items():
        if p[name] not in allowed:
            raise InputError(f"--{name.replace('_', '-')} must be one of {', '.join(allowed)}, got '{p[name]}'")
    return p


def fab_voxel_size(params: dict, voxel_size: float) -> float:
    """The fabrication grid's voxel (mm): fab_voxel_size when given, else the largest whole
    multiple of the analysis voxel not above config.FAB_VOXEL_MAX (the analysis voxel itself above
    half of that: 0.75 mm stays 0.75, 0.5 mm makes 1 mm, 0.35 mm makes 0.7 mm)."""
    v = params.get("fab_voxel_size")
    if v:
        return float(v)
    h = float(voxel_size)
    return h * max(1, int(np.floor(config.FAB_VOXEL_MAX / h + 1e-9)))
