"""The benchmark's errors: what the ``toolreach`` command turns into one line and an exit code."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["AgentNotFoundError", "RunError", "RunInterrupted", "did_you_mean", "install_hint"]


class RunError(ValueError):
    """A run that cannot start or go on: bad input, or a directory it must not touch.

    The ``toolreach`` command prints the message as one ``toolreach: error:`` line and exits
    with code 2; commands contributed by other packages raise it for the same effect.
    """


class AgentNotFoundError(RunError):
    """An agent name or ``"module:factory"`` string that cannot be loaded."""


class RunInterrupted(RuntimeError):
    """The run was stopped by SIGTERM or SIGINT; finished trials are on disk."""


def install_hint(extra: str) -> str:
    """How a message says to install an optional-dependency group: one syntax everywhere.

    ``install the rl extra: pip install -e ".[rl]"`` (from the repository's folder, as the
    package is installed).
    """
    return f'install the {extra} extra: pip install -e ".[{extra}]"'


def did_you_mean(value: str, choices: Iterable[object]) -> str:
    """`` (did you mean 'X'?)`` for the choice closest to a misspelt ``value``, else ``""``.

    For the end of an error message: the closest of ``choices`` (as strings) by
    :func:`difflib.get_close_matches` at its default cut-off.
    """
    close = difflib.get_close_matches(str(value), [str(c) for c in choices], n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""
