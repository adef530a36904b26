"""Files and folders written whole or not at all.

A design folder is written into a temporary folder beside OUT first; only when every file is
written is it renamed to OUT (`atomic_folder`). An existing non-empty OUT is refused unless
`force`, and then it is replaced only after the new folder is complete, so a failed run never
leaves OUT half-written. A single file (the report, a batch's record and summary) is written
under a temporary name beside it and renamed (`write_atomic`).

One writer per folder: whatever writes OUT (a design, --force or not, compare, a batch, the
report) holds `folder_lock(OUT)` first, a file `.OUT.lock` beside OUT (OUT itself is replaced by
a rename, so the lock cannot live inside it) that names the process holding it. A second writer
is refused at once; a lock whose process is gone (killed, the machine restarted) is taken over,
and the temporary folders its run left beside OUT are removed. A reader (`vdbmold check`) asks
`ensure_not_written` first.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import sys
import tempfile
import time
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


def lock_path(out: str | os.PathLike) -> Path:
    """The lock file of the folder OUT: `.OUT.lock` beside it."""
    out = Path(out).resolve()
    return out.parent / f".{out.name}.lock"


def _start_time(pid: int) -> str | None:
    """When process `pid` started (Linux: clock ticks since boot, /proc/PID/stat), None when
    unknown: with the pid it tells a process from a later one that got its number."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rpartition(")")[2].split()[19]


def _alive(holder: dict) -> bool:
    """Whether the process a lock names still runs (a lock of another machine counts as held)."""
    if holder.get("host") != socket.gethostname():
        return True
    pid = int(holder.get("pid", -1))
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    started = holder.get("started_ticks")
    return started is None or _start_time(pid) in (None, started)


def _holder(lock: Path) -> dict | None:
    """What a lock file says of its holder; None when it is gone. A lock that cannot be read
    (a writer killed between creating and filling it) names no process."""
    try:
        return json.loads(lock.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {"pid": -1}


def _refusal(out: Path, holder: dict) -> InputError:
    where = "" if holder.get("host") == socket.gethostname() else f" on {holder.get('host')}"
    return InputError(
        f"{out} is being written by process {holder.get('pid')}{where} ({holder.get('command', 'vdbmold')}, since "
        f"{holder.get('since', '?')}); wait until it ends, or choose another -o"
    )


def _remove_leftovers(out: Path) -> list[str]:
    """The temporary folders beside OUT that runs holding its lock made (.OUT.tmp-*, .old-*,
    .probe-*): left by a run that died, once its lock is taken over."""
    gone = []
    for kind in ("tmp", "old", "probe"):
        for p in out.parent.glob(f".{out.name}.{kind}-*"):
            shutil.rmtree(p, ignore_errors=True)
            gone.append(p.name)
    return gone


@contextlib.contextmanager
def folder_lock(out: str | os.PathLike) -> Iterator[Path]:
    """Hold the lock of the folder OUT while the block runs: InputError at once when a live
    process holds it; a stale one is taken over (and its run's temporary folders removed)."""
    out = Path(out).resolve()
    lock = lock_path(out)
    me = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started_ticks": _start_time(os.getpid()),
        "since": time.strftime("%Y-%m-%d %H:%M:%S"),
        "command": " ".join(["vdbmold", *sys.argv[1:3]]) if sys.argv else "vdbmold",
    }
    if not out.parent.is_dir():
        raise InputError(f"the folder {out.parent} does not exist; create it or choose another -o")
    for _ in range(3):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = _holder(lock)
            if holder is not None and _alive(holder):
                raise _refusal(out, holder) from None
            with contextlib.suppress(FileNotFoundError):
                lock.unlink()  # stale: its process is gone
            continue
        except OSError as exc:
            raise InputError(f"cannot write in {out.parent} ({exc.strerror or exc}); choose another -o") from exc
        with os.fdopen(fd, "w") as fh:
            json.dump(me, fh)
        break
    else:
        raise InputError(f"{out}: could not take its lock {lock.name}; another process keeps taking it")
    try:
        _remove_leftovers(out)
        yield lock
    finally:
        with contextlib.suppress(OSError):
            if _holder(lock) == me:
                lock.unlink()


def ensure_not_written(folder: str | os.PathLike) -> None:
    """InputError when a live process holds the lock of `folder` (it is being replaced: what is
    there now may be gone in a moment)."""
    folder = Path(folder).resolve()
    holder = _holder(lock_path(folder))
    if holder is not None and _alive(holder):
        raise _refusal(folder, holder)
