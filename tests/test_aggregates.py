"""Aggregates over runs x conditions: IQM, probability of improvement, performance profiles and
their stratified-bootstrap intervals, checked against hand-computed values."""

from __future__ import annotations

import json

import numpy as np
import pytest

from toolreach_env.benchmark.aggregates import (
    aggregate,
    aggregates_markdown,
    interquartile_mean,
    normalised_scores,
    outcomes,
    performance_profile,
    probability_of_improvement,
    resample_accuracies,
)
from toolreach_env.benchmark.report import plot_performance_profiles


def test_iqm_is_the_mean_of_the_middle_half():
    assert interquartile_mean(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert interquartile_mean([100.0, 0.0, 2.0, 1.0, 3.0]) == pytest.approx(2.0)  # one dropped each side
    assert interquartile_mean([7.0, 1.0, 4.0]) == pytest.approx(4.0)  # fewer than 4: nothing dropped
    batch = interquartile_mean(np.array([np.arange(1.0, 9.0), np.zeros(8)]))
    assert batch.tolist() == [4.5, 0.0]  # along the last axis, one value per resample


def test_iqm_equals_scipys_trimmed_mean():
    scipy_stats = pytest.importorskip("scipy.stats")
    scores = np.random.default_rng(3).normal(50.0, 20.0, size=37)
    assert interquartile_mean(scores) == pytest.approx(scipy_stats.trim_mean(scores, 0.25))


def test_probability_of_improvement_of_identical_and_disjoint_samples():
    x = np.array([[10.0, 40.0], [20.0, 50.0], [30.0, 60.0]])
    assert probability_of_improvement(x, x) == pytest.approx(0.5)  # ties count half
    assert probability_of_improvement(x + 100.0, x) == 1.0
    assert probability_of_improvement(x, x + 100.0) == 0.0


def test_probability_of_improvement_counts_pairs_per_condition_then_averages():
    x = np.array([[1.0, 5.0], [3.0, 5.0]])
    y = np.array([[2.0, 4.0]])
    # condition 0: 1 < 2, 3 > 2 -> 1/2; condition 1: both above -> 1; mean 0.75
    assert probability_of_improvement(x, y) == pytest.approx(0.75)
    with pytest.raises(ValueError, match="the same conditions"):
        probability_of_improvement(x, np.zeros((1, 3)))


def test_performance_profile_is_the_fraction_of_scores_above_each_threshold():
    scores = np.array([[10.0, 50.0], [90.0, 100.0]])
    assert performance_profile(scores, [0.0, 50.0, 95.0, 100.0]).tolist() == [1.0, 0.5, 0.25, 0.0]


def test_normalised_scores_put_random_at_0_and_the_oracle_at_100():
    scores = normalised_scores(np.array([[0.2, 0.5, 0.8]]), [0.2, 0.0, 0.2], [0.8, 1.0, 0.6])
    assert scores[0].tolist() == pytest.approx([0.0, 50.0, 150.0])
    with pytest.raises(ValueError, match="the oracle must score above random"):
        normalised_scores(np.array([0.5]), [0.5], [0.5])


def _records(condition_success: dict[str, list[bool]], seed: int = 0) -> list[dict]:
    return [
        {"condition": c, "trial": t, "speed": float(t % 3), "success": s, "spec": {"seed": t + 1000 * seed}}
        for c, outcomes_ in condition_success.items()
        for t, s in enumerate(outcomes_)
    ]


def _agents() -> dict[str, list[list[dict]]]:
    good = {"moving_ball": [True] * 9, "moving_both": [True] * 8 + [False]}
    half = {"moving_ball": [True, False] * 4 + [True], "moving_both": [False, True] * 4 + [False]}
    none = {"moving_ball": [False] * 9, "moving_both": [False] * 9}
    return {
        "ref": [_records(good)],
        "rl": [_records(half), _records(half)],
        "oracle": [_records(good)],
        "random": [_records(none)],
    }


def test_outcomes_align_the_runs_on_their_shared_trials():
    agents = _agents()
    agents["rl"][1] = agents["rl"][1][:-1]  # a seed without the last moving_both trial
    with pytest.raises(ValueError, match="unequal numbers of trials"):
        outcomes(agents)
    agents = _agents()
    agents["random"][0][0]["spec"] = {"seed": -1}  # another start layout: that trial is not shared
    agents["random"][0][9]["spec"] = {"seed": -1}
    data = outcomes(agents)
    assert data.conditions == ("moving_ball", "moving_both")
    assert data.success["rl"].shape == (2, 2, 8) and data.speeds.shape == (2, 8)


def test_resampled_accuracies_of_runs_alike_within_speed_levels_do_not_move():
    # each speed level either always or never succeeds: the stratified bootstrap keeps the accuracy
    success = np.array([[[True, False, True, False]]])
    speeds = np.array([[0.0, 1.0, 0.0, 1.0]])
    accuracies = resample_accuracies(success, speeds, 200, np.random.default_rng(0))
    assert accuracies.shape == (200, 1, 1) and np.all(accuracies == 0.5)


def test_aggregate_scores_iqm_and_improvement_with_intervals():
    result = aggregate(outcomes(_agents()), reference="ref", random="random", oracle="oracle", resamples=2000)
    assert result.runs == {"ref": 1, "rl": 2, "oracle": 1, "random": 1}
    assert result.scores["oracle"].tolist() == [[100.0, 100.0]]
    assert result.scores["random"].tolist() == [[0.0, 0.0]]
    assert result.scores["rl"][0].tolist() == pytest.approx([100 * (5 / 9), 100 * (4 / 9) / (8 / 9)])
    assert result.improvement["ref"].value == 0.5 and (
        result.improvement["ref"].low,
        result.improvement["ref"].high,
    ) == (0.5, 0.5)
    assert result.improvement["rl"].value == 1.0
    for agent, estimate in result.iqm.items():
        assert estimate.low <= estimate.value <= estimate.high, agent
    assert result.iqm["random"] == type(result.iqm["random"])(0.0, 0.0, 0.0)
    fraction, low, high = result.profiles["rl"]
    assert fraction.shape == result.thresholds.shape and np.all(low <= high)
    again = aggregate(outcomes(_agents()), reference="ref", random="random", oracle="oracle", resamples=2000)
    assert again.iqm == result.iqm  # seeded: the same numbers every time


def test_aggregate_names_the_missing_agent():
    with pytest.raises(ValueError, match="oracle must be one of the agents"):
        aggregate(outcomes(_agents()), reference="ref", random="random", oracle="best")


def test_aggregates_table_and_profile_figure(tmp_path):
    result = aggregate(outcomes(_agents()), reference="ref", random="random", oracle="oracle", resamples=500)
    text = aggregates_markdown(result, random="random", oracle="oracle")
    (line,) = [line for line in text.splitlines() if line.startswith("| rl |")]
    assert line.startswith("| rl | 2 x 2 |") and "| 1.00 [" in line
    path = tmp_path / "profile.png"
    plot_performance_profiles(result.thresholds, result.profiles, path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _compare_agents():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "compare_agents.py"
    spec = importlib.util.spec_from_file_location("compare_agents", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_compare_agents_table_carries_the_paired_tests_and_the_aggregates(tmp_path):
    script = _compare_agents()
    common = [
        "--agents",
        "aif",
        "oracle",
        "random",
        "--trials",
        "3",
        "--steps",
        "600",
        "--out",
        str(tmp_path),
    ]
    assert script.main([*common, "--workers", "1", "--no-progress"]) == 0  # runs the three agents
    made = (tmp_path / "table.md").read_text()
    assert script.main([*common, "--no-run"]) == 0  # rebuilt from the checked run directories
    table = (tmp_path / "table.md").read_text()
    assert table == made
    assert "## Paired tests against aif" in table and "| oracle | 1 | 3 |" in table
    assert "Holm: that p adjusted over all 6 tests" in table  # oracle and random, 3 conditions each
    numbers = json.loads((tmp_path / "comparison.json").read_text())
    # on these 3 trials the oracle beats random in every condition, so the score is defined
    assert "## Aggregates over runs x conditions (normalised scores, 3 shared trials per condition)" in table
    assert numbers["aggregates"]["probability_aif_better"]["aif"]["value"] == 0.5
    assert numbers["aggregates"]["iqm"]["oracle"]["value"] == 100.0
    assert (tmp_path / "performance_profile.png").read_bytes()[:4] == b"\x89PNG"
