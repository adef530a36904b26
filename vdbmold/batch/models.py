"""The models of a batch and its record.

`find_models` says which meshes a batch designs (a folder of meshes, or a text file listing them);
`fingerprint` identifies an input by its bytes; OUT/batch.json (`read_record`, `write_record`)
records each model's input, parameters and outcome, so that a model recorded ok whose input and
parameters are unchanged, and whose folder still holds its design and report, is not designed
again (`done_earlier`).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

from vdbmold import __version__
from vdbmold.batch.summary import folder_summary, now
from vdbmold.errors import InputError
from vdbmold.io.atomic import write_atomic
from vdbmold.io.load import SUPPORTED

#: The batch's record of what it designed (inputs, parameters, outcomes), in OUT.
RECORD = "batch.json"
RECORD_VERSION = 1


def find_models(source: str | os.PathLike) -> list[Path]:
    """The meshes a batch designs, as absolute paths: every file of the folder `source` whose
    suffix vdbmold reads (load.SUPPORTED; hidden files and subfolders left out), in name order,
    or the paths a text file `source` lists, one a line (blank lines and lines starting with #
    skipped; relative paths are taken from the list's folder), in its order.

    Raises InputError for a missing source, a folder without meshes, an empty list, a mesh given
    instead of a folder or list, and two models that would share a design folder (the same stem).
    A listed path that does not exist is kept: that model fails, the others go on.
    """
    src = Path(source).expanduser()
    if not src.exists():
        raise InputError(f"{src} does not exist: give a folder of meshes or a text file listing them, one a line")
    models = _folder_models(src) if src.is_dir() else _listed_models(src)
    models = [Path(os.path.abspath(p)) for p in models]
    _check_stems(models, src)
    return models


def _folder_models(src: Path) -> list[Path]:
    """The mesh files of the folder `src`, in name order; InputError when there is none."""
    models = sorted(
        (p for p in src.iterdir() if p.is_file() and not p.name.startswith(".") and p.suffix.lower() in SUPPORTED),
        key=lambda p: p.name,
    )
    if not models:
        raise InputError(
            f"{src} holds no mesh file ({', '.join(SUPPORTED)}); give a folder of meshes or a text file listing them"
        )
    return models


def _listed_models(src: Path) -> list[Path]:
    """The paths the text file `src` lists, in its order; InputError for a mesh, a file that is
    not text, or a list of none."""
    if src.suffix.lower() in SUPPORTED:
        raise InputError(
            f"{src} is a mesh, not a folder or a list of meshes; 'vdbmold design {src} -o OUT' designs one"
        )
    try:
        text = src.read_text()
    except UnicodeDecodeError:
        raise InputError(f"{src} is neither a folder nor a text file listing meshes (one path a line)") from None
    except OSError as exc:
        raise InputError(f"cannot read {src} ({exc.strerror or exc})") from None
    models = []
    for line in text.splitlines():
        s = line.strip()
        if s and not s.startswith("#"):
            p = Path(s).expanduser()
            models.append(p if p.is_absolute() else src.parent / p)
    if not models:
        raise InputError(f"{src} lists no mesh (one path a line; lines starting with # are comments)")
    return models


def _check_stems(models: list[Path], src: Path) -> None:
    """InputError when a model is listed twice or two would share a design folder (OUT/<stem>)."""
    seen = {}
    for p in models:
        if p.stem in seen:
            if seen[p.stem] == p:
                raise InputError(f"{p} is listed twice in {src}")
            raise InputError(f"{seen[p.stem]} and {p} would both be designed into OUT/{p.stem}/; rename one")
        seen[p.stem] = p


def fingerprint(path: str | os.PathLike) -> dict | None:
    """{"path", "bytes", "sha256"} of an input file, or None when it cannot be read."""
    p = Path(path)
    h = hashlib.sha256()
    try:
        with open(p, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        return {"path": str(p), "bytes": p.stat().st_size, "sha256": h.hexdigest()}
    except OSError:
        return None


def prepare_out(out: str | os.PathLike) -> Path:
    """OUT made if it is missing (its parent must exist) and tried for writing; InputError else."""
    out = Path(out).expanduser()
    try:
        if out.exists() and not out.is_dir():
            raise InputError(f"{out} exists and is not a folder; choose another -o")
        if not out.exists():
            parent = out.resolve().parent
            if parent.exists() and not parent.is_dir():
                raise InputError(f"{parent} is not a folder, so {out} cannot be made there; choose another -o")
            if not parent.is_dir():
                raise InputError(f"the folder {parent} does not exist; create it or choose another -o")
            out.mkdir()
        fd, probe = tempfile.mkstemp(prefix=".batch.probe-", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"cannot write in {out} ({exc.strerror or exc}); choose another -o") from None
    return Path(os.path.abspath(out))


def read_record(out: Path) -> dict:
    """OUT/batch.json, or an empty record when there is none (or it cannot be read)."""
    try:
        doc = json.loads((out / RECORD).read_text())
        if isinstance(doc, dict) and isinstance(doc.get("models"), dict):
            return doc
    except (OSError, ValueError):
        pass
    return {"version": RECORD_VERSION, "models": {}}


def write_record(out: Path, record: dict) -> None:
    """OUT/batch.json, written atomically, stamped with the record's version, vdbmold's and the time."""
    record = dict(record, version=RECORD_VERSION, vdbmold=__version__, updated=now())
    write_atomic(out / RECORD, json.dumps(record, indent=1) + "\n")


def done_earlier(out: Path, model: str, entry: dict | None, fp: dict | None, parameters: dict) -> bool:
    """A model is done when the record says it ended ok from this input (bytes and sha256) with
    these parameters, and its folder still holds a design with its report."""
    if not isinstance(entry, dict) or entry.get("status") != "ok" or fp is None:
        return False
    was = entry.get("input") or {}
    if (was.get("bytes"), was.get("sha256")) != (fp["bytes"], fp["sha256"]) or entry.get("parameters") != parameters:
        return False
    folder = out / model
    return bool(folder_summary(folder).get("report"))
