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


class RunInterrupted(Exception):
    """A run stopped at a safe point because its ``should_stop`` said so
    (e.g. on SIGINT or SIGTERM).  ``checkpoint`` is the checkpoint written
    there (resume from it), or None when the run had no checkpointing."""

    def __init__(self, checkpoint=None, message: str | None = None):
        self.checkpoint = checkpoint
        if message is None:
            message = (f"run interrupted at a safe point; checkpoint written to {checkpoint}"
                       if checkpoint is not None else "run interrupted at a safe point (no checkpoint configured)")
        self.message = message
        super().__init__(message)

    def __reduce__(self):  # picklable across process pools with its attribute
        return (type(self), (self.checkpoint, self.message))
