"""The design parameters, each defined once, and their validation.

`PARAMETERS` is the table: per parameter its name, type, default, unit, range, help text and
group. Everything else is made from it, so that adding a parameter is one entry here:

- the options of `vdbmold design`, `compare` and `batch` (and `info`'s subset): `add_options`;
- the names a ``--config`` file (TOML, or a design.json) may give: `names`;
- the validation of every value, from the command line, a file or the Python API: `validate`;
- design.json's ``parameters`` (every effective value) and the report's parameter table, which
  reads the unit and help text with `describe`.

A name is the Python identifier (``silicone_thickness``); the option and the file key may use
dashes (``--silicone-thickness``, ``silicone-thickness = 12``). Lengths are in mm.
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass

import numpy as np

from vdbmold import config
from vdbmold.errors import InputError


@dataclass(frozen=True)
class Param:
    """One design parameter.

    kind : "float", "int", "bool", "choice", "memory" (a size such as 8GB, kept in MB), "ratio"
        (two positive numbers A:B, such as a mix ratio by weight, kept as [A, B]), "bed" (three
        lengths WxDxH, such as 250x210x220, kept as a tuple of three floats) or "path" (a file
        name, kept as a string)
    optional : None is a value of its own (not set), not "the default"
    negate : a switch that is on by default; its option is ``--no-NAME``
    exclusive : options with the same tag exclude each other on the command line, and one of
        them given there overrides all of them from a --config file
    commands : the commands that take it as an option ("design" stands for design, compare and
        batch; "info" also); empty: a --config file and the Python API only
    """

    name: str
    kind: str
    default: object
    help: str
    group: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple = ()
    metavar: str | None = None
    optional: bool = False
    negate: bool = False
    exclusive: str = ""
    commands: tuple = ("design",)

    @property
    def option(self) -> str:
        """The command-line option (``--silicone-thickness``, ``--no-membranes``)."""
        return "--" + ("no-" if self.negate else "") + self.name.replace("_", "-")

    @property
    def label(self) -> str:
        """The name as messages give it: the option (``--silicone-thickness``), or the name with
        dashes for a parameter that only a --config file sets (``tilt-deg``)."""
        return ("--" if self.commands else "") + self.name.replace("_", "-")


#: The groups of options, in the order `--help` and the report show them.
GROUPS = {
    "input": "the input",
    "grid": "the grid",
    "analysis": "the analysis (parting, escape, membranes)",
    "parts": "the parts (shells, silicone pieces, metamolds, pins)",
    "materials": "materials",
    "printer": "the printer (its bed, nozzle and fits) and the slicer",
}

# One row per parameter: kept as a table (rows of the same shape), not formatted an argument a line.
# fmt: off
P = Param
PARAMETERS: list[Param] = [
    # --- the input
    P("size", "float", None, "scale the input so that its longest side is this long", "input", "mm", lo=0,
      lo_open=True, metavar="MM", optional=True, exclusive="scale", commands=("design", "info")),
    P("units", "choice", None, "the input file's units (default: mm)", "input", choices=tuple(config.UNIT_SCALE),
      optional=True, exclusive="scale", commands=("design", "info")),
    P("max_invented", "float", 0.3, "refuse when more than this share of the solid's surface lies where no input "
      "triangle is (closed openings, a base never scanned)", "input", "of the surface", lo=0, hi=1, metavar="F",
      commands=("design", "info")),
    P("debris", "float", 0.01, "drop solid parts smaller than this share of the largest", "input",
      "of the largest part", lo=0, hi=1, hi_open=True, metavar="F", commands=("design", "info")),
    P("gaps", "choice", "refuse", "bodies of the input closer than --min-silicone (silicone too thin to cast and "
      "demold): refuse them, or fuse them (bridged there, they cast as one piece and will not move)", "input",
      choices=("refuse", "fuse"), commands=("design", "info")),
    # --- the grid
    P("voxel_size", "float", None, "voxel size h (overrides --resolution)", "grid", "mm", lo=0, lo_open=True,
      metavar="MM", optional=True, exclusive="grid", commands=("design", "info")),
    P("resolution", "int", 200, "voxels across the mold's longest side (unless --voxel-size is given)", "grid",
      "voxels", lo=8, hi=2000, metavar="N", exclusive="grid", commands=("design", "info")),
    P("refine", "int", 1, "multiresolution: decide the sides and the membranes on a grid this many times coarser, "
      f"then solve the parting surface again on this grid in a band round it (2-{config.REFINE_MAX}; 1: off)",
      "grid", "x", lo=1, hi=config.REFINE_MAX, metavar="N"),
    P("max_memory", "memory", None, "stop before any grid is allocated when the estimated peak memory exceeds this "
      "(e.g. 8GB, 8000MB, or a number of MB; default "
      f"{config.MAX_MEMORY_SHARE:.0%} of the machine's memory); the message gives the voxel size that fits",
      "grid", "MB", metavar="SIZE", optional=True, commands=("design", "info")),
    # --- the analysis
    P("silicone_thickness", "float", 15.0, "minimum silicone thickness r: the silicone's outer boundary, its "
      "interface with the shell, keeps at least r from the object everywhere", "analysis", "mm", lo=0, lo_open=True,
      metavar="MM"),
    P("shell_thickness", "float", 5.0, "rigid shell wall", "analysis", "mm", lo=0, lo_open=True, metavar="MM"),
    P("directions", "int", 256, "candidate parting and pouring directions on the sphere", "analysis", "directions",
      lo=2, hi=100000, metavar="K"),
    P("samples", "int", 20000, "surface samples for the visibility of parting directions", "analysis", "points",
      lo=100, hi=10**7, commands=()),
    P("hull_split", "choice", "region-grow", "how the outer boundary is split in two", "analysis",
      choices=("greedy", "region-grow", "normal+distance")),
    P("seam_zone", "float", 0.15, "no escape targets this close to the seam of the hull split", "analysis",
      "of the hull diagonal", lo=0, hi=0.5, hi_open=True, metavar="F"),
    P("epsilon", "float", 0.25, "escape cost density 1 / (d^2 + epsilon)", "analysis", "mm^2", lo=0, lo_open=True,
      metavar="MM2"),
    P("escape_bias", "choice", "none", "start escape paths at 0 or at the offset bias lambda_w", "analysis",
      choices=("none", "offset")),
    P("escape_solver", "choice", "fmm", "weighted fast marching or 26-neighbour Dijkstra", "analysis",
      choices=("fmm", "dijkstra")),
    P("membranes", "bool", True, "additional membranes (off: the parting cut alone, for comparison)", "analysis",
      negate=True),
    P("smoothing_iterations", "int", 10, "smoothing iterations of the cut mesh C", "analysis", "iterations", lo=0,
      hi=1000, metavar="N"),
    P("tilt_deg", "float", 10.0, "tilt alpha allowed while pouring (air-trap score)", "analysis", "deg", lo=0,
      hi=45, commands=()),
    # --- the parts
    P("parts", "bool", True, "the printable and castable parts (off: stop after the analysis)", "parts",
      negate=True),
    P("booleans", "choice", "auto", "exact (manifold3d, the input's own mesh), voxel (the object as its signed "
      "distance on the fabrication grid) or auto: exact where the input is a closed manifold and the result passes "
      "its checks", "parts", choices=("auto", "exact", "voxel")),
    P("fab_voxel_size", "float", None, "voxel of the fabrication grid: the shells' split, the flange, the plates "
      "(default: the largest whole multiple of the analysis voxel not above 1 mm)", "parts", "mm", lo=0,
      lo_open=True, metavar="MM", optional=True),
    P("membrane_wall", "float", 1.0, "thickness of the metamold walls that form the membrane slits", "parts", "mm",
      lo=0.2, hi=20, metavar="MM"),
    P("registration", "bool", True, "registration noise on the parting surface between the silicone pieces",
      "parts", negate=True),
    P("registration_amplitude", "float", 1.0, "height of the registration bumps", "parts", "mm", lo=0, hi=20,
      metavar="MM"),
    P("registration_feature", "float", 15.0, "spacing of the registration bumps", "parts", "mm", lo=1, hi=1000,
      metavar="MM"),
    P("seed", "int", 0, "seed of the registration noise", "parts", lo=0, hi=2**32 - 1, metavar="N"),
    P("pour_diameter", "float", 5.0, "resin and silicone pour holes", "parts", "mm", lo=1, hi=50, metavar="MM"),
    P("vent_diameter", "float", 1.5, "vents", "parts", "mm", lo=0.5, hi=20, metavar="MM"),
    P("bolt_diameter", "float", 4.0, "bolts through the shell flange (4: M4)", "parts", "mm", lo=1, hi=30,
      metavar="MM"),
    P("flange_width", "float", 14.0, "width of the flange the bolts go through", "parts", "mm", lo=0, hi=200,
      metavar="MM"),
    P("plate_thickness", "float", 3.0, "the material-saving metamolds' plate", "parts", "mm", lo=0.5, hi=50,
      metavar="MM"),
    P("min_silicone", "float", 1.5, "the thinnest silicone that can be cast and demolded: a piece's walls and lips "
      "thinner than this are reported, gaps between bodies thinner than this refused (--gaps)", "parts", "mm", lo=0,
      lo_open=True, hi=50, metavar="MM", commands=("design", "info")),
    # --- materials
    P("silicone_density", "float", 1.15, "for the silicone masses (platinum-cure mold silicones: 1.08-1.24)",
      "materials", "g/ml", lo=0.1, hi=10, metavar="G_ML"),
    P("resin_density", "float", 1.10, "for the resin mass (casting polyurethanes: about 1.05-1.15)", "materials",
      "g/ml", lo=0.1, hi=10, metavar="G_ML"),
    P("mix_ratio", "ratio", [1.0, 1.0], "the silicone's mix ratio of part A to part B by weight, as its datasheet "
      "gives it (1:1 and 10:1 are common)", "materials", "A:B by weight", metavar="A:B"),
    P("resin_mix_ratio", "ratio", [1.0, 1.0], "the resin's mix ratio of part A to part B by weight, as its "
      "datasheet gives it", "materials", "A:B by weight", metavar="A:B"),
    P("filament_density", "float", 1.24, "of the printed parts' filament (PLA 1.24, PETG 1.27), for their mass",
      "materials", "g/cm^3", lo=0.5, hi=3, metavar="G_CM3"),
    P("silicone_price", "float", None, "price of the silicone (parts A and B together), in your currency; with it "
      "the report gives the mold's cost", "materials", "per kg", lo=0, metavar="PRICE", optional=True),
    P("resin_price", "float", None, "price of the resin (parts A and B together), in your currency; with it the "
      "report gives each cast's cost", "materials", "per kg", lo=0, metavar="PRICE", optional=True),
    P("filament_price", "float", None, "price of the filament, in your currency; with it the report gives the "
      "printed parts' cost", "materials", "per kg", lo=0, metavar="PRICE", optional=True),
    P("shrinkage", "float", 0.0, "the cast material's linear shrinkage: the object (the cavity) and every part placed "
      "on it are scaled by 1/(1 - PCT/100), so that the cured cast has the size asked for", "materials", "%", lo=0,
      hi=20, hi_open=True, metavar="PCT"),
    # --- the printer
    P("bed", "bed", (250.0, 210.0, 220.0), "the printer's build volume, width x depth x height: every printed part "
      "must fit it as its 3MF lies", "printer", "mm", metavar="WxDxH"),
    P("nozzle", "float", 0.4, "the printer's nozzle diameter", "printer", "mm", lo=0, lo_open=True, hi=5,
      metavar="MM"),
    P("min_wall", "float", None, "the thinnest printed wall the printer makes: printed walls thinner than this are "
      "reported (default: two nozzle widths; not below the nozzle)", "printer", "mm", lo=0, lo_open=True, hi=50,
      metavar="MM", optional=True),
    P("clearance", "float", 0.2, "the gap of every rigid-to-rigid fit: bolts in their holes, alignment pins in their "
      "sockets, channel pins in their holes (a radial gap)", "printer", "mm", lo=0, lo_open=True, hi=2, metavar="MM"),
    P("slice", "bool", False, "slice every printed part with the slicer for its print time and filament (without a "
      "working slicer: an estimate, marked as such)", "printer"),
    P("slicer", "path", None, "the slicer's program (PrusaSlicer's command line; default: prusa-slicer on the PATH, "
      "tools/install_prusaslicer.sh installs it)", "printer", metavar="PATH", optional=True),
]
del P
# fmt: on


def table() -> dict[str, Param]:
    """{name: Param}, in the table's order."""
    return {p.name: p for p in PARAMETERS}


def defaults() -> dict:
    """{name: default} of every parameter."""
    return {p.name: p.default for p in PARAMETERS}


def names() -> list[str]:
    """Every parameter's name, in the table's order."""
    return [p.name for p in PARAMETERS]


def describe(name: str) -> tuple[str, str]:
    """(unit, help text) of a parameter, ("", "") for a name the table does not have (a
    design.json written by another version)."""
    p = table().get(name)
    return (p.unit, p.help) if p is not None else ("", "")


# --- validation ------------------------------------------------------------------------------


def validate(params: dict) -> dict:
    """Every parameter's value: the defaults filled in, types normalised, ranges checked.
    Returns a new dict in the table's order; raises InputError naming the parameter."""
    spec = table()
    unknown = set(params) - set(spec)
    if unknown:
        raise InputError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
    out = {}
    for name, p in spec.items():
        v = params.get(name)
        if v is None and not (p.optional and name in params):
            v = p.default
        out[name] = None if v is None else _value(p, v)
    _check_together(out)
    return out


def _value(p: Param, v):
    if p.kind in ("float", "int"):
        return _number(p, v)
    if p.kind == "bool":
        if not isinstance(v, (bool, np.bool_)):
            raise InputError(f"{p.label} must be true or false, got {v!r}")
        return bool(v)
    if p.kind == "choice":
        if v not in p.choices:
            raise InputError(f"{p.label} must be one of {', '.join(p.choices)}, got '{v}'")
        return v
    if p.kind == "memory":
        return parse_memory(v)
    if p.kind == "ratio":
        return parse_ratio(v, p.label)
    if p.kind == "bed":
        return parse_bed(v, p.label)
    if p.kind == "path":
        if not isinstance(v, str) or not v.strip():
            raise InputError(f"{p.label} must be a file name, got {v!r}")
        return v
    raise InputError(f"{p.label}: unknown parameter kind {p.kind!r}")


def _number(p: Param, v) -> float | int:
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise InputError(f"{p.label} must be a number, got {v!r}") from None
    if not math.isfinite(x):
        raise InputError(f"{p.label} must be finite, got {v}")
    if p.kind == "int" and x != int(x):
        raise InputError(f"{p.label} must be a whole number, got {v}")
    ok = True
    if p.lo is not None:
        ok &= x > p.lo if p.lo_open else x >= p.lo
    if p.hi is not None:
        ok &= x < p.hi if p.hi_open else x <= p.hi
    if not ok:
        lb = "(" if p.lo_open else "["
        rb = ")" if p.hi_open else "]"
        rng = f"{lb}{'-inf' if p.lo is None else p.lo}, {'inf' if p.hi is None else p.hi}{rb}"
        raise InputError(f"{p.label} must be in {rng}, got {v}")
    return int(x) if p.kind == "int" else x


def _check_together(p: dict) -> None:
    """The constraints between parameters."""
    if p["size"] is not None and p["units"] is not None:
        raise InputError("give --size or --units, not both")
    if p["flange_width"] and p["flange_width"] < 2 * p["bolt_diameter"] + 2:
        raise InputError(
            f"flange-width must be at least twice the bolt diameter plus 2 mm "
            f"({2 * p['bolt_diameter'] + 2:g} mm for {p['bolt_diameter']:g} mm bolts), "
            f"got {p['flange_width']:g}"
        )
    least = 2 * p["shell_thickness"] + config.JOINT_TONGUE_MM + p["clearance"]
    if min(p["bed"]) < least:
        raise InputError(
            f"--bed {' x '.join(f'{x:g}' for x in p['bed'])} mm: no printed part can be cut into pieces that fit it "
            f"(a piece holds at least the flange, two {p['shell_thickness']:g} mm walls, and a "
            f"{config.JOINT_TONGUE_MM:g} mm tongue); the smallest bed that would do is {least:g} mm on every side"
        )
    if p["min_wall"] is not None and p["min_wall"] < p["nozzle"]:
        raise InputError(
            f"--min-wall ({p['min_wall']:g} mm) is below the nozzle width ({p['nozzle']:g} mm): no printer makes a "
            f"wall thinner than its nozzle; give --min-wall {2 * p['nozzle']:g} (two nozzle widths) or a finer --nozzle"
        )


def min_wall(p: dict) -> float:
    """The thinnest printed wall (mm) of the parameters `p`: min_wall, else two nozzle widths."""
    return float(p["min_wall"]) if p.get("min_wall") is not None else 2.0 * float(p["nozzle"])


def cavity_scale(p: dict) -> float:
    """The factor the object (the cavity) is scaled by for the cast's shrinkage: 1/(1 - PCT/100)."""
    return 1.0 / (1.0 - float(p["shrinkage"]) / 100.0)


def parse_bed(value: object, label: str = "--bed") -> tuple[float, float, float]:
    """A build volume (mm): "250x210x220" (x or X or *, spaces allowed) or three numbers (a
    design.json's list). Raises InputError for anything else, or a side that is not positive."""
    what = f"{label} must be the bed's width x depth x height in mm, such as 250x210x220"
    if isinstance(value, str):
        sides = re.split(r"\s*[xX*]\s*", value.strip())
    elif isinstance(value, (list, tuple, np.ndarray)):
        sides = list(value)
    else:
        raise InputError(f"{what}, got {value!r}")
    if len(sides) != 3 or any(isinstance(x, bool) for x in sides):
        raise InputError(f"{what}, got {value!r}")
    try:
        out = tuple(float(x) for x in sides)
    except (TypeError, ValueError):
        raise InputError(f"{what}, got {value!r}") from None
    if not all(math.isfinite(x) and x > 0 for x in out):
        raise InputError(f"{label}: every side of the bed must be a positive length in mm, got {value!r}")
    return out


def parse_ratio(value: object, label: str = "--mix-ratio") -> list[float]:
    """A ratio of two positive numbers as [A, B]: "A:B" (also "A/B" or "A B"), or two numbers
    (a list, as design.json keeps it). Raises InputError naming `label` for anything else."""
    what = f"{label} must be two positive numbers A:B (by weight, e.g. 1:1 or 10:1)"
    if isinstance(value, str):
        items = [x for x in re.split(r"\s*[:/ ]\s*", value.strip()) if x != ""]
    elif isinstance(value, (list, tuple, np.ndarray)):
        items = list(value)
    else:
        raise InputError(f"{what}, got {value!r}")
    if len(items) != 2 or any(isinstance(x, (bool, np.bool_)) for x in items):
        raise InputError(f"{what}, got {value!r}")
    try:
        out = [float(x) for x in items]
    except (TypeError, ValueError):
        raise InputError(f"{what}, got {value!r}") from None
    if not all(math.isfinite(x) and x > 0 for x in out):
        raise InputError(f"{what}, got {value!r}")
    return out


def ratio_text(r: object) -> str:
    """[A, B] as "A:B" ("1:1", "10:1", "1.5:1")."""
    return ":".join(f"{float(x):g}" for x in r)


MB = 2**20


def parse_memory(value: float | str) -> float:
    """A memory size in MB (2^20 bytes): a number (MB) or a string such as "8GB", "8000MB",
    "8 GiB", "512M", "1.5T". Raises InputError for anything else, zero or negative."""
    what = "--max-memory must be a size such as 8GB, 8000MB or a number of MB"
    if isinstance(value, bool):
        raise InputError(f"{what}, got {value!r}")
    if isinstance(value, (int, float)):
        mb = float(value)
    elif isinstance(value, str):
        m = re.fullmatch(r"\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([kKmMgGtT]?)(i?[bB])?\s*", value)
        if not m:
            raise InputError(f"{what}, got {value!r}")
        scale = {"": 1.0, "k": 1 / 1024, "m": 1.0, "g": 1024.0, "t": 1024.0**2}[m.group(2).lower()]
        if m.group(2) == "" and m.group(3):  # "1000B": bytes
            scale = 1 / MB
        mb = float(m.group(1)) * scale
    else:
        raise InputError(f"{what}, got {value!r}")
    if not math.isfinite(mb) or mb <= 0:
        raise InputError(f"--max-memory must be more than 0 MB, got {value!r}")
    return mb


def fab_voxel_size(params: dict, voxel_size: float) -> float:
    """The fabrication grid's voxel (mm): fab_voxel_size when given, else the largest whole
    multiple of the analysis voxel not above config.FAB_VOXEL_MAX (the analysis voxel itself above
    half of that: 0.75 mm stays 0.75, 0.5 mm makes 1 mm, 0.35 mm makes 0.7 mm)."""
    v = params.get("fab_voxel_size")
    if v:
        return float(v)
    h = float(voxel_size)
    return h * max(1, int(np.floor(config.FAB_VOXEL_MAX / h + 1e-9)))


# --- the command line ------------------------------------------------------------------------


def add_options(parser: argparse.ArgumentParser, command: str = "design") -> None:
    """The options of `command` ("design": design, compare and batch; "info"), one per parameter
    that the command takes, in groups. Their defaults are argparse.SUPPRESS: the namespace holds
    only what the command line gives (`given`), so that a --config file can fill in the rest."""
    groups = {}
    exclusive = {}
    for p in PARAMETERS:
        if command not in p.commands:
            continue
        if p.group not in groups:
            groups[p.group] = parser if p.group == "input" else parser.add_argument_group(GROUPS[p.group])
        target = groups[p.group]
        if p.exclusive:
            if p.exclusive not in exclusive:
                exclusive[p.exclusive] = target.add_mutually_exclusive_group()
            target = exclusive[p.exclusive]
        target.add_argument(p.option, dest=p.name, default=argparse.SUPPRESS, **_argparse_kind(p))


def _argparse_kind(p: Param) -> dict:
    shown = ratio_text(p.default) if p.kind == "ratio" and p.default is not None else p.default
    default = "" if p.default is None else f" (default {shown})"
    help_text = (p.help + default).replace("%", "%%")
    if p.kind == "bool":
        return {"action": "store_false" if p.negate else "store_true", "help": help_text}
    kw = {"help": help_text, "metavar": p.metavar}
    if p.kind == "choice":
        return {"choices": p.choices, "help": help_text}
    if p.kind == "bed":
        default = "x".join(f"{x:g}" for x in p.default)
        return {"help": f"{p.help} (default {default})", "metavar": p.metavar}
    if p.kind == "float":
        kw["type"] = float
    elif p.kind == "int":
        kw["type"] = int
    return kw


def given(args: argparse.Namespace) -> dict:
    """{name: value} of the parameters the command line gave (add_options' options)."""
    known = set(names())
    return {k: v for k, v in vars(args).items() if k in known}


def resolve(cli: dict, config_file: dict | None = None) -> dict:
    """The parameters of a run: a --config file's values (`config_file`, as io.configfile.read
    gives them), overridden by those the command line gave (`cli`); an option of an exclusive
    pair on the command line overrides both of the pair from the file (--voxel-size over a
    file's resolution). Not validated yet: `validate` does that."""
    out = dict(config_file or {})
    spec = table()
    for name in cli:
        tag = spec[name].exclusive
        if tag:
            for other in spec.values():
                if other.exclusive == tag:
                    out.pop(other.name, None)
    out.update(cli)
    return out
