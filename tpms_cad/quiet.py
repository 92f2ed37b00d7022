"""Keep C libraries' own printing out of our output (it would corrupt --json and bury our
one-line errors): point file descriptor 1 at /dev/null while they run."""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from typing import Iterator


@contextmanager
def c_stdout_silenced() -> Iterator[None]:
    """Netgen's optimiser ("BFGS update error") and OCCT's STEP parser (its syntax errors, in
    colour) write to the C stdout, not to Python's sys.stdout."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
