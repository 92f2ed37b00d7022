"""Output files appear whole or not at all: write to a temp file beside, then rename."""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Iterator

from .errors import InputError


def check_writable(path: str | os.PathLike, suffixes: tuple[str, ...] | None = None) -> Path:
    """Refuse, before any work, an output path that cannot be written (or has the wrong type)."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"output '{p}' is a folder; give a file name")
    if suffixes and p.suffix.lower() not in suffixes:
        raise InputError(f"output '{p}' must end in {' or '.join(suffixes)}")
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write '{p}': folder '{folder}' does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"cannot write '{p}': folder '{folder}' is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise InputError(f"cannot write '{p}': the file exists and is read-only")
    return p


@contextmanager
def atomic_output(path: str | os.PathLike, mode: str = "wb") -> Iterator[IO]:
    """Yield a file in path's folder; it replaces path only if the block finishes."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent or ".")
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """Like atomic_output for writers that want a file name (STEP, gmsh)."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix, dir=target.parent or ".")
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
