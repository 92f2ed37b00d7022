"""Chart fits on every core: a forked process pool over independent work items.

A cell's chart fits (least squares, Newton heights, pcurves) are independent numpy work of a
few milliseconds each, dominated by Python overhead, so threads do not help and processes do.
Forked workers inherit the skeleton as it is in memory, so only chart indices go out and
fitted coefficients come back. Results are returned in item order and do not depend on how
the items were split, so the geometry is the same with 1 or N workers.

TPMS_CAD_WORKERS=1 turns it off (study workers set it: their cases already fill the cores).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from contextlib import contextmanager
from typing import Callable, Iterator, TypeVar

R = TypeVar("R")

MIN_ITEMS_PER_WORKER = 24  # below this a fork costs more than it saves
_task: Callable | None = None  # set just before the fork; the workers inherit it


def usable_cores() -> int:
    """The cores this process may run on (os.sched_getaffinity is Linux-only)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def worker_count(items: int) -> int:
    """Workers for `items` work items: usable cores (or TPMS_CAD_WORKERS), at most one per
    MIN_ITEMS_PER_WORKER items; 1 where fork is unavailable or inside a daemon process."""
    env = os.environ.get("TPMS_CAD_WORKERS", "").strip()
    cores = int(env) if env.isdigit() and int(env) > 0 else usable_cores()
    if "fork" not in multiprocessing.get_all_start_methods() or multiprocessing.current_process().daemon:
        return 1
    return max(1, min(cores, items // MIN_ITEMS_PER_WORKER))


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """BLAS on one thread while a B-rep is built (forked workers inherit it).

    A cell's fits are thousands of least-squares solves on matrices of a few dozen rows;
    OpenBLAS waking its threads for each costs more than it computes. Measured on 2 cores,
    the I-WP cell's fits: 2.4 s -> 1.8 s in one process, 3.0 s -> 1.3 s on two workers."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def _worker_signals() -> None:
    """Workers die on SIGTERM (Pool.terminate sends it when the map is done) and leave Ctrl-C to
    the parent. Forked, they would inherit the CLI's SIGTERM handler, which raises like Ctrl-C:
    a worker interrupted that way inside the pool's queue lock waited forever for its feeder
    thread, and so did the command (seen once in ~40 runs)."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run(index: int):
    assert _task is not None
    return _task(index)


def ordered_map(task: Callable[[int], R], count: int) -> Iterator[R]:
    """task(0), ..., task(count - 1) in order, on forked workers when that pays."""
    global _task
    workers = worker_count(count)
    if workers == 1:
        for i in range(count):
            yield task(i)
        return
    _task = task
    try:
        with multiprocessing.get_context("fork").Pool(workers, initializer=_worker_signals) as pool:
            yield from pool.imap(_run, range(count), chunksize=max(1, count // (8 * workers)))
    finally:
        _task = None

