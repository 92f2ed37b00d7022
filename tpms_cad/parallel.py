"""Process parallelism for the whole package: a forked process pool over independent work
items (a cell's curves and charts, a lattice's runs), and one task run beside this process
(the first fit beside OCP's import, the STEP text and the deviation beside the checks).

A cell's chart fits (least squares, Newton heights, pcurves) are independent numpy work of a
few milliseconds each, dominated by Python overhead, so threads do not help and processes do.
Forked workers inherit the skeleton as it is in memory, so only chart indices go out and
fitted coefficients come back. Results are returned in item order and do not depend on how
the items were split, so the geometry is the same with 1 or N workers.

`Beside` runs one task in a forked child while this process does something else: the
skeleton and its first fit, which need no OCC, beside a command's import of OCP (mostly
dynamic linking; the child forks fit workers of its own), the STEP text beside the
checks (build._build_brep) and the deviation's meshing and sampling beside the other checks
(verify.check_brep).

TPMS_CAD_WORKERS=1 turns all of these off (study workers set it: their cases already fill the cores).
"""

from __future__ import annotations

import gc
import importlib
import multiprocessing
import os
import signal
import sys
import threading
import traceback
from contextlib import contextmanager
from typing import Callable, Generic, Iterator, TypeVar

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
    OpenBLAS waking its threads for each costs more than it computes (docs/brep.md).
    threadpoolctl limits only the libraries loaded when it starts, and scipy.linalg brings an
    OpenBLAS of its own: loaded later (a command's first build), the Cholesky solves ran on
    every core in each worker, so the fine-tolerance fits were slower than on one thread
    (docs/brep.md)."""
    from threadpoolctl import threadpool_limits

    importlib.import_module("scipy.linalg")  # scipy's own OpenBLAS, loaded now so that the limit covers it

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def _worker_signals(parent: int) -> None:
    """Workers die on SIGTERM (Pool.terminate sends it when the map is done) and leave Ctrl-C to
    the parent. Forked, they would inherit the CLI's SIGTERM handler, which raises like Ctrl-C:
    a worker interrupted that way inside the pool's queue lock waited forever for its feeder
    thread, and so did the command (seen once in ~40 runs). They also die with the process
    that forked them (parent: its pid, taken before the fork): a Beside child stopped by
    SIGTERM cannot terminate its own fit workers, which would otherwise go on with their tasks
    and hold the child's pipe open."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    if os.getppid() != parent:  # it died before the request took effect
        os._exit(1)


def _first_to_go() -> None:
    """Ask the kernel's out-of-memory killer to take this process first (Linux oom_score_adj):
    a Beside child that is killed leaves its parent to do the work itself (Beside.result),
    where the parent, killed first, would end the command. A lattice's STEP file made beside
    the checks adds a second process's memory at the peak (docs/memory.md)."""
    try:
        with open("/proc/self/oom_score_adj", "w") as fh:
            fh.write("1000")
    except OSError:
        pass


def _die_with_parent() -> None:
    """SIGTERM when the parent process ends (Linux prctl PR_SET_PDEATHSIG; elsewhere nothing)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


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
        with multiprocessing.get_context("fork").Pool(workers, initializer=_worker_signals,
                                                      initargs=(os.getpid(),)) as pool:
            yield from pool.imap(_run, range(count), chunksize=max(1, count // (8 * workers)))
    finally:
        _task = None


def several_workers() -> bool:
    """Whether this process may work on two cores or more (TPMS_CAD_WORKERS, the cores it may
    run on; not a daemon, fork available)."""
    return worker_count(2 * MIN_ITEMS_PER_WORKER) > 1


def _may_fork_beside() -> bool:
    """Several workers, and no other thread in this process (a fork copies only the calling
    thread: a lock another one held stays locked in the child)."""
    return several_workers() and threading.active_count() == 1


class Beside(Generic[R]):
    """task() started in a forked child; result() waits for it and returns it (or raises what
    it raised, with the child's traceback as a note). Where forking does not pay or is not
    safe (_may_fork_beside), result() runs task() itself; so it does if the child cannot be
    started, dies without an answer (killed, out of memory) or sends one that does not pickle
    or unpickle. cancel() stops a child whose result is no longer wanted."""

    def __init__(self, task: Callable[[], R], forks: bool = False) -> None:
        """forks: the task forks processes of its own (a daemonic child may not), so the child
        is not daemonic (multiprocessing's exit handler waits for it instead of stopping it;
        cancel() stops it), and it keeps the out-of-memory killer's default for the workers it
        forks, which a pool cannot lose (a killed worker's task never returns). A child that
        does not fork asks to be killed first (_first_to_go)."""
        self._task = task
        self._forks = forks
        self._parent = os.getpid()
        self._process = self._conn = None
        if not _may_fork_beside():
            return
        context = multiprocessing.get_context("fork")
        self._conn, child_end = context.Pipe(duplex=False)
        try:
            self._process = context.Process(target=self._serve, args=(child_end,), daemon=not forks)
            self._process.start()
        except OSError:  # no process to be had (EAGAIN, ENOMEM): the work is done here
            self._process = None
            self._conn.close()
        finally:
            child_end.close()

    def _serve(self, conn) -> None:
        _worker_signals(self._parent)
        if not self._forks:
            _first_to_go()
        try:
            answer = ("value", self._task())
        except BaseException as exc:  # handed to the parent, with where it was raised
            exc.add_note("raised in the forked child (tpms_cad.parallel.Beside):\n" + traceback.format_exc())
            answer = ("error", exc)
        gc.disable()  # pickling the answer allocates; a collection then walks the whole heap
        try:
            conn.send(answer)
        except Exception:  # an answer that does not pickle: the parent does the work itself
            pass
        conn.close()

    def result(self) -> R:
        if self._process is None:
            return self._task()
        answer = None
        collecting = gc.isenabled()
        gc.disable()  # unpickling allocates thousands of objects: no collections of the whole heap meanwhile
        try:
            answer = self._conn.recv()
        except Exception:  # no answer (EOFError: the child died), or one that does not unpickle
            pass
        finally:
            if collecting:
                gc.enable()
            if answer is not None:
                self._process.join(timeout=10.0)  # it leaves once its answer is sent
            self.cancel()
        if answer is None:
            return self._task()
        kind, value = answer
        if kind == "error":
            raise value
        return value

    def cancel(self) -> None:
        """Stop the child if it still runs (idempotent); result() then runs the task here."""
        if self._process is not None:
            if self._process.is_alive():
                self._process.terminate()
            self._process.join()
            self._conn.close()
            self._process = None
