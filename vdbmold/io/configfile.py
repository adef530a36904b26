"""Design parameters from a file: `vdbmold design MESH --config FILE`.

FILE is either a TOML file whose keys are parameter names (those of the parameter table,
vdbmold.params.PARAMETERS; dashes or underscores, as on the command line), e.g.

    resolution = 120
    silicone-thickness = 12.0
    hull_split = "greedy"

or a design.json written by `vdbmold design`, whose `parameters` are every effective value of
that design: reading it back reproduces the design. A TOML file may also put its keys under a
`[parameters]` table. Values are checked later, with the command line's, by params.validate;
here only the names are: an unknown name is one clear error, not silently ignored. A value is one
value, except a ratio's (``mix-ratio = "10:1"`` or ``mix-ratio = [10, 1]``, as design.json keeps it).
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from vdbmold import params
from vdbmold.errors import InputError


def read(path: str | Path) -> dict:
    """{parameter name (underscores): value} from a TOML file or a design.json.

    Raises InputError when the file is missing, cannot be parsed, or names an unknown parameter.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"--config {path}: no such file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--config {path}: cannot read it ({exc})") from None
    if path.suffix.lower() == ".json":
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"--config {path}: not valid JSON ({exc})") from None
    else:
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"--config {path}: not valid TOML ({exc})") from None
    if not isinstance(doc, dict):
        raise InputError(f"--config {path}: expected a table of parameters")
    if isinstance(doc.get("parameters"), dict):  # a design.json, or a TOML [parameters] table
        doc = doc["parameters"]
    out = {}
    unknown = []
    known = set(params.names())
    spec = params.table()
    for key, value in doc.items():
        name = str(key).strip().replace("-", "_")
        if name not in known:
            unknown.append(str(key))
            continue
        if isinstance(value, dict) or (isinstance(value, list) and spec[name].kind not in ("ratio", "bed")):
            raise InputError(f"--config {path}: {key} must be a single value, not a {type(value).__name__}")
        out[name] = value
    if unknown:
        raise InputError(
            f"--config {path}: unknown parameter(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})"
        )
    return out
