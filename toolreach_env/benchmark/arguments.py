"""Command-line building blocks shared by every ``toolreach`` subcommand.

Packages that contribute subcommands (entry-point group ``toolreach.commands``) use these
argument types, so every command parses and reports input the same way: a bad value is
one ``toolreach: error:`` line naming the argument, exit code 2.

A contributed command is a function ``register(commands)`` that receives the ``toolreach``
subparsers, adds its parser with ``commands.add_parser(NAME, ...)`` and sets
``parser.set_defaults(handler=fn)``; ``fn(args) -> int`` returns the exit code and raises
:class:`~toolreach_env.benchmark.errors.RunError` for input it cannot use.
"""

from __future__ import annotations

import argparse
import functools
import inspect
import json
import math
from collections.abc import Callable, Sequence
from typing import Any

from toolreach_env.benchmark.agents import registered_agents
from toolreach_env.benchmark.errors import RunError, did_you_mean
from toolreach_env.benchmark.protocol import DEFAULT_CONDITIONS, MAX_STEPS, MAX_TRIALS
from toolreach_env.conditions import CONDITIONS
from toolreach_env.env import ToolReachEnv

__all__ = [
    "COMMANDS_GROUP",
    "MODEL_HELP",
    "add_backend_arguments",
    "add_key_values",
    "add_protocol_arguments",
    "add_ray_arguments",
    "agent_help",
    "bounded_int",
    "conditions",
    "env_argument_names",
    "json_value",
    "key_value",
    "non_negative_int",
    "positive_int",
]

COMMANDS_GROUP = "toolreach.commands"
"""The entry-point group of contributed subcommands."""
MODEL_HELP = "model file, for agents that need one (the RL agents: ppo, sac)"
"""The help of every command's ``--model``."""


def positive_int(text: str) -> int:
    """argparse type: an integer > 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def bounded_int(high: int) -> Callable[[str], int]:
    """argparse type: an integer in ``[1, high]`` (the reason for ``high`` is in the option's help)."""

    def parse(text: str) -> int:
        value = positive_int(text)
        if value > high:
            raise argparse.ArgumentTypeError(f"expected an integer in [1, {high}], got {text!r}")
        return value

    parse.__name__ = "bounded_int"
    return parse


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def agent_help(purpose: str = "") -> str:
    """The help of an ``--agent`` option: the installed agents' names (read from the
    entry points, so the list is never out of date) or a ``'module:factory'`` string."""
    names = ", ".join(registered_agents()) or "none installed"
    return f"agent name ({names}) or 'module:factory'" + (f" {purpose}" if purpose else "")


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _no_constant(text: str) -> Any:
    raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")


def json_value(raw: str) -> Any:
    """A command-line value read as JSON (a plain string if it is not JSON; lists become tuples).

    NaN and infinite numbers are refused (no option takes them).
    """
    try:
        value = json.loads(raw, parse_float=_finite, parse_constant=_no_constant)
    except json.JSONDecodeError:
        value = raw
    return tuple(value) if isinstance(value, list) else value


def key_value(
    text: str, parse: Callable[[str], Any] = json_value, keys: Sequence[str] | None = None
) -> tuple[str, Any]:
    """argparse type: ``KEY=VALUE``, the value read by ``parse`` (JSON by default), ``KEY``
    one of ``keys`` if given."""
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    if keys is not None and key not in keys:
        raise argparse.ArgumentTypeError(
            f"unknown key {key!r}{did_you_mean(key, keys)}: use one of {', '.join(keys)}"
        )
    return key, parse(raw)


def env_argument_names() -> tuple[str, ...]:
    """The ``ToolReachEnv`` keyword arguments a protocol's ``--env`` may set (the runner
    sets the condition, the observation and the render mode)."""
    parameters = inspect.signature(ToolReachEnv.__init__).parameters.values()
    runner_sets = ("condition", "obs_mode", "render_mode")
    return tuple(p.name for p in parameters if p.kind is p.KEYWORD_ONLY and p.name not in runner_sets)


def add_key_values(
    parser: argparse.ArgumentParser,
    flag: str,
    help: str,
    *,
    parse: Callable[[str], Any] = json_value,
    none_when_unset: bool = False,
    keys: Sequence[str] | None = None,
) -> None:
    """A repeatable ``FLAG KEY=VALUE`` option; ``args`` gets the list of ``(key, value)`` pairs.

    ``none_when_unset`` makes it None (instead of an empty list) when the flag is not given,
    for commands whose default comes from elsewhere (e.g. a run directory). ``keys``, if
    given, are the only keys accepted (a misspelt one gets the closest as a suggestion).
    """
    typed = (
        key_value
        if parse is json_value and keys is None
        else functools.partial(key_value, parse=parse, keys=keys)
    )
    parser.add_argument(
        flag,
        type=typed,
        action="append",
        default=None if none_when_unset else [],
        metavar="KEY=VALUE",
        help=help,
    )


def conditions(values: Sequence[str] | None) -> tuple[str, ...]:
    """The conditions named on the command line: none = the paper's three, ``all`` = every one.

    Raises:
        RunError: an unknown condition.
    """
    if not values:
        return DEFAULT_CONDITIONS
    if list(values) == ["all"]:
        return CONDITIONS
    for value in values:
        if value not in CONDITIONS:
            raise RunError(
                f"unknown condition {value!r}{did_you_mean(value, (*CONDITIONS, 'all'))}:"
                f" use {', '.join(CONDITIONS)} or 'all'"
            )
    return tuple(values)


def add_protocol_arguments(
    parser: argparse.ArgumentParser, *, trials: int, steps: int, seed: int = 0
) -> None:
    """The protocol's options (conditions, trials, steps, seed, workers, batch size, env, progress)."""
    parser.add_argument(
        "--conditions",
        nargs="+",
        metavar="COND",
        help=f"conditions ({', '.join(CONDITIONS)} or all; default: {' '.join(DEFAULT_CONDITIONS)})",
    )
    parser.add_argument(
        "--trials",
        type=bounded_int(MAX_TRIALS),
        default=trials,
        help=f"trials per condition (default {trials}, at most {MAX_TRIALS})",
    )
    parser.add_argument(
        "--steps",
        type=bounded_int(MAX_STEPS),
        default=steps,
        help=f"env steps per trial (default {steps}, at most {MAX_STEPS})",
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=seed, help=f"base seed of the trials (default {seed})"
    )
    parser.add_argument(
        "--workers", type=positive_int, help="worker processes (default and most: the usable cores)"
    )
    parser.add_argument(
        "--batch-size",
        type=positive_int,
        help="envs driven by one policy instance (default: balanced over the workers, <= 100)",
    )
    add_key_values(
        parser,
        "--env",
        "extra ToolReachEnv argument (JSON value), e.g. vision_noise_std=2; repeatable",
        keys=env_argument_names(),
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def add_ray_arguments(parser: argparse.ArgumentParser) -> None:
    """Where a Ray Tune command runs: ``--address`` (a cluster's head) or ``--ray-cpus`` (a local instance)."""
    parser.add_argument("--address", help="the Ray cluster's head, HOST:PORT (default: a local Ray instance)")
    parser.add_argument(
        "--ray-cpus",
        type=positive_int,
        metavar="N",
        help="CPUs of the local Ray instance (default: all cores)",
    )


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """Where the trials run: ``--backend {local,ray}``, ``--address``, ``--ray-cpus``.

    None of them changes the results, so none enters a run's fingerprint.
    """
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local worker processes (default) or Ray tasks (needs the ray extra)",
    )
    parser.add_argument(
        "--address",
        help="with --backend ray: the Ray cluster's head, HOST:PORT (default: start a local Ray instance)",
    )
    parser.add_argument(
        "--ray-cpus",
        type=positive_int,
        metavar="N",
        help="with --backend ray: CPUs of the local Ray instance, or at most N tasks at once on a cluster",
    )
