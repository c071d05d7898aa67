"""Paired statistics of `toolreach compare`, checked against scipy on constructed cases."""

from __future__ import annotations

import json

import numpy as np
import pytest

from toolreach_env.benchmark.cli import main
from toolreach_env.benchmark.paired import compare_runs, mcnemar_exact, paired_bootstrap

scipy_stats = pytest.importorskip("scipy.stats")


@pytest.mark.parametrize(
    "first_only, second_only", [(0, 0), (1, 6), (6, 1), (3, 3), (0, 9), (12, 30), (64, 0)]
)
def test_mcnemar_exact_equals_scipys_two_sided_binomial_test(first_only, second_only):
    n = first_only + second_only
    expected = 1.0 if n == 0 else scipy_stats.binomtest(first_only, n, 0.5).pvalue
    assert mcnemar_exact(first_only, second_only) == pytest.approx(expected, rel=1e-12)


def test_mcnemar_exact_by_hand():
    # 1 vs 6 discordant pairs: 2 * P(X <= 1), X ~ Binomial(7, 1/2) = 2 * 8 / 128
    assert mcnemar_exact(1, 6) == pytest.approx(0.125)


def test_paired_bootstrap_agrees_with_scipys():
    rng = np.random.default_rng(123)
    first = rng.gamma(4.0, 50.0, size=60)
    second = first - 20.0 + rng.normal(0.0, 30.0, size=60)  # the first is slower by ~20
    ours = paired_bootstrap(first, second, seed=1)
    theirs = scipy_stats.bootstrap(
        (first, second),
        lambda x, y, axis: np.mean(x - y, axis=axis),
        paired=True,
        vectorized=True,
        method="percentile",
        n_resamples=10_000,
        random_state=np.random.default_rng(2),
    ).confidence_interval
    assert ours.mean == pytest.approx(np.mean(first - second))
    width = theirs.high - theirs.low
    assert ours.low == pytest.approx(theirs.low, abs=0.05 * width)  # Monte Carlo error only
    assert ours.high == pytest.approx(theirs.high, abs=0.05 * width)
    assert ours.low < 20.0 < ours.high or abs(ours.mean - 20.0) < width


def test_paired_bootstrap_of_a_constant_difference_is_that_constant():
    d = paired_bootstrap([5.0, 7.0, 9.0], [2.0, 4.0, 6.0])
    assert (d.n, d.mean, d.low, d.high) == (3, 3.0, 3.0, 3.0)
    assert paired_bootstrap([], []).mean is None


def _record(condition, trial, success, time, error, seed=None):
    return {
        "condition": condition, "trial": trial, "speed": trial % 9, "picked": True, "success": success,
        "time": time if success else None, "error": error, "spec": {"seed": trial if seed is None else seed},
    }  # fmt: skip


def _constructed_runs():
    first, second = [], []
    outcomes = [(1, 1)] * 5 + [(1, 0)] * 7 + [(0, 1)] * 1 + [(0, 0)] * 2
    for trial, (s1, s2) in enumerate(outcomes):
        first.append(_record("moving_ball", trial, bool(s1), 100 + trial, 10.0 + trial))
        second.append(_record("moving_ball", trial, bool(s2), 150 + trial, 30.0 + trial))
    second.append(_record("moving_ball", 99, True, 1, 1.0))  # in one run only: not paired
    first.append(_record("moving_both", 0, True, 10, 1.0, seed=0))
    second.append(_record("moving_both", 0, True, 20, 2.0, seed=7))  # another layout: not paired
    return first, second


def test_compare_runs_pairs_trials_and_counts_outcomes():
    first, second = _constructed_runs()
    (c,) = compare_runs(first, second)
    assert (c.condition, c.n, c.both, c.first_only, c.second_only, c.neither) == (
        "moving_ball",
        15,
        5,
        7,
        1,
        2,
    )
    assert c.mcnemar_p == pytest.approx(scipy_stats.binomtest(1, 8, 0.5).pvalue)
    assert (c.time.n, c.time.mean) == (5, -50.0)  # time only where both succeed
    assert (c.error.n, c.error.mean) == (15, -20.0)


def test_compare_prints_and_writes_the_paired_table(tmp_path, capsys):
    first, second = _constructed_runs()
    dirs = []
    for name, records in (("alpha", first), ("beta", second)):
        run = tmp_path / name
        run.mkdir()
        config = {
            "agent": name, "agent_options": {}, "env": {}, "code": {},
            "protocol": {"conditions": ["moving_ball", "moving_both"], "n_trials": 100},
        }  # fmt: skip
        (run / "config.json").write_text(json.dumps(config))
        (run / "trials.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
        dirs.append(str(run))
    assert main(["compare", *dirs, "--out", str(tmp_path / "cmp")]) == 0
    printed = capsys.readouterr().out
    # both runs are incomplete (their protocol has 100 trials per condition): compare says so in the labels
    row = " | moving_ball | 15 | 5 / 7 / 1 / 2 | 0.070 | -50 [-50, -50] (5) | -20.0 [-20.0, -20.0] (15) |"
    for text in (printed, (tmp_path / "cmp.md").read_text()):
        (line,) = [line for line in text.splitlines() if line.endswith(row)]
        assert line.startswith("| alpha") and " vs beta" in line
