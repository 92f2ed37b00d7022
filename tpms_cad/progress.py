"""Progress on a terminal, silence when piped or --quiet (tqdm does the drawing)."""

from __future__ import annotations

import sys
from contextlib import contextmanager
from typing import Iterator

from tqdm import tqdm

# no monitor thread: a process with a second thread may not fork its workers (pool.Beside)
tqdm.monitor_interval = 0


class _NullBar:
    def update(self, n: int = 1) -> None:
        pass


class Progress:
    """Stage messages and bars on stderr, only when stderr is a terminal and not quiet."""

    def __init__(self, enabled: bool | None = None) -> None:
        self.enabled = sys.stderr.isatty() if enabled is None else enabled

    @classmethod
    def quiet(cls) -> "Progress":
        return cls(enabled=False)

    def step(self, message: str) -> None:
        if self.enabled:
            print(f"  {message} ...", file=sys.stderr, flush=True)

    @contextmanager
    def bar(self, description: str, total: int) -> Iterator:
        if not self.enabled:
            yield _NullBar()
            return
        with tqdm(total=total, desc=f"  {description}", leave=False, file=sys.stderr, unit="step") as bar:
            yield bar
