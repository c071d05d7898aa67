"""The benchmark protocol: trial layout, per-trial metrics and summaries."""

from __future__ import annotations

import math
import os
import random

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from toolreach_env.benchmark.protocol import ProtocolConfig, make_trial, make_trials, trial_metrics  # noqa: E402
from toolreach_env.benchmark.report import summary_markdown  # noqa: E402
from toolreach_env.benchmark.stats import mean_interval, summarize, t_quantile, wilson_interval  # noqa: E402
from toolreach_env.conditions import CONDITIONS  # noqa: E402

ARM, TOOL, HALF = 500.0, 150.0, 650.0
HAND = 500.0 * np.array([math.cos(math.radians(-40)), math.sin(math.radians(-40))])


def test_same_seed_gives_identical_trials_and_another_seed_does_not():
    config = ProtocolConfig(conditions=CONDITIONS, n_trials=20)
    assert make_trials(config) == make_trials(ProtocolConfig(conditions=CONDITIONS, n_trials=20))
    other = make_trials(ProtocolConfig(conditions=CONDITIONS, n_trials=20, seed=1))
    assert all(a.tool_pos != b.tool_pos for a, b in zip(make_trials(config), other, strict=True))


def test_trial_depends_only_on_condition_index_and_seed():
    few = make_trials(ProtocolConfig(conditions=("moving_ball",), n_trials=5))
    many = make_trials(ProtocolConfig(conditions=("moving_tool", "moving_ball"), n_trials=50))
    assert few == [t for t in many if t.condition == "moving_ball"][:5]
    assert make_trial(ProtocolConfig(), "moving_both", 7) == make_trials(ProtocolConfig())[2 * 150 + 7]


def test_speed_level_is_trial_index_mod_9_and_only_moving_objects_get_speeds():
    for spec in make_trials(ProtocolConfig(conditions=CONDITIONS, n_trials=27)):
        if spec.condition == "static":
            assert spec.speed == 0.0
        else:
            assert spec.speed == spec.index % 9
        options = spec.reset_options()
        tool_moves = spec.condition in ("moving_tool", "moving_both")
        ball_moves = spec.condition in ("moving_ball", "moving_both")
        assert ("tool_speed" in options) == tool_moves
        assert ("ball_speed" in options) == ball_moves
        if tool_moves:
            assert options["tool_speed"] == spec.speed
        if ball_moves:
            assert options["ball_speed"] == spec.speed


def test_start_positions_follow_spec_1_1():
    for spec in make_trials(ProtocolConfig(conditions=CONDITIONS, n_trials=90, seed=3)):
        origin, ball = np.array(spec.tool_pos), np.array(spec.ball_pos)
        tip = origin + TOOL * np.array([math.cos(spec.tool_angle), math.sin(spec.tool_angle)])
        tool_static = spec.tool_speed in (None, 0.0)
        ball_static = spec.ball_speed in (None, 0.0)
        if tool_static:
            assert 100.0 < np.linalg.norm(origin) <= 0.9 * ARM
        if ball_static:
            assert np.linalg.norm(ball) <= 0.9 * (ARM + TOOL)
        assert np.all(np.abs(origin) <= HALF) and np.all(np.abs(tip) <= HALF)
        assert np.all(np.abs(ball) <= HALF - 24.0)
        assert np.linalg.norm(origin - HAND) > 60.0 and np.linalg.norm(ball - HAND) > 60.0


def test_moving_objects_cover_the_arena_beyond_reach():
    specs = make_trials(ProtocolConfig(conditions=("moving_both",), n_trials=180))
    moving = [s for s in specs if s.speed > 0]
    far = [s for s in moving if np.linalg.norm(s.ball_pos) > ARM + TOOL]
    assert len(far) > 0.1 * len(moving)


def test_env_starts_each_trial_where_its_spec_says():
    from toolreach_env import ToolReachEnv

    for spec in make_trials(ProtocolConfig(conditions=("moving_both", "static"), n_trials=3)):
        env = ToolReachEnv(condition=spec.condition)
        obs, info = env.reset(seed=spec.seed, options=spec.reset_options())
        np.testing.assert_allclose(obs["tool"][0], spec.tool_pos, atol=1e-3)
        np.testing.assert_allclose(obs["ball"], spec.ball_pos, atol=1e-3)
        axis = obs["tool"][1] - obs["tool"][0]
        assert math.isclose(math.atan2(axis[1], axis[0]), spec.tool_angle, abs_tol=1e-4)
        assert math.isclose(info["ball_speed"], spec.ball_speed or 0.0)
        env.close()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"conditions": ("flying",)},
        {"n_trials": 0},
        {"n_steps": -1},
        {"seed": -2},
        {"conditions": ()},
        {"env_kwargs": (("condition", "static"),)},
    ],
)
def test_bad_protocol_configs_raise_value_error(kwargs):
    with pytest.raises(ValueError):
        ProtocolConfig(**kwargs)


def test_config_round_trips_through_json_dict():
    config = ProtocolConfig.create(env_kwargs={"vision_noise_std": 2.0, "link_lengths": [100, 140, 180, 80]})
    assert ProtocolConfig.from_dict(config.to_dict()) == config


# ---------------------------------------------------------------------------- metrics


def _curve(n=1000, before=400.0, after=50.0, grasp_at=200, reach_at=500):
    distance = np.full(n, before)
    distance[reach_at:] = after
    grasped = np.zeros(n, dtype=bool)
    grasped[grasp_at:] = True
    return distance, grasped


def test_success_needs_grasp_and_final_300_step_mean_under_100():
    distance, grasped = _curve()
    m = trial_metrics(distance, grasped)
    assert m.picked and m.success
    assert m.pick_step == 201 and m.time == 501 and m.error == 50.0
    m = trial_metrics(distance, np.zeros_like(grasped))
    assert not m.picked and not m.success and m.pick_step is None and m.time is None


def test_success_uses_the_mean_not_the_minimum_of_the_final_window():
    distance, grasped = _curve()
    distance[-300:] = np.where(np.arange(300) % 2 == 0, 0.0, 201.5)  # mean 100.75
    m = trial_metrics(distance, grasped)
    assert m.min_tip_ball == 0.0 and not m.success and m.error == pytest.approx(100.75)
    distance[-300:] = np.where(np.arange(300) % 2 == 0, 0.0, 199.0)  # mean 99.5
    assert trial_metrics(distance, grasped).success


def test_only_the_last_300_steps_count_for_error():
    distance, grasped = _curve(n=1000, after=10.0, reach_at=690)
    assert trial_metrics(distance, grasped).error == pytest.approx((10 * 300 + 0) / 300)
    distance[699] = 1e6  # step 700 is outside the final window
    assert trial_metrics(distance, grasped).error == pytest.approx(10.0)


def test_time_counts_only_steps_after_the_grasp():
    distance, grasped = _curve(before=50.0, after=50.0, grasp_at=300)
    assert trial_metrics(distance, grasped).time == 301


def test_short_trials_average_over_all_steps_and_curve_bins_the_distance():
    m = trial_metrics(np.arange(100.0), np.ones(100, dtype=bool), curve_bins=4)
    assert m.error == pytest.approx(49.5)
    assert m.curve == (12.0, 37.0, 62.0, 87.0)
    assert m.final_tip_ball == 99.0


def test_bad_curves_raise_value_error():
    with pytest.raises(ValueError):
        trial_metrics([1.0, 2.0], [True])
    with pytest.raises(ValueError):
        trial_metrics([1.0, float("nan")], [True, True])


# ---------------------------------------------------------------------------- intervals


def test_wilson_interval_matches_published_values():
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(150, 150) == pytest.approx((0.9750, 1.0), abs=1e-4)


@pytest.mark.parametrize(
    ("df", "value"), [(1, 12.706), (2, 4.303), (5, 2.571), (16, 2.120), (30, 2.042), (120, 1.980)]
)
def test_t_quantile_matches_the_t_table(df, value):
    assert t_quantile(0.975, df) == pytest.approx(value, abs=1e-3)


def test_mean_interval_is_the_t_interval_and_clips_at_the_bound():
    data = np.array([1.0, 2.0, 3.0, 4.0])
    mean, low, high = mean_interval(data)
    half = 3.182446 * np.std(data, ddof=1) / 2
    assert (mean, low, high) == pytest.approx((2.5, 2.5 - half, 2.5 + half), abs=1e-4)
    assert mean_interval([0.0, 0.0, 30.0], lower_bound=0.0)[1] == 0.0
    assert mean_interval([]) == (None, None, None)


def _record(condition, trial, success, time=None, error=10.0, picked=True):
    return {
        "condition": condition,
        "trial": trial,
        "speed": 0.0 if condition == "static" else float(trial % 9),
        "success": success,
        "time": time,
        "error": error,
        "picked": picked,
    }


def test_summary_groups_by_condition_and_speed_and_ignores_record_order():
    records = [_record("moving_ball", k, k % 2 == 0, time=100 + k, error=float(k)) for k in range(18)]
    records += [_record("static", k, True, time=50, error=1.0) for k in range(4)]
    summary = summarize(records)
    shuffled = records[:]
    random.Random(0).shuffle(shuffled)
    assert summarize(shuffled) == summary
    overall = summary["moving_ball"]["overall"]
    assert overall["n"] == 18 and overall["accuracy"] == 0.5 and overall["time_n"] == 9
    assert overall["time_mean"] == pytest.approx(np.mean([100 + k for k in range(0, 18, 2)]))
    assert overall["error_mean"] == pytest.approx(8.5)
    assert list(summary["moving_ball"]["by_speed"]) == [str(s) for s in range(9)]
    assert summary["moving_ball"]["by_speed"]["0"]["accuracy"] == 0.5  # trials 0 (success) and 9
    assert summary["moving_ball"]["by_speed"]["2"]["n"] == 2
    table = summary_markdown(summary)
    assert "| moving_ball | 18 | 50.0 [" in table and "| static | 0 | 4 | 100.0 [" in table
