"""Aggregates over runs x conditions (after Agarwal et al. 2021, "Deep RL at the edge of the
statistical precipice"): normalised scores, IQM, probability of improvement, performance profiles.

A *run* is one evaluation of an agent (one training seed, or the single run of an agent
without training); a *score* is a run's accuracy on one condition, normalised so that the
random agent scores 0 and the oracle 100 on that condition (:func:`normalised_scores`).
Over the ``runs x conditions`` scores of an agent:

* :func:`interquartile_mean` (IQM): the mean of the middle half of the scores (the lowest
  and highest ``floor(n / 4)`` dropped), robust to one outlying run and less noisy than the
  median;
* :func:`probability_of_improvement` P(X > Y): the chance that a run of X scores above a run
  of Y on a condition (ties count half), averaged over the conditions; 0.5 is "no
  difference";
* :func:`performance_profile`: for each threshold tau, the fraction of scores above tau.

Every aggregate carries a 95 % percentile interval from a stratified two-level bootstrap
(:func:`resample_accuracies`): per condition, the agent's runs are resampled with
replacement (the conditions are the strata, as in the paper's stratified bootstrap) and,
within each resampled run, its trials with replacement within each speed level. The
normalisers (random and oracle accuracies) are held fixed. With a single run the interval
reflects the trials only; with few seeds it understates the spread between seeds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from toolreach_env.benchmark.paired import (
    BOOTSTRAP_RESAMPLES,
    percentile_interval,
    seed_trial_indices,
    shared_trials,
    trial_outcomes,
)
from toolreach_env.conditions import CONDITIONS

__all__ = [
    "PROFILE_THRESHOLDS",
    "Aggregates",
    "Estimate",
    "Outcomes",
    "aggregate",
    "aggregates_markdown",
    "interquartile_mean",
    "normalised_scores",
    "outcomes",
    "performance_profile",
    "probability_of_improvement",
    "resample_accuracies",
]

PROFILE_THRESHOLDS = np.linspace(0.0, 110.0, 111)
"""Normalised-score thresholds of the performance profiles: 0 to 110 in steps of 1."""


@dataclass(frozen=True)
class Outcomes:
    """Trial successes of several agents on the trials they all share.

    Attributes:
        conditions: the conditions, in :data:`~toolreach_env.conditions.CONDITIONS` order.
        success: agent -> ``(runs, conditions, trials)`` bool.
        speeds: ``(conditions, trials)`` speed of each trial in px/step (the bootstrap's strata).
    """

    conditions: tuple[str, ...]
    success: Mapping[str, np.ndarray]
    speeds: np.ndarray


def outcomes(agents: Mapping[str, Sequence[Sequence[Mapping[str, Any]]]]) -> Outcomes:
    """The :class:`Outcomes` of ``agent -> [records of each run]``, on the trials every run of
    every agent holds with the same start layout.

    Raises:
        ValueError: no agent has a run, or the conditions hold unequal numbers of shared trials.
    """
    runs = [records for agent_runs in agents.values() for records in agent_runs]
    if not runs:
        raise ValueError("agents must hold at least one run")
    keys = shared_trials(runs)
    conditions = tuple(c for c in CONDITIONS if any(k[0] == c for k in keys))
    per_condition = [sorted(k for k in keys if k[0] == c) for c in conditions]
    if len({len(k) for k in per_condition}) > 1:
        counts = {c: len(k) for c, k in zip(conditions, per_condition, strict=True)}
        raise ValueError(
            f"the runs share unequal numbers of trials per condition ({counts}): rerun the short ones"
        )
    tables = [trial_outcomes(runs, k) for k in per_condition]
    success = np.stack([t[0] for t in tables], axis=1) if tables else np.zeros((len(runs), 0, 0), dtype=bool)
    speeds = np.stack([t[1] for t in tables]) if tables else np.zeros((0, 0))
    by_agent, start = {}, 0
    for agent, agent_runs in agents.items():
        by_agent[agent] = success[start : start + len(agent_runs)]
        start += len(agent_runs)
    return Outcomes(conditions, by_agent, speeds)


def resample_accuracies(
    success: np.ndarray, speeds: np.ndarray, resamples: int, rng: np.random.Generator
) -> np.ndarray:
    """Bootstrap accuracies ``(resamples, runs, conditions)`` of ``success`` (runs x conditions
    x trials): per condition, runs drawn with replacement, then each drawn run's trials
    within the speed levels ``speeds`` (conditions x trials)."""
    runs, n_conditions, _ = success.shape
    out = np.empty((resamples, runs, n_conditions))
    for c in range(n_conditions):
        picked, trials = seed_trial_indices(runs, speeds[c], resamples, rng)
        out[:, :, c] = success[:, c, :][picked[..., None], trials].mean(axis=-1)
    return out


def normalised_scores(
    accuracy: np.ndarray, random: np.ndarray | Sequence[float], oracle: np.ndarray | Sequence[float]
) -> np.ndarray:
    """``100 (accuracy - random) / (oracle - random)`` per condition (the last axis).

    Raises:
        ValueError: the oracle does not score above random on some condition.
    """
    low, high = np.asarray(random, dtype=np.float64), np.asarray(oracle, dtype=np.float64)
    if np.any(high <= low):
        raise ValueError(f"the oracle must score above random on every condition, got {high} and {low}")
    return 100.0 * (np.asarray(accuracy, dtype=np.float64) - low) / (high - low)


def interquartile_mean(scores: np.ndarray | Sequence[float], axis: int = -1) -> np.ndarray:
    """Mean of the middle half along ``axis``: sorted, the lowest and highest ``floor(n / 4)``
    dropped (scipy's ``trim_mean(scores, 0.25)``)."""
    data = np.sort(np.asarray(scores, dtype=np.float64), axis=axis)
    n = data.shape[axis]
    if n == 0:
        raise ValueError("scores must not be empty")
    cut = n // 4
    return np.asarray(np.take(data, np.arange(cut, n - cut), axis=axis).mean(axis=axis))


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) of scores ``x`` (..., runs of X, conditions) against ``y`` (..., runs of Y,
    conditions): per condition the fraction of (X run, Y run) pairs where X scores higher,
    ties counting half (the Mann-Whitney U over the number of pairs), averaged over conditions."""
    a, b = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if a.shape[-1] != b.shape[-1] or a.shape[-2] == 0 or b.shape[-2] == 0:
        raise ValueError(
            f"x and y must be (runs, conditions) with the same conditions, got {a.shape} and {b.shape}"
        )
    left, right = a[..., :, None, :], b[..., None, :, :]
    wins = (left > right).astype(np.float64) + 0.5 * (left == right)
    return np.asarray(wins.mean(axis=(-3, -2)).mean(axis=-1))


def performance_profile(scores: np.ndarray, thresholds: np.ndarray | Sequence[float]) -> np.ndarray:
    """Fraction of the scores (the last two axes: runs x conditions) above each threshold:
    ``(..., thresholds)``."""
    data = np.asarray(scores, dtype=np.float64)
    flat = data.reshape(*data.shape[:-2], -1)
    taus = np.asarray(thresholds, dtype=np.float64)
    return np.asarray((flat[..., None, :] > taus[:, None]).mean(axis=-1))


@dataclass(frozen=True)
class Estimate:
    """A point value with its 95 % bootstrap interval."""

    value: float
    low: float
    high: float


@dataclass(frozen=True)
class Aggregates:
    """The aggregates of several agents (:func:`aggregate`).

    Attributes:
        reference: the agent the probabilities of improvement are of.
        runs: agent -> number of runs.
        scores: agent -> ``(runs, conditions)`` normalised scores.
        iqm: agent -> IQM of its normalised scores.
        improvement: agent -> P(reference > agent) (0.5 for the reference itself).
        thresholds: ``(thresholds,)`` of the performance profiles.
        profiles: agent -> ``(3, thresholds)``: the fraction of scores above each threshold,
            then its interval's low and high.
    """

    reference: str
    conditions: tuple[str, ...]
    runs: Mapping[str, int]
    scores: Mapping[str, np.ndarray]
    iqm: Mapping[str, Estimate]
    improvement: Mapping[str, Estimate]
    thresholds: np.ndarray
    profiles: Mapping[str, np.ndarray]


def _estimate(point: np.ndarray | float, resampled: np.ndarray, confidence: float) -> Estimate:
    low, high = percentile_interval(resampled, confidence)
    return Estimate(float(point), low, high)


def aggregate(
    data: Outcomes,
    *,
    reference: str,
    random: str,
    oracle: str,
    thresholds: np.ndarray | Sequence[float] = PROFILE_THRESHOLDS,
    resamples: int = BOOTSTRAP_RESAMPLES,
    confidence: float = 0.95,
    seed: int = 0,
) -> Aggregates:
    """IQM, P(reference > agent) and performance profile of every agent of ``data``, each with
    its 95 % interval, on scores normalised by the mean accuracies of the ``random`` and
    ``oracle`` agents (held fixed in the bootstrap).

    Raises:
        ValueError: ``reference``, ``random`` or ``oracle`` is not an agent of ``data``.
    """
    for role, name in (("reference", reference), ("random", random), ("oracle", oracle)):
        if name not in data.success:
            raise ValueError(f"{role} must be one of the agents {sorted(data.success)}, got {name!r}")
    low, high = (data.success[name].mean(axis=(0, 2)) for name in (random, oracle))
    rng = np.random.default_rng(seed)
    taus = np.asarray(thresholds, dtype=np.float64)
    scores, boot = {}, {}
    for agent, success in data.success.items():
        scores[agent] = normalised_scores(success.mean(axis=2), low, high)
        boot[agent] = normalised_scores(resample_accuracies(success, data.speeds, resamples, rng), low, high)
    iqm = {
        agent: _estimate(
            interquartile_mean(scores[agent].ravel()),
            interquartile_mean(boot[agent].reshape(resamples, -1)),
            confidence,
        )
        for agent in scores
    }
    improvement = {
        agent: _estimate(
            probability_of_improvement(scores[reference], scores[agent]),
            probability_of_improvement(boot[reference], boot[agent]),
            confidence,
        )
        for agent in scores
    }
    alpha = 100.0 * (1.0 - confidence) / 2.0
    profiles = {
        agent: np.vstack(
            [
                performance_profile(scores[agent], taus),
                np.percentile(performance_profile(boot[agent], taus), [alpha, 100.0 - alpha], axis=0),
            ]
        )
        for agent in scores
    }
    runs = {agent: int(success.shape[0]) for agent, success in data.success.items()}
    return Aggregates(reference, data.conditions, runs, scores, iqm, improvement, taus, profiles)


def aggregates_markdown(result: Aggregates, *, random: str, oracle: str) -> str:
    """The markdown table of :func:`aggregate`: one line per agent."""
    ref = result.reference
    lines = [
        f"Normalised score per run and condition: 100 (accuracy - {random}) / ({oracle} - {random}), the"
        f" accuracies of {random} and {oracle} on that condition (0 = {random}, 100 = {oracle}; above 100 is"
        f" above {oracle}). Over the runs x conditions ({', '.join(result.conditions)}) of each agent: IQM, the"
        " mean of the middle half of the scores; P(" + ref + " > agent), the probability that a run of"
        f" {ref} scores above a run of the agent on a condition (ties half), averaged over conditions (0.5:"
        " no difference). 95 % intervals: stratified bootstrap (per condition the runs, within each run"
        " the trials within each speed level; the normalisers fixed); where the interval of P includes"
        " 0.5 the difference is not significant. An IQM interval is of one agent alone; a single run's"
        " interval reflects its trials only, and with few seeds the bootstrap understates the spread"
        " between seeds.",
        "",
        f"| agent | runs x conditions | IQM normalised score [95% CI] | P({ref} > agent) [95% CI] |",
        "|---|---:|---:|---:|",
    ]
    for agent in result.scores:
        iqm, poi = result.iqm[agent], result.improvement[agent]
        lines.append(
            f"| {agent} | {result.runs[agent]} x {len(result.conditions)} |"
            f" {iqm.value:.1f} [{iqm.low:.1f}, {iqm.high:.1f}] |"
            f" {poi.value:.2f} [{poi.low:.2f}, {poi.high:.2f}] |"
        )
    return "\n".join(lines) + "\n"
