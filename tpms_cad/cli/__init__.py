"""The tpms-cad command line: a thin layer over the Python API.

Exit status: 0 success, 2 bad input (one line naming the valid range), 1 a result that
failed its own checks (not written unless --force). No output file is ever half-written.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import warnings
from typing import Callable, Sequence

from ..errors import InputError, ValidationError
from .parser import build_parser

__all__ = ["build_parser", "main", "run"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so the same clean-up runs (no temp file left behind)."""


def _on_sigterm(_signum, _frame) -> None:
    raise Terminated()


def _message(exc: InputError) -> str:
    """The API's message with its parameter shown as this command's flag (cell_size -> --cell-size)."""
    text = str(exc)
    if exc.param:
        text = re.sub(rf"(?<![\w-]){re.escape(exc.param)}\b", "--" + exc.param.replace("_", "-"), text, count=1)
    return text


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        parser.print_help(sys.stderr)
        return 2
    args = parser.parse_args(argv)
    args.argv = argv  # as typed (study writes it into its table), also when called in-process
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    func: Callable[[argparse.Namespace], int] = args.func
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if threading_main() else None
    try:
        with warnings.catch_warnings():  # numpy's RuntimeWarnings are not messages for the user
            warnings.simplefilter("ignore", RuntimeWarning)
            return func(args)
    except InputError as exc:
        print(f"tpms-cad {args.command}: error: {_message(exc)}", file=sys.stderr)
        return 2
    except ValidationError as exc:
        print(f"tpms-cad {args.command}: failed: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # `tpms-cad types | head`: the reader left; say nothing more
        _silence_stdout()
        return 141  # as a shell reports a process ended by SIGPIPE
    except MemoryError:
        print(f"tpms-cad {args.command}: failed: out of memory; nothing written (a smaller case, or "
              "see the memory estimate without --force)", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        what = "terminated" if isinstance(exc, Terminated) else "interrupted"
        done = ("; finished cases are kept and a re-run resumes" if args.command == "study" else
                "; nothing written")
        print(f"tpms-cad {args.command}: {what}{done}", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def run() -> None:
    """The tpms-cad console script: main(), then exit without tearing down the interpreter.

    Unloading OCCT's extension modules at interpreter exit is slow, a sizeable share of a
    unit cell's command (docs/brep.md). Every output is written and closed by then, so once the exit handlers have
    run and the streams are flushed, the process leaves with os._exit. Where another thread is
    still working (none of ours is) the normal exit waits for it instead."""
    import atexit
    import threading

    code = main()
    if any(t is not threading.main_thread() and t.is_alive() and not t.daemon for t in threading.enumerate()):
        sys.exit(code)
    atexit._run_exitfuncs()  # CPython's own exit handlers (multiprocessing, weakref finalizers, ...)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except BrokenPipeError:
            code = code or 141
        except (OSError, ValueError, AttributeError):
            pass
    try:  # and what C libraries (OCCT, gmsh) left in their stdio buffers
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass
    os._exit(code)


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's own flush at exit cannot raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout is not a file (tests, embedding)
        pass


def threading_main() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()
