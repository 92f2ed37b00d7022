"""Errors the user can fix: the CLI prints them on one line and exits with status 2."""


class InputError(ValueError):
    """Bad input: the message names the parameter and its valid range."""


class ValidationError(RuntimeError):
    """A result failed its own checks; it is not written unless the user forces it."""
