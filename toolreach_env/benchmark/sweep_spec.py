"""What a parameter sweep evaluates (:class:`SweepSpec`), and what a point's evaluation is.

A sweep varies an agent's options over a grid or an Optuna search
(:mod:`~toolreach_env.benchmark.search_space`), runs the benchmark protocol at every point
and ranks the points by an objective: one of :data:`METRICS` of the protocol's summary,
averaged over the conditions or of one condition (``moving_both.accuracy``). Its JSON form
(:meth:`SweepSpec.to_dict`) is what ``OUT/sweep.json`` holds and ``--resume`` compares; a
:class:`SweepPoint` is one evaluated point.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from toolreach_env.benchmark.errors import RunError
from toolreach_env.benchmark.protocol import ProtocolConfig
from toolreach_env.benchmark.search_space import SearchSpace

__all__ = ["METRICS", "SweepPoint", "SweepSpec", "objective_value"]

METRICS = {"accuracy": "max", "pick_rate": "max", "time_mean": "min", "error_mean": "min"}
"""Per-condition summary metrics an objective can name, with the direction that is better."""


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep evaluates.

    Attributes:
        agent: agent name or ``"module:factory"``.
        protocol: the protocol of every point (its seed is the search's base seed).
        fixed_options: agent options common to every point.
        grid: ``(option, values)`` pairs: every combination is a point (a grid sweep).
        search: ``(option, (distribution, *arguments))`` pairs for Optuna (a search).
        samples: points Optuna evaluates.
        objective: ``METRIC`` (mean over the conditions) or ``CONDITION.METRIC``.
        mode: ``"max"`` or ``"min"``; None = the metric's better direction.
        confirm: best points rerun on ``confirm_seed``.
        confirm_seed: base seed of the reruns (default: the protocol's seed + 1000).

    Raises:
        RunError: neither or both of ``grid`` and ``search``, an option swept twice or both
            swept and fixed, a bad distribution, objective, mode, ``samples`` or ``confirm``.
    """

    agent: str
    protocol: ProtocolConfig
    fixed_options: tuple[tuple[str, Any], ...] = ()
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    search: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    samples: int = 10
    objective: str = "accuracy"
    mode: str | None = None
    confirm: int = 3
    confirm_seed: int | None = None

    def __post_init__(self) -> None:
        if bool(self.grid) == bool(self.search):
            raise RunError("give either --grid or --search options (one kind, at least one option)")
        clash = sorted(set(self.space.names) & {name for name, _ in self.fixed_options})
        if clash:
            raise RunError(f"option {clash[0]!r} is both swept and fixed (--agent-option)")
        metric = self._check_objective()
        if self.mode not in (None, "max", "min"):
            raise RunError(f"mode={self.mode!r} is invalid: expected max or min")
        if not isinstance(self.confirm, int) or self.confirm < 0:
            raise RunError(f"confirm must be a non-negative integer, got {self.confirm!r}")
        object.__setattr__(self, "mode", self.mode or METRICS[metric])
        if self.confirm_seed is None:
            object.__setattr__(self, "confirm_seed", self.protocol.seed + 1000)

    def _check_objective(self) -> str:
        """The objective's metric, after checking the objective names a metric (and a condition of the protocol)."""
        condition, _, metric = self.objective.rpartition(".")
        if metric not in METRICS:
            raise RunError(
                f"--objective {self.objective!r}: expected [CONDITION.]METRIC, METRIC one of {', '.join(METRICS)}"
            )
        if condition and condition not in self.protocol.conditions:
            raise RunError(f"--objective {self.objective!r}: condition {condition!r} is not in the protocol")
        return metric

    @property
    def space(self) -> SearchSpace:
        """The swept options (checked: see :class:`SearchSpace`)."""
        return SearchSpace(grid=self.grid, search=self.search, samples=self.samples)

    @property
    def options(self) -> list[str]:
        """The swept option names, in order."""
        return self.space.names

    @property
    def rerun_seed(self) -> int:
        """The base seed of the reruns (``confirm_seed``, set by the constructor)."""
        assert self.confirm_seed is not None
        return self.confirm_seed

    @property
    def direction(self) -> str:
        """``"max"`` or ``"min"``: the better way of the objective (``mode``, set by the constructor)."""
        assert self.mode is not None
        return self.mode

    def to_dict(self) -> dict[str, Any]:
        """JSON form (what ``OUT/sweep.json`` holds and ``--resume`` compares)."""
        data = {
            "agent": self.agent,
            "protocol": self.protocol.to_dict(),
            "fixed_options": dict(self.fixed_options),
            "grid": dict(self.grid),
            "search": dict(self.search),
            "samples": self.samples if self.search else None,
            "objective": self.objective,
            "mode": self.mode,
            "confirm": self.confirm,
            "confirm_seed": self.confirm_seed,
        }
        result: dict[str, Any] = json.loads(json.dumps(data))
        return result


@dataclass(frozen=True)
class SweepPoint:
    """An evaluated point: its options, objective and run directory, and its rerun if it had one."""

    params: dict[str, Any]
    objective: float | None
    run: str
    summary: dict[str, Any]
    confirm_objective: float | None = None
    confirm_run: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON form, without the summary (the run directory holds it); the rerun's keys only if rerun."""
        data: dict[str, Any] = {"params": self.params, "objective": self.objective, "run": self.run}
        if self.confirm_run is not None:
            data.update(confirm_objective=self.confirm_objective, confirm_run=self.confirm_run)
        return data


def objective_value(summary: Mapping[str, Any], objective: str) -> float | None:
    """The objective of a run's summary: one condition's metric, or its mean over conditions.

    None when a condition has no value of the metric (e.g. no success to time).
    """
    condition, _, metric = objective.rpartition(".")
    blocks = [summary[condition]] if condition else list(summary.values())
    values = [b["overall"][metric] for b in blocks]
    if any(v is None for v in values) or not values:
        return None
    return float(sum(values) / len(values))
