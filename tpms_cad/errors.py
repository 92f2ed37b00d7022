"""Errors the user can fix: the CLI prints them on one line (exit 2 for InputError, 1 for
ValidationError and OutputError)."""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: the message names the parameter and its valid range.

    param is the Python parameter at fault (e.g. "cell_size"); the message starts with it, so
    the command line can show its own flag name (--cell-size) instead."""

    def __init__(self, message: str, param: str | None = None) -> None:
        super().__init__(message)
        self.param = param


class ValidationError(RuntimeError):
    """A result failed its own checks; it is not written unless the user forces it."""


class OutputError(ValidationError):
    """An output could not be written whole (disk full, a device that refuses files); nothing
    of it was left behind."""
