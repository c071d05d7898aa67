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

Against an agent trained with several seeds, :func:`seed_comparisons` compares each seed's
run with a reference run (e.g. the untrained agent) on the trials they share, per condition:

* the exact McNemar test of every seed, with Holm's correction (:func:`holm`) over every
  test of the table, so that "some test is significant" holds at the stated level for the
  whole table, not for each test alone;
* the reference's accuracy minus the agent's with a seed-level 95 % interval: a two-level
  bootstrap that resamples the seeds with replacement and, within each resampled seed, the
  trials with replacement within each stratum (the protocol's speed levels), pairs kept
  together (:func:`seed_bootstrap`). With one seed it is the stratified paired bootstrap of
  the trials.

The bootstraps are seeded, so a comparison prints the same numbers every time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from toolreach_env.benchmark.stats import mean_interval, wilson_interval
from toolreach_env.conditions import CONDITIONS

__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "AgentRow",
    "MeanDifference",
    "PairedComparison",
    "SIGNIFICANCE",
    "SeedTest",
    "compare_runs",
    "discordant",
    "holm",
    "mcnemar_exact",
    "paired_bootstrap",
    "paired_markdown",
    "percentile_interval",
    "seed_bootstrap",
    "seed_comparison_markdown",
    "seed_comparisons",
    "seed_trial_indices",
    "shared_trials",
    "stratified_indices",
    "trial_outcomes",
]

BOOTSTRAP_RESAMPLES = 10_000
"""Bootstrap resamples per interval."""
SIGNIFICANCE = 0.05
"""The level of the tables' "significant" column."""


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
    low, high = percentile_interval(means, confidence)
    return MeanDifference(n, float(difference.mean()), low, high)


def percentile_interval(resampled: np.ndarray, confidence: float = 0.95) -> tuple[float, float]:
    """The percentile bootstrap interval of resampled statistics ``(resamples,)``: their
    ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    alpha = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(resampled, [alpha, 100.0 - alpha], axis=0)
    return float(low), float(high)


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given.

    The i-th smallest of m p-values becomes ``max over j <= i of min(1, (m - j + 1) p_(j))``;
    rejecting every test whose adjusted p is below alpha controls the family-wise error rate
    at alpha for any dependence between the tests.
    """
    p = np.asarray(p_values, dtype=np.float64)
    if p.ndim != 1:
        raise ValueError(f"p_values must be a flat sequence, got shape {p.shape}")
    if np.any(~np.isfinite(p)) or np.any((p < 0.0) | (p > 1.0)):
        raise ValueError(f"p_values must lie in [0, 1], got {p.tolist()}")
    order = np.argsort(p, kind="stable")
    m = p.size
    stepped = np.maximum.accumulate(np.minimum(1.0, (m - np.arange(m)) * p[order]))
    adjusted = np.empty(m)
    adjusted[order] = stepped
    return [float(x) for x in adjusted]


def stratified_indices(
    strata: Sequence[Any] | np.ndarray, shape: tuple[int, ...], rng: np.random.Generator
) -> np.ndarray:
    """Bootstrap indices that keep each stratum's size: ``(*shape, n)`` ints into ``0..n-1``.

    Position j of every resample draws, with replacement, one of the members of j's stratum
    (``strata``: n labels, e.g. the trials' speeds), so each resample holds as many trials
    of each stratum as the data do, as the protocol's trials do. A stratum of one trial is
    always drawn as itself: stratification needs several trials per stratum to resample.
    """
    labels = np.asarray(strata)
    if labels.ndim != 1:
        raise ValueError(f"strata must be one label per trial, got shape {labels.shape}")
    out = np.empty((*shape, labels.size), dtype=np.intp)
    for label in np.unique(labels):
        members = np.flatnonzero(labels == label)
        out[..., members] = members[rng.integers(0, members.size, size=(*shape, members.size))]
    return out


def seed_trial_indices(
    n_seeds: int, strata: Sequence[Any] | np.ndarray, resamples: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Two-level bootstrap indices: seeds ``(resamples, n_seeds)`` drawn with replacement and,
    for each drawn seed, trials ``(resamples, n_seeds, n)`` drawn within ``strata``."""
    if n_seeds < 1:
        raise ValueError(f"n_seeds must be >= 1, got {n_seeds}")
    seeds = rng.integers(0, n_seeds, size=(resamples, n_seeds))
    return seeds, stratified_indices(strata, (resamples, n_seeds), rng)


def seed_bootstrap(
    values: Sequence[Sequence[float]] | np.ndarray,
    strata: Sequence[Any] | np.ndarray,
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    confidence: float = 0.95,
    seed: int = 0,
) -> MeanDifference:
    """Mean of ``values`` (seeds x trials) over seeds and trials, with its seed-level interval.

    The interval is the percentile interval of the two-level bootstrap of
    :func:`seed_trial_indices`: seeds resampled, then each seed's trials within ``strata``
    (one label per trial). For a paired difference pass ``reference - agent`` per trial.
    ``n`` of the result is the number of trials per seed.
    """
    data = np.asarray(values, dtype=np.float64)
    if data.ndim != 2 or data.shape[0] < 1:
        raise ValueError(f"values must be seeds x trials, got shape {data.shape}")
    if np.shape(strata) != (data.shape[1],):
        raise ValueError(
            f"strata must hold one label per trial ({data.shape[1]}), got shape {np.shape(strata)}"
        )
    if data.shape[1] == 0:
        return MeanDifference(0, None, None, None)
    rng = np.random.default_rng(seed)
    seeds, trials = seed_trial_indices(data.shape[0], strata, resamples, rng)
    means = data[seeds[..., None], trials].mean(axis=(1, 2))
    low, high = percentile_interval(means, confidence)
    return MeanDifference(data.shape[1], float(data.mean()), low, high)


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


def shared_trials(runs: Sequence[Sequence[Mapping[str, Any]]]) -> list[tuple[str, int]]:
    """The ``(condition, trial)`` keys every run holds with the first run's start layout
    (``spec``, where both records hold one), in the first run's order."""
    if not runs:
        return []
    first, *others = [_by_trial(records) for records in runs]
    return [k for k in first if all(k in other and _same_trial(first[k], other[k]) for other in others)]


def trial_outcomes(
    runs: Sequence[Sequence[Mapping[str, Any]]], keys: Sequence[tuple[str, int]]
) -> tuple[np.ndarray, np.ndarray]:
    """Success of each run at each key ``(runs, keys)`` bool, and each key's speed ``(keys,)``
    in px/step (from the first run): the stratum of the trial in the protocol."""
    tables = [_by_trial(records) for records in runs]
    success = np.array([[bool(table[k]["success"]) for k in keys] for table in tables], dtype=bool)
    speeds = np.array([float(tables[0][k]["speed"]) for k in keys]) if tables else np.zeros(0)
    return success.reshape(len(runs), len(keys)), speeds


def discordant(first: np.ndarray, second: np.ndarray) -> tuple[int, int]:
    """Pairs where only the first succeeds and pairs where only the second does (bool arrays)."""
    return int(np.sum(first & ~second)), int(np.sum(~first & second))


def compare_runs(
    first: Sequence[Mapping[str, Any]], second: Sequence[Mapping[str, Any]], *, seed: int = 0
) -> list[PairedComparison]:
    """Paired statistics of two runs' records, one entry per condition they share.

    Trials pair when condition, index and start layout (``spec``, when both records hold
    one) agree; trials of one run only are left out.
    """
    a, b = _by_trial(first), _by_trial(second)
    keys = shared_trials([first, second])
    results = []
    for condition in CONDITIONS:
        pairs = sorted(k for k in keys if k[0] == condition)
        if not pairs:
            continue
        success = np.array([[bool(a[k]["success"]), bool(b[k]["success"])] for k in pairs])
        both = int(np.sum(success[:, 0] & success[:, 1]))
        first_only, second_only = discordant(success[:, 0], success[:, 1])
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


@dataclass(frozen=True)
class SeedTest:
    """One run of an agent against the reference run, one condition.

    Attributes:
        run: the run's label (e.g. ``sac-seed0``).
        accuracy: the run's accuracy (fraction) and its 95 % Wilson interval.
        reference_only, agent_only: discordant pairs (only the reference / only this run succeeds).
        p: exact McNemar p-value on success.
        holm_p: ``p`` adjusted by Holm over every test of the table (:func:`seed_comparisons`).
        difference: reference minus run accuracy (fraction) with the stratified paired
            bootstrap interval of the trials.
    """

    run: str
    accuracy: tuple[float, float, float]
    reference_only: int
    agent_only: int
    p: float
    holm_p: float
    difference: MeanDifference


@dataclass(frozen=True)
class AgentRow:
    """An agent (one run, or several seeds) against the reference run, one condition.

    Attributes:
        agent: the agent's label.
        condition: the condition.
        n: trials every run of the agent and the reference share.
        accuracy: mean accuracy over the seeds (fraction) and its 95 % interval: Wilson for
            one run, the seed-level bootstrap (:func:`seed_bootstrap`) for several.
        difference: reference minus agent accuracy (fraction), seed-level 95 % bootstrap
            interval (:func:`seed_bootstrap`).
        seed_t: for several seeds, the same difference with the 95 % Student t interval of
            the seeds' differences (``n``: seeds); None for one run. With few seeds the
            bootstrap, which can only recombine the seeds it has, is narrower than this.
        tests: one per seed run, in the order given.
    """

    agent: str
    condition: str
    n: int
    accuracy: tuple[float, float, float]
    difference: MeanDifference
    seed_t: MeanDifference | None
    tests: tuple[SeedTest, ...]


def _rate(successes: np.ndarray) -> tuple[float, float, float]:
    low, high = wilson_interval(int(successes.sum()), successes.size)
    return float(successes.mean()), low, high


def _seed_test(run: str, reference: np.ndarray, agent: np.ndarray, speeds: np.ndarray, seed: int) -> SeedTest:
    reference_only, agent_only = discordant(reference, agent)
    p = mcnemar_exact(reference_only, agent_only)
    difference = seed_bootstrap((reference.astype(float) - agent)[None, :], speeds, seed=seed)
    return SeedTest(run, _rate(agent), reference_only, agent_only, p, p, difference)


def _seed_t(tests: Sequence[SeedTest]) -> MeanDifference | None:
    """The seeds' mean difference with its Student t interval; None for fewer than two seeds."""
    if len(tests) < 2:
        return None
    mean, low, high = mean_interval(
        [test.difference.mean for test in tests if test.difference.mean is not None]
    )
    return MeanDifference(len(tests), mean, low, high)


def _agent_rows(
    label: str,
    reference: Sequence[Mapping[str, Any]],
    runs: Mapping[str, Sequence[Mapping[str, Any]]],
    seed: int,
) -> list[AgentRow]:
    keys = shared_trials([reference, *runs.values()])
    rows = []
    for condition in CONDITIONS:
        ours = [k for k in keys if k[0] == condition]
        if not ours:
            continue
        success, speeds = trial_outcomes([reference, *runs.values()], ours)
        first, agent = success[0], success[1:]
        tests = tuple(_seed_test(name, first, agent[i], speeds, seed) for i, name in enumerate(runs))
        if len(runs) == 1:
            accuracy = tests[0].accuracy
        else:
            mean = seed_bootstrap(agent, speeds, seed=seed)
            assert mean.low is not None and mean.high is not None  # the condition has trials
            accuracy = (float(agent.mean()), mean.low, mean.high)
        difference = seed_bootstrap(first[None, :].astype(float) - agent, speeds, seed=seed)
        rows.append(AgentRow(label, condition, len(ours), accuracy, difference, _seed_t(tests), tests))
    return rows


def seed_comparisons(
    reference: Sequence[Mapping[str, Any]],
    agents: Mapping[str, Mapping[str, Sequence[Mapping[str, Any]]]],
    *,
    seed: int = 0,
) -> list[AgentRow]:
    """Every agent against the reference run, per condition, on the trials they share.

    Args:
        reference: the reference run's records (e.g. the untrained agent's).
        agents: label -> {run label -> records}: one run, or one per training seed.
        seed: seed of the bootstraps.

    Returns:
        One row per agent and condition (agents in the order given, conditions in
        :data:`~toolreach_env.conditions.CONDITIONS` order); every run's McNemar p is
        Holm-adjusted over all the tests of the returned rows.
    """
    rows = [
        row for label, runs in agents.items() if runs for row in _agent_rows(label, reference, runs, seed)
    ]
    adjusted = iter(holm([test.p for row in rows for test in row.tests]))
    return [
        replace(row, tests=tuple(replace(test, holm_p=next(adjusted)) for test in row.tests)) for row in rows
    ]


def _points(d: MeanDifference) -> str:
    if d.mean is None or d.low is None or d.high is None:
        return "-"
    return f"{100 * d.mean:+.1f} [{100 * d.low:+.1f}, {100 * d.high:+.1f}]"


def _percent(rate: tuple[float, float, float]) -> str:
    return f"{100 * rate[0]:.1f} [{100 * rate[1]:.1f}, {100 * rate[2]:.1f}]"


def _significant(difference: MeanDifference, seed_t: MeanDifference | None, test: SeedTest | None) -> str:
    """The "significant" cell: yes if every interval shown excludes 0 and, for a tested run,
    its Holm p is below :data:`SIGNIFICANCE`; else no (the difference is not significant)."""
    intervals = [d for d in (difference, seed_t) if d is not None]
    bounds = [(d.low, d.high) for d in intervals if d.low is not None and d.high is not None]
    if len(bounds) < len(intervals):
        return "-"
    excluded = all(low > 0.0 or high < 0.0 for low, high in bounds)
    return "yes" if excluded and (test is None or test.holm_p < SIGNIFICANCE) else "no"


def _line(
    label: str,
    seeds: int,
    n: int,
    accuracy: tuple[float, float, float],
    difference: MeanDifference,
    seed_t: MeanDifference | None,
    test: SeedTest | None,
) -> str:
    t_cell = "-" if seed_t is None else _points(seed_t)
    counts = "- | - | -"
    if test is not None:
        counts = f"{test.reference_only} / {test.agent_only} | {_p(test.p)} | {_p(test.holm_p)}"
    return (
        f"| {label} | {seeds} | {n} | {_percent(accuracy)} | {_points(difference)} | {t_cell} |"
        f" {_significant(difference, seed_t, test)} | {counts} |"
    )


def _row_lines(row: AgentRow) -> list[str]:
    """The table lines of one agent: one line for one run; else the seeds' line, then each seed's."""
    if len(row.tests) == 1:
        return [_line(row.agent, 1, row.n, row.accuracy, row.difference, None, row.tests[0])]
    lines = [_line(row.agent, len(row.tests), row.n, row.accuracy, row.difference, row.seed_t, None)]
    for test in row.tests:
        lines.append(_line(test.run, 1, row.n, test.accuracy, test.difference, None, test))
    return lines


def seed_comparison_markdown(rows: Sequence[AgentRow], reference: str) -> str:
    """The markdown of :func:`seed_comparisons`: one table per condition."""
    tests = sum(len(row.tests) for row in rows)
    lines = [
        f"Each agent against {reference} on the trials both hold (same condition, index and start"
        f" layout). Accuracy in % with its 95 % interval (one run: Wilson; several seeds: the mean over"
        f" seeds with the seed-level bootstrap interval). Difference: {reference} minus the agent, in"
        " points, with the 95 % seed-level bootstrap interval (seeds resampled, then each seed's trials"
        " within each speed level; one run: its trials only) and, for several seeds, the 95 % Student t"
        " interval of the seeds' differences (wider than the bootstrap with few seeds: the bootstrap"
        " only recombines the seeds it has). Significant: every interval shown excludes 0 and, for a"
        f" run, its Holm p is below {SIGNIFICANCE}; otherwise the difference is not significant. Discordant trials: only"
        f" {reference} / only the agent succeeds. McNemar: exact two-sided p of each run; Holm: that p"
        f" adjusted over all {tests} tests of this section (all conditions).",
        "",
    ]
    for condition in CONDITIONS:
        ours = [row for row in rows if row.condition == condition]
        if not ours:
            continue
        lines += [
            f"### {condition}",
            "",
            f"| agent | seeds | n | accuracy % [95% CI] | {reference} - agent, points: bootstrap [95% CI] |"
            f" t over seeds [95% CI] | significant | discordant ({reference} / agent) | McNemar p | Holm p |",
            "|---|---:|---:|---:|---:|---:|---|---:|---:|---:|",
        ]
        for row in ours:
            lines += _row_lines(row)
        lines.append("")
    return "\n".join(lines)
