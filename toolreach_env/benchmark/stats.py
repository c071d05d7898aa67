"""Statistics of per-trial records: rates with Wilson intervals, means with t intervals.

:func:`summarize` aggregates the records of a run per condition (``overall``) and per
speed (``by_speed``); every number carries its 95 % interval.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from toolreach_env.conditions import CONDITIONS

__all__ = [
    "SPEED_BANDS",
    "group_stats",
    "mean_interval",
    "speed_band",
    "summarize",
    "t_quantile",
    "wilson_interval",
]

SPEED_BANDS: tuple[tuple[str, float, float], ...] = (("0-2", 0.0, 2.0), ("3-5", 3.0, 5.0), ("6-8", 6.0, 8.0))
"""Speed bands (name, lowest, highest speed in px/step, inclusive) that pool the benchmark's
nine speed levels into slow, medium and fast."""


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial rate (95 % by default); ``(0, 1)`` for n = 0."""
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= n:
        raise ValueError(f"successes must lie in [0, n], got {successes} of {n}")
    p = successes / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def _t_cdf(x: float, df: int) -> float:
    """Student t CDF for ``x >= 0`` by Simpson integration of the density."""
    log_norm = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
    grid = np.linspace(0.0, x, 2001)
    density = np.exp(log_norm - (df + 1) / 2 * np.log1p(grid * grid / df))
    h = x / 2000
    integral = h / 3 * (density[0] + density[-1] + 4 * density[1:-1:2].sum() + 2 * density[2:-1:2].sum())
    return 0.5 + float(integral)


def t_quantile(probability: float, df: int) -> float:
    """The ``probability`` quantile (> 0.5) of Student's t with ``df`` degrees of freedom."""
    if not 0.5 < probability < 1.0:
        raise ValueError(f"probability must lie in (0.5, 1), got {probability}")
    if df < 1:
        raise ValueError(f"df must be >= 1, got {df}")
    low, high = 0.0, 1.0
    while _t_cdf(high, df) < probability:
        high *= 2.0
    for _ in range(60):
        middle = 0.5 * (low + high)
        if _t_cdf(middle, df) < probability:
            low = middle
        else:
            high = middle
    return 0.5 * (low + high)


def mean_interval(
    values: Sequence[float] | np.ndarray, *, lower_bound: float | None = None
) -> tuple[float | None, float | None, float | None]:
    """Mean and 95 % Student t interval; ``(None, None, None)`` for no values, a point for one.

    ``lower_bound`` clips the interval of a quantity that cannot go below it (time, error).
    """
    data = np.asarray(values, dtype=np.float64)
    if data.size == 0:
        return None, None, None
    mean = float(data.mean())
    if data.size == 1:
        return mean, mean, mean
    half = t_quantile(0.975, data.size - 1) * float(data.std(ddof=1)) / math.sqrt(data.size)
    low = mean - half if lower_bound is None else max(lower_bound, mean - half)
    return mean, low, mean + half


def group_stats(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    n = len(records)
    successes = sum(bool(r["success"]) for r in records)
    picks = sum(bool(r["picked"]) for r in records)
    times = [r["time"] for r in records if r["success"] and r["time"] is not None]
    errors = [r["error"] for r in records]
    time_mean, time_low, time_high = mean_interval(times, lower_bound=0.0)
    error_mean, error_low, error_high = mean_interval(errors, lower_bound=0.0)
    return {
        "n": n,
        "accuracy": successes / n if n else None,
        "accuracy_ci": list(wilson_interval(successes, n)),
        "pick_rate": picks / n if n else None,
        "pick_rate_ci": list(wilson_interval(picks, n)),
        "time_mean": time_mean,
        "time_ci": [time_low, time_high],
        "time_n": len(times),
        "error_mean": error_mean,
        "error_ci": [error_low, error_high],
    }


def speed_band(speed: float) -> str | None:
    """The name of the :data:`SPEED_BANDS` band holding ``speed``, None outside every band."""
    for name, low, high in SPEED_BANDS:
        if low <= speed <= high:
            return name
    return None


def summarize(records: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Aggregate per-trial records per condition: ``overall``, ``by_speed`` and ``by_band``.

    ``by_band`` pools the speeds of each of :data:`SPEED_BANDS` that the records hold.

    Accuracy and pick rate carry 95 % Wilson intervals; mean time (over successful trials)
    and mean error (over all trials) carry 95 % t intervals. Records are sorted by
    ``(condition, trial)`` first, so the summary does not depend on the order trials
    finished in.
    """
    ordered = sorted(records, key=lambda r: (CONDITIONS.index(r["condition"]), r["trial"]))
    summary: dict[str, Any] = {}
    for condition in CONDITIONS:
        group = [r for r in ordered if r["condition"] == condition]
        if not group:
            continue
        speeds = sorted({float(r["speed"]) for r in group})
        summary[condition] = {
            "overall": group_stats(group),
            "by_speed": {
                f"{speed:g}": group_stats([r for r in group if float(r["speed"]) == speed])
                for speed in speeds
            },
            "by_band": {
                name: group_stats([r for r in group if speed_band(float(r["speed"])) == name])
                for name, _, _ in SPEED_BANDS
                if any(speed_band(speed) == name for speed in speeds)
            },
        }
    return summary
