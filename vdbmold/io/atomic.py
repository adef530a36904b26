"""Files and folders written whole or not at all.

A design folder is written into a temporary folder beside OUT first; only when every file is
written is it renamed to OUT (`atomic_folder`). An existing non-empty OUT is refused unless
`force`, and then it is replaced only after the new folder is complete, so a failed run never
leaves OUT half-written. A single file (the report, a batch's record and summary) is written
under a temporary name beside it and renamed (`write_atomic`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from vdbmold.errors import InputError


def check_target(out: str | os.PathLike, force: bool) -> Path:
    """Refuse a target that exists and is not an empty folder (unless forced), or whose
    parent folder cannot be written, before any stage runs.

    Whether the parent can be written is found out by trying: a temporary folder is created
    in it and removed again (the design folder is written there the same way). `os.access`
    is not enough: as root it says yes on a read-only mount, under an immutable folder, or
    for a folder whose name passes through a regular file."""
    out = Path(out)
    try:
        exists = out.exists()
        if exists and not out.is_dir():
            raise InputError(f"{out} exists and is not a folder; choose another -o")
        if exists and any(out.iterdir()) and not force:
            raise InputError(f"{out} is not empty; choose another -o or add --force to replace it")
    except OSError as exc:
        raise InputError(f"cannot use {out} as the output folder ({exc.strerror or exc}); choose another -o") from exc
    parent = out.resolve().parent
    if not parent.exists():
        raise InputError(f"the folder {parent} does not exist; create it or choose another -o")
    if not parent.is_dir():
        raise InputError(f"{parent} is not a folder, so {out} cannot be written there; choose another -o")
    try:
        probe = tempfile.mkdtemp(prefix=f".{out.name}.probe-", dir=parent)
        os.rmdir(probe)
    except OSError as exc:
        raise InputError(f"cannot write in {parent} ({exc.strerror or exc}); choose another -o") from exc
    return out


@contextlib.contextmanager
def atomic_folder(out: str | os.PathLike, force: bool) -> Iterator[Path]:
    """Yield a temporary folder beside OUT; when the block ends without an error, it becomes
    OUT (replacing an old OUT only then); on an error it is removed and OUT is untouched."""
    out = check_target(out, force)
    parent = out.resolve().parent
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=parent))
    try:
        yield tmp
        os.chmod(tmp, 0o755)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=parent))
            os.rename(out, old / "d")
            try:
                os.rename(tmp, out)
            except OSError:
                os.rename(old / "d", out)
                raise
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write `data` (text as UTF-8, as it is: no newline translation) to `path` under a
    temporary name beside it, then rename it to `path` (mode 0644): a reader sees the old file
    or the new one, never a part."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
