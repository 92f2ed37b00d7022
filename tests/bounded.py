"""Run a call with a wall-clock bound: a hang fails the test instead of blocking the suite.

sympy computes 9**9**9 in C holding the GIL, so a thread cannot bound it: the call runs in a
forked child, which is killed when time is up. Its result (or exception) and what it printed
come back through a pipe; its output is replayed here so capsys sees it."""

import io
import multiprocessing
import pickle
import sys
from contextlib import redirect_stderr, redirect_stdout


def _child(conn, fn, args, kwargs):
    out, err = io.StringIO(), io.StringIO()
    try:
        with redirect_stdout(out), redirect_stderr(err):
            value = fn(*args, **kwargs)
        try:
            payload = ("value", pickle.dumps(value))
        except Exception:  # unpicklable results (a Surface's lambdified functions): not needed
            payload = ("value", pickle.dumps(None))
    except BaseException as exc:  # handed to the parent
        payload = ("error", pickle.dumps(exc))
    conn.send((payload, out.getvalue(), err.getvalue()))
    conn.close()


def within(seconds: float, fn, *args, **kwargs):
    """fn(*args, **kwargs)'s result (None if unpicklable), re-raising its exception;
    AssertionError if it runs longer than seconds."""
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, fn, args, kwargs))  # not daemonic: it may fork
    proc.start()
    child.close()
    ready = parent.poll(seconds)
    if not ready:
        proc.kill()
        proc.join()
        raise AssertionError(f"{getattr(fn, '__name__', fn)}{args!r} still running after {seconds} s")
    (kind, data), out, err = parent.recv()
    proc.join()
    sys.stdout.write(out)
    sys.stderr.write(err)
    if kind == "error":
        raise pickle.loads(data)
    return pickle.loads(data)
