"""The search-space language of ``toolreach sweep`` and ``toolreach tune-rl``.

``--grid KEY=V1,V2,...`` lists the values of one option (every combination of the grids is a
point); ``--search KEY=DIST:ARGS`` lets Optuna draw it: ``uniform:LOW:HIGH``,
``loguniform:LOW:HIGH``, ``int:LOW:HIGH`` (both ends included) or ``choice:A,B,...``. Values
are read as JSON (a plain string otherwise), and a list of values that is itself JSON keeps
its commas: ``--grid net_arch=[64,64],[128,128]`` has two values. A :class:`SearchSpace`
holds the parsed options and checks them; :func:`point_name` names a point's folder. Nothing
here imports Ray: the Tune driver (:mod:`~toolreach_env.benchmark.tuning`) turns a space into
Tune's.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from toolreach_env.benchmark.errors import RunError

__all__ = [
    "DISTRIBUTIONS",
    "SearchSpace",
    "check_distribution",
    "describe",
    "format_value",
    "parse_grid",
    "parse_search",
    "point_name",
]

DISTRIBUTIONS = ("uniform", "loguniform", "int", "choice")
"""How ``--search KEY=DIST:...`` draws a value."""


def _value(text: str) -> Any:
    # JSON as it is (lists stay lists: a point's options are stored and compared as JSON)
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _values(raw: str) -> tuple[Any, ...]:
    """Comma-separated values: one JSON array if they form one (``[1,2],[3]``), else each part."""
    try:
        values = json.loads(f"[{raw}]")
    except json.JSONDecodeError:
        return tuple(_value(part) for part in raw.split(",") if part != "")
    return tuple(values)


def parse_grid(text: str) -> tuple[str, tuple[Any, ...]]:
    """argparse type of ``--grid KEY=V1,V2,...`` (each value read as JSON, else a string)."""
    key, sep, raw = text.partition("=")
    if not sep or not key or not raw:
        raise argparse.ArgumentTypeError(f"expected KEY=V1,V2,..., got {text!r}")
    return key, _values(raw)


def parse_search(text: str) -> tuple[str, tuple[Any, ...]]:
    """argparse type of ``--search KEY=DIST:ARGS`` (``uniform:0.1:0.5``, ``choice:a,b``)."""
    key, sep, raw = text.partition("=")
    kind, _, rest = raw.partition(":")
    if not sep or not key or not kind:
        raise argparse.ArgumentTypeError(
            f"expected KEY=DIST:ARGS (DIST one of {', '.join(DISTRIBUTIONS)}), got {text!r}"
        )
    if kind == "choice":
        return key, (kind, *_values(rest))
    return key, (kind, *(_value(p) for p in rest.split(":") if p != ""))


def check_distribution(name: str, dist: Sequence[Any]) -> None:
    """Refuse a ``--search`` distribution that Optuna cannot draw from.

    Raises:
        RunError: an unknown kind, a choice without values, or bounds that are not two
            numbers LOW < HIGH (0 < LOW for loguniform, integers for int).
    """
    kind, args = dist[0], dist[1:]
    if kind not in DISTRIBUTIONS:
        raise RunError(
            f"--search {name}={kind}:...: unknown distribution; use one of {', '.join(DISTRIBUTIONS)}"
        )
    if kind == "choice":
        if not args:
            raise RunError(f"--search {name}=choice: give the values, e.g. choice:a,b")
        return
    if len(args) != 2 or not all(isinstance(a, int | float) and not isinstance(a, bool) for a in args):
        raise RunError(f"--search {name}={kind}:LOW:HIGH needs two numbers, got {':'.join(map(str, args))!r}")
    low, high = args
    if not low < high or (kind == "loguniform" and low <= 0):
        raise RunError(
            f"--search {name}={kind}:{low}:{high}: need {'0 < ' if kind == 'loguniform' else ''}LOW < HIGH"
        )
    if kind == "int" and not all(float(a).is_integer() for a in args):
        raise RunError(f"--search {name}=int:{low}:{high}: LOW and HIGH must be integers")


@dataclass(frozen=True)
class SearchSpace:
    """The options a search varies, and how.

    Attributes:
        grid: ``(option, values)`` pairs: every combination is a point.
        search: ``(option, (distribution, *arguments))`` pairs Optuna draws from.
        samples: points Optuna draws (a search only; a grid has :attr:`size` points).
        fixed: ``(option, value)`` pairs every point gets as they are (e.g. a training seed).

    Neither ``grid`` nor ``search`` is one point of the fixed values alone.

    Raises:
        RunError: both a grid and a search, an option varied twice, a grid without values,
            a bad distribution or ``samples`` < 1.
    """

    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    search: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    samples: int = 1
    fixed: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.grid and self.search:
            raise RunError("give --grid or --search options, not both")
        names = self.names
        if len(set(names)) != len(names):
            twice = sorted({n for n in names if names.count(n) > 1})
            raise RunError(f"an option is swept twice: {', '.join(twice)}")
        for name, values in self.grid:
            if not values:
                raise RunError(f"--grid {name}= has no values")
        for name, dist in self.search:
            check_distribution(name, dist)
        if not isinstance(self.samples, int) or self.samples < 1:
            raise RunError(f"samples must be a positive integer, got {self.samples!r}")

    @property
    def names(self) -> list[str]:
        """The varied option names, in order (without the fixed ones)."""
        return [name for name, _ in self.grid + self.search]

    @property
    def size(self) -> int:
        """Points the space holds: the grid's combinations, the search's samples, or 1."""
        if self.grid:
            return math.prod(len(values) for _, values in self.grid)
        return self.samples if self.search else 1

    def probe_points(self) -> list[dict[str, Any]]:
        """Points to try before a search starts, so that a bad value fails it at once.

        Every grid value (the other options at their first value), or each distribution's
        low end / first choice; ``[{}]`` without varied options.
        """
        if self.grid:
            first = {name: values[0] for name, values in self.grid}
            return [{**first, name: value} for name, values in self.grid for value in values]
        return [{name: args[0] for name, (_, *args) in self.search}]


def format_value(value: Any) -> str:
    """A value as tables and progress lines show it (floats to 4 significant digits)."""
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def describe(params: Mapping[str, Any]) -> str:
    """``key=value, ...`` of a point, in the mapping's order."""
    return ", ".join(f"{key}={format_value(value)}" for key, value in params.items())


def point_name(params: Mapping[str, Any]) -> str:
    """A readable, unique folder name of a point: ``key=value,...-<hash>``."""
    text = json.dumps(dict(sorted(params.items())), sort_keys=True)
    readable = ",".join(f"{k}={format_value(v)}" for k, v in sorted(params.items()))
    readable = re.sub(r"[^A-Za-z0-9_.,=+-]", "_", readable)[:80]
    return f"{readable}-{hashlib.sha256(text.encode()).hexdigest()[:8]}"
