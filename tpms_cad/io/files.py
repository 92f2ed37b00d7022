"""Output files appear whole or not at all: write to a temp file beside, check it, rename.

A temp file is named `.<name>.tpms-cad-part-<random><suffix>` so it is plainly ours; ones
older than a day (left by a killed run) are removed when the next write goes to that folder.
What was written is checked before the rename (not empty, the format's last bytes there):
gmsh, for one, reports success on a full disk and leaves an empty file. A symlinked output
is written through to its target, keeping the target's mode, as `cp` does.

Inside `staged_outputs()` every write is held back until the block ends, then all are
renamed into place together: a command's outputs appear all or none.
"""

from __future__ import annotations

import contextvars
import errno
import json
import os
import signal
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Callable, Iterator

from ..errors import InputError, OutputError, ValidationError

PART_TAG = ".tpms-cad-part-"
STALE_SECONDS = 24 * 3600
_UMASK = os.umask(0o022)
os.umask(_UMASK)

# (temp, target) of writes held back by staged_outputs(); None outside one
_STAGED: contextvars.ContextVar[list[tuple[str, Path]] | None] = contextvars.ContextVar("staged", default=None)


def _target(path: str | os.PathLike) -> Path:
    """Where a write to path lands: through a symlink to its target."""
    p = Path(path)
    return Path(os.path.realpath(p)) if p.is_symlink() else p


def _folder(p: Path) -> Path:
    return p.parent if str(p.parent) else Path(".")


def check_writable(path: str | os.PathLike, suffixes: tuple[str, ...] | None = None) -> Path:
    """Refuse, before any work, an output path that cannot be written (or has the wrong type).

    os.access says yes to /proc and /sys, so a temp file is actually created and removed."""
    p = Path(path)
    t = _target(p)
    if t.is_dir():
        raise InputError(f"output '{p}' is a folder; give a file name")
    if suffixes and p.suffix.lower() not in suffixes:
        raise InputError(f"output '{p}' must end in {' or '.join(suffixes)}")
    folder = _folder(t)
    if not folder.is_dir():
        raise InputError(f"cannot write '{p}': folder '{folder}' does not exist")
    if t.exists() and not os.access(t, os.W_OK):
        raise InputError(f"cannot write '{p}': the file exists and is read-only")
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{t.name}{PART_TAG}", suffix=t.suffix, dir=folder)
        try:
            os.write(fd, b"x")
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise InputError(f"cannot write '{p}': {exc.strerror or exc}") from None
    return p


# Every kind of file tpms-cad writes, and the suffixes it may have: one table for the CLI's
# checks before any work and for write_outputs.
SUFFIXES: dict[str, tuple[str, ...]] = {
    "step": (".step", ".stp"), "stl": (".stl",), "preview": (".png",), "mesh": (".msh", ".inp", ".vtu"),
    "report": (".json",), "vtu": (".vtu",), "csv": (".csv",),
}


def check_outputs(**paths: str | os.PathLike | None) -> None:
    """check_writable for each given output, by its kind in SUFFIXES (step=, stl=, preview=, ...)."""
    for kind, path in paths.items():
        if path is not None:
            check_writable(path, SUFFIXES[kind])


def require_file(path: str | os.PathLike, what: str = "a STEP file") -> Path:
    """path as a Path if it is a readable file; else a one-line InputError saying what it is."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"'{p}' is a folder; give {what}")
    if not p.is_file():
        raise InputError(f"no such file '{p}'")
    if not os.access(p, os.R_OK):
        raise InputError(f"cannot read '{p}': permission denied")
    return p


def _tail(path: str, n: int = 64) -> bytes:
    with open(path, "rb") as fh:
        fh.seek(max(0, os.path.getsize(path) - n))
        return fh.read()


def _stl_ok(path: str) -> bool:
    size = os.path.getsize(path)
    with open(path, "rb") as fh:
        head = fh.read(84)
    if head[:5] == b"solid" and b"endsolid" in _tail(path, 256):
        return True
    return len(head) == 84 and size == 84 + 50 * int.from_bytes(head[80:84], "little")


def _json_ok(path: str) -> bool:
    if os.path.getsize(path) > 50_000_000:
        return True
    try:
        with open(path, encoding="utf-8") as fh:
            json.load(fh)
    except ValueError:
        return False
    return True


# how each format's complete file ends (or a check of it): cheap, no full parse of big files
_ENDS: dict[str, Callable[[str], bool]] = {
    ".step": lambda p: b"END-ISO-10303-21;" in _tail(p),
    ".stp": lambda p: b"END-ISO-10303-21;" in _tail(p),
    ".msh": lambda p: _tail(p).rstrip().rsplit(b"\n", 1)[-1].startswith(b"$End"),
    ".inp": lambda p: _tail(p).endswith(b"\n"),
    ".vtu": lambda p: b"</VTKFile>" in _tail(p),
    ".png": lambda p: _tail(p, 12).endswith(b"IEND\xaeB`\x82"),
    ".stl": _stl_ok,
    ".json": _json_ok,
}


def verify_written(tmp: str, target: Path) -> None:
    """Raise OutputError unless tmp holds a whole file of target's format."""
    if os.path.getsize(tmp) == 0:
        raise OutputError(f"writing '{target}' produced an empty file (disk full?); nothing written")
    check = _ENDS.get(target.suffix.lower())
    if check is not None and not check(tmp):
        raise OutputError(f"writing '{target}' produced an incomplete {target.suffix} file (disk full?); "
                          "nothing written")


def clean_stale_parts(folder: Path, max_age: float = STALE_SECONDS) -> int:
    """Remove our own temp files in folder older than max_age seconds; returns how many."""
    removed, now = 0, time.time()
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    for entry in entries:
        if entry.name.startswith(".") and PART_TAG in entry.name:
            try:
                if now - entry.stat(follow_symlinks=False).st_mtime > max_age and entry.is_file(follow_symlinks=False):
                    os.unlink(entry.path)
                    removed += 1
            except OSError:
                pass
    return removed


def _mode_for(target: Path) -> int:
    """An existing target keeps its mode; a new file gets the usual 0666 minus the umask."""
    try:
        return os.stat(target).st_mode & 0o7777
    except OSError:
        return 0o666 & ~_UMASK


@contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT/SIGTERM wait while outputs are renamed, so they do not land half of them."""
    main = threading.current_thread() is threading.main_thread()
    if main:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        if main:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _finish(tmp: str, target: Path) -> None:
    """Check tmp, then rename it onto target now, or hold it for the staged block."""
    verify_written(tmp, target)
    os.chmod(tmp, _mode_for(target))
    staged = _STAGED.get()
    if staged is not None:
        staged.append((tmp, target))
        return
    with _signals_held():
        os.replace(tmp, target)


def _write_failed(target: Path, exc: BaseException) -> OutputError:
    reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else f"{type(exc).__name__}: {exc}"
    if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
        reason = "no space left on the device"
    return OutputError(f"cannot write '{target}': {reason}; nothing written")


@contextmanager
def _temp_for(path: str | os.PathLike, catch: tuple[type[BaseException], ...]) -> Iterator[tuple[int, str, Path]]:
    target = _target(path)
    folder = _folder(target)
    clean_stale_parts(folder)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}{PART_TAG}", suffix=target.suffix, dir=folder)
    except OSError as exc:
        raise _write_failed(target, exc) from None
    try:
        yield fd, tmp, target
    except (InputError, ValidationError, KeyboardInterrupt, SystemExit):
        _unlink(tmp)
        raise
    except catch as exc:
        _unlink(tmp)
        raise _write_failed(target, exc) from None
    except BaseException:
        _unlink(tmp)
        raise


def _unlink(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except OSError:
        pass


@contextmanager
def atomic_output(path: str | os.PathLike, mode: str = "wb") -> Iterator[IO]:
    """Yield a file in path's folder; it replaces path only if the block finishes and the
    file checks out. A failed write (disk full) is an OutputError, with nothing left."""
    with _temp_for(path, (OSError,)) as (fd, tmp, target):
        with os.fdopen(fd, mode) as fh:
            yield fh
        _finish(tmp, target)


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """Like atomic_output for writers that want a file name (STEP, gmsh, meshio). Any error of
    the writer is an OutputError: they raise all sorts on a full disk."""
    with _temp_for(path, (Exception,)) as (fd, tmp, target):
        os.close(fd)
        yield tmp
        _finish(tmp, target)


def staged_path(path: str | os.PathLike) -> str:
    """Where path's content is now: its held-back temp file inside staged_outputs(), else path."""
    target = _target(path)
    for tmp, t in reversed(_STAGED.get() or []):
        if t == target:
            return tmp
    return str(path)


@contextmanager
def staged_outputs() -> Iterator[list[tuple[str, Path]]]:
    """Hold back every atomic write in the block; rename them all at its end, or remove them
    all if it raises (an error or an interrupt): a command's outputs appear all or none."""
    if _STAGED.get() is not None:  # nested: the outer block commits
        yield _STAGED.get()  # type: ignore[misc]
        return
    staged: list[tuple[str, Path]] = []
    token = _STAGED.set(staged)
    try:
        yield staged
    except BaseException:
        for tmp, _ in staged:
            _unlink(tmp)
        raise
    finally:
        _STAGED.reset(token)
    with _signals_held():
        for tmp, target in staged:
            os.replace(tmp, target)
