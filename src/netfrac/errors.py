"""Exceptions with a message a user can act on."""

from __future__ import annotations


class ParameterError(ValueError):
    """An input parameter is out of its allowed range.

    ``parameter`` is the user-facing name (as on the command line), so the CLI
    can print one line naming it.
    """

    def __init__(self, parameter: str, message: str):
        self.parameter = parameter
        super().__init__(f"{parameter}: {message}")


class RunFileError(ValueError):
    """A run file is unreadable, corrupt, or was never finished."""
