"""Paired comparison of two runs: every agent faces the same trials, so compare trial by trial.

Two runs of one protocol hold the same trials (same condition, index and start layout); a
trial pairs the two agents' results. Per condition, :func:`compare_runs` gives

* an exact McNemar test on success: of the trials where exactly one agent succeeds, how
  often it is the first; under "no difference" that count is Binomial(discordant, 1/2),
  and the two-sided p-value is twice the smaller tail, capped at 1 (:func:`mcnemar_exact`);
* the mean difference (first run minus second) in time, over the trials both succeed in,
  and in error, over all paired trials, each with a 95 % paired bootstrap interval: the
  trials are resampled with replacement, pairs kept together, and the interval is the
  2.5 and 97.5 percentiles of the resampled mean differences (:func:`paired_bootstrap`).

The bootstrap is seeded, so a comparison prints the same numbers every time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from toolreach_env.conditions import CONDITIONS

__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "MeanDifference",
    "PairedComparison",
    "compare_runs",
    "mcnemar_exact",
    "paired_bootstrap",
    "paired_markdown",
]

BOOTSTRAP_RESAMPLES = 10_000
"""Bootstrap resamples per interval."""


def mcnemar_exact(first_only: int, second_only: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pair counts.

    Args:
        first_only: pairs where only the first agent succeeded.
        second_only: pairs where only the second agent succeeded.
    """
    if first_only < 0 or second_only < 0:
        raise ValueError(f"counts must be >= 0, got {first_only} and {second_only}")
    n = first_only + second_only
    if n == 0:
        return 1.0
    k = min(first_only, second_only)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


@dataclass(frozen=True)
class MeanDifference:
    """Mean of paired differences with its 95 % bootstrap interval (None without pairs)."""

    n: int
    mean: float | None
    low: float | None
    high: float | None


def paired_bootstrap(
    first: Sequence[float] | np.ndarray,
    second: Sequence[float] | np.ndarray,
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    confidence: float = 0.95,
    seed: int = 0,
) -> MeanDifference:
    """Mean of ``first - second`` and its percentile bootstrap interval, resampling pairs."""
    a, b = np.asarray(first, dtype=np.float64), np.asarray(second, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"first and second must be 1-d of one length, got shapes {a.shape} and {b.shape}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    n = a.size
    if n == 0:
        return MeanDifference(0, None, None, None)
    difference = a - b
    rng = np.random.default_rng(seed)
    means = difference[rng.integers(0, n, size=(resamples, n))].mean(axis=1)
    alpha = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(means, [alpha, 100.0 - alpha])
    return MeanDifference(n, float(difference.mean()), float(low), float(high))


@dataclass(frozen=True)
class PairedComparison:
    """One condition of two runs, trial by trial.

    Attributes:
        condition: the condition.
        n: paired trials (same condition, index and start layout in both runs).
        both, first_only, second_only, neither: success counts of the pairs.
        mcnemar_p: exact McNemar p-value on success.
        time: first minus second run's time (steps), over pairs both succeed in.
        error: first minus second run's error (px), over all pairs.
    """

    condition: str
    n: int
    both: int
    first_only: int
    second_only: int
    neither: int
    mcnemar_p: float
    time: MeanDifference
    error: MeanDifference


def _by_trial(records: Sequence[Mapping[str, Any]]) -> dict[tuple[str, int], Mapping[str, Any]]:
    return {(r["condition"], int(r["trial"])): r for r in records}


def _same_trial(first: Mapping[str, Any], second: Mapping[str, Any]) -> bool:
    spec1, spec2 = first.get("spec"), second.get("spec")
    return spec1 is None or spec2 is None or spec1 == spec2


def compare_runs(
    first: Sequence[Mapping[str, Any]], second: Sequence[Mapping[str, Any]], *, seed: int = 0
) -> list[PairedComparison]:
    """Paired statistics of two runs' records, one entry per condition they share.

    Trials pair when condition, index and start layout (``spec``, when both records hold
    one) agree; trials of one run only are left out.
    """
    a, b = _by_trial(first), _by_trial(second)
    keys = [k for k in a if k in b and _same_trial(a[k], b[k])]
    results = []
    for condition in CONDITIONS:
        pairs = sorted(k for k in keys if k[0] == condition)
        if not pairs:
            continue
        success = np.array([[bool(a[k]["success"]), bool(b[k]["success"])] for k in pairs])
        both = int(np.sum(success[:, 0] & success[:, 1]))
        first_only = int(np.sum(success[:, 0] & ~success[:, 1]))
        second_only = int(np.sum(~success[:, 0] & success[:, 1]))
        timed = [
            k
            for k, (s1, s2) in zip(pairs, success, strict=True)
            if s1 and s2 and a[k]["time"] is not None and b[k]["time"] is not None
        ]
        results.append(
            PairedComparison(
                condition=condition,
                n=len(pairs),
                both=both,
                first_only=first_only,
                second_only=second_only,
                neither=len(pairs) - both - first_only - second_only,
                mcnemar_p=mcnemar_exact(first_only, second_only),
                time=paired_bootstrap(
                    [a[k]["time"] for k in timed], [b[k]["time"] for k in timed], seed=seed
                ),
                error=paired_bootstrap(
                    [a[k]["error"] for k in pairs], [b[k]["error"] for k in pairs], seed=seed
                ),
            )
        )
    return results


def _difference(d: MeanDifference, digits: int) -> str:
    if d.mean is None:
        return "- (0)"
    return f"{d.mean:+.{digits}f} [{d.low:+.{digits}f}, {d.high:+.{digits}f}] ({d.n})"


def _p(p: float) -> str:
    return f"{p:.2g}" if p < 0.001 else f"{p:.3f}"


def paired_markdown(runs: Mapping[str, Sequence[Mapping[str, Any]]]) -> str:
    """The markdown table of :func:`compare_runs` for every pair of ``label -> records``."""
    labels = list(runs)
    lines = [
        "paired comparison (same trials): success counts (both / first only / second only /"
        " neither), exact McNemar p on success, mean difference first - second with 95 % paired"
        " bootstrap interval (pairs)",
        "",
        "| first vs second | condition | n | both / first / second / neither | McNemar p"
        " | time difference (steps) | error difference (px) |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for i, first in enumerate(labels):
        for second in labels[i + 1 :]:
            for c in compare_runs(runs[first], runs[second]):
                lines.append(
                    f"| {first} vs {second} | {c.condition} | {c.n} |"
                    f" {c.both} / {c.first_only} / {c.second_only} / {c.neither} | {_p(c.mcnemar_p)} |"
                    f" {_difference(c.time, 0)} | {_difference(c.error, 1)} |"
                )
    return "\n".join(lines) + "\n"
