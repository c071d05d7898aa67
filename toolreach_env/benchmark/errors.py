"""The benchmark's errors: what the ``toolreach`` command turns into one line and an exit code."""

from __future__ import annotations

__all__ = ["AgentNotFoundError", "RunError", "RunInterrupted"]


class RunError(ValueError):
    """A run that cannot start or go on: bad input, or a directory it must not touch.

    The ``toolreach`` command prints the message as one ``toolreach: error:`` line and exits
    with code 2; commands contributed by other packages raise it for the same effect.
    """


class AgentNotFoundError(RunError):
    """An agent name or ``"module:factory"`` string that cannot be loaded."""


class RunInterrupted(RuntimeError):
    """The run was stopped by SIGTERM or SIGINT; finished trials are on disk."""
