"""Paired statistics: `toolreach compare`, Holm, the seed-level bootstrap and the comparison
against a reference run, checked against scipy and hand-computed values on constructed cases."""

from __future__ import annotations

import json

import numpy as np
import pytest

from toolreach_env.benchmark.cli import main
from toolreach_env.benchmark.paired import (
    compare_runs,
    holm,
    mcnemar_exact,
    paired_bootstrap,
    seed_bootstrap,
    seed_comparison_markdown,
    seed_comparisons,
    stratified_indices,
)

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


# --- Holm, stratified and seed-level bootstraps, the comparison against a reference run ---


def test_holm_adjusts_the_textbook_example():
    # Holm (1979) step-down at alpha 0.05: 0.005 < 0.05/4, 0.01 < 0.05/3, then 0.03 > 0.05/2 stops
    adjusted = holm([0.01, 0.04, 0.03, 0.005])
    assert adjusted == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert [p < 0.05 for p in adjusted] == [True, False, False, True]


def test_holm_keeps_one_p_caps_at_one_and_refuses_non_p_values():
    assert holm([0.2]) == [0.2]
    assert holm([0.5, 0.6]) == [1.0, 1.0]
    assert holm([]) == []
    with pytest.raises(ValueError, match="p_values must lie in"):
        holm([0.1, 1.5])


@pytest.mark.parametrize(
    "first_only, second_only, expected",
    [(0, 5, 2 / 32), (2, 8, 2 * (1 + 10 + 45) / 1024), (5, 5, 1.0), (0, 1, 1.0)],
)
def test_mcnemar_exact_is_twice_the_smaller_binomial_tail(first_only, second_only, expected):
    assert mcnemar_exact(first_only, second_only) == pytest.approx(expected)


def test_stratified_indices_draw_each_position_from_its_own_stratum():
    strata = np.array([0, 0, 1, 1, 1, 2])
    indices = stratified_indices(strata, (500,), np.random.default_rng(0))
    assert indices.shape == (500, 6)
    assert (strata[indices] == strata).all()  # a resample holds as many trials of each speed as the data
    assert set(np.unique(indices[:, 2])) == {2, 3, 4}  # with replacement, over the whole stratum


def test_seed_bootstrap_of_values_alike_within_strata_is_a_point():
    # stratum 0 always succeeds, stratum 1 never: resampling within strata cannot move the mean
    values = np.array([[1.0, 1.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]])
    d = seed_bootstrap(values, [0, 0, 1, 1])
    assert (d.n, d.mean, d.low, d.high) == (4, 0.5, 0.5, 0.5)


def test_seed_bootstrap_resamples_the_seeds():
    # two seeds, constant 0 and constant 1: resampled means 0, 0.5, 1 with chances 1/4, 1/2, 1/4
    d = seed_bootstrap(np.array([[0.0] * 6, [1.0] * 6]), [0, 1, 2, 0, 1, 2])
    assert (d.mean, d.low, d.high) == (0.5, 0.0, 1.0)
    with pytest.raises(ValueError, match="strata must hold one label per trial"):
        seed_bootstrap(np.zeros((2, 3)), [0, 1])


def _seed_runs():
    """A reference that succeeds everywhere and two seeds of an agent that fail trials 0-2 / 0."""
    reference = [_record("moving_ball", t, True, 100, 1.0) for t in range(18)]
    seed0 = [_record("moving_ball", t, t >= 3, 200, 2.0) for t in range(18)]
    seed1 = [_record("moving_ball", t, t >= 1, 200, 2.0) for t in range(18)]
    single = [_record("moving_ball", t, t != 5, 200, 2.0) for t in range(18)]
    return reference, {"rl (2 seeds)": {"rl-seed0": seed0, "rl-seed1": seed1}, "other": {"other": single}}


def test_seed_comparisons_test_every_seed_and_holm_correct_over_the_table():
    reference, agents = _seed_runs()
    group, other = seed_comparisons(reference, agents)
    assert (group.agent, group.condition, group.n) == ("rl (2 seeds)", "moving_ball", 18)
    assert [(t.run, t.reference_only, t.agent_only) for t in group.tests] == [
        ("rl-seed0", 3, 0),
        ("rl-seed1", 1, 0),
    ]
    raw = [mcnemar_exact(3, 0), mcnemar_exact(1, 0), mcnemar_exact(1, 0)]
    assert [t.p for t in (*group.tests, *other.tests)] == pytest.approx(raw)
    assert [t.holm_p for t in (*group.tests, *other.tests)] == pytest.approx(holm(raw))
    assert group.difference.mean == pytest.approx(4 / 36)  # reference minus the mean of the seeds
    assert (
        group.accuracy[0] == pytest.approx(32 / 36)
        and group.accuracy[1] <= group.accuracy[0] <= group.accuracy[2]
    )
    assert group.seed_t is not None and group.seed_t.n == 2  # t interval of the seeds' differences 3/18, 1/18
    assert group.seed_t.low < 2 / 18 < group.seed_t.high
    assert other.seed_t is None and other.accuracy[0] == pytest.approx(17 / 18)


def test_seed_comparison_table_says_not_significant_where_an_interval_includes_zero():
    reference, agents = _seed_runs()
    text = seed_comparison_markdown(seed_comparisons(reference, agents), "ref")
    (line,) = [line for line in text.splitlines() if line.startswith("| other |")]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[6] == "no" and cells[7] == "1 / 0" and cells[8] == "1.000"  # one discordant trial
    assert "### moving_ball" in text and "3 tests" in text
