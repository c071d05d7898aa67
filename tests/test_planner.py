"""The planner: a true-state ceiling that grasps the tool by the right end and intercepts moving objects."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from baselines.planner import PlannerConfig, make_policy  # noqa: E402
from baselines.prediction import fold, predict_positions, tool_bounds  # noqa: E402
from toolreach_env.benchmark.agents import agent_options, check_option_names  # noqa: E402
from toolreach_env.benchmark.protocol import ProtocolConfig, make_trial, make_trials  # noqa: E402
from toolreach_env.benchmark.runner import RunConfig, run_trials  # noqa: E402
from toolreach_env.vector import ToolReachVectorEnv  # noqa: E402

PLANNER = "baselines.planner:make_policy"


def _run(agent, protocol, specs=None, **kwargs):
    config = RunConfig(protocol=protocol, agent=agent, progress=False, workers=1, **kwargs)
    return run_trials(config, specs if specs is not None else make_trials(protocol))


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("gain", 0.0),
        ("max_grip", 90.0),
        ("max_grip", -5.0),
        ("grip_step", float("nan")),
        ("grip_weight", -1.0),
        ("speed_margin", 1.5),
        ("replan_every", 0),
        ("reversed_penalty", -1),
        ("grip_weight_static_ball", float("inf")),
        ("third_samples", 2.5),
        ("horizon", True),
    ],
)
def test_a_bad_option_is_refused_in_one_line_naming_it(option, value):
    with pytest.raises(ValueError, match=f"^{option}=") as caught:
        make_policy(2, {"condition": "static"}, **{option: value})
    assert "\n" not in str(caught.value)


def test_the_options_are_the_config_fields_and_unknown_names_are_refused():
    names = {option.name for option in agent_options(PLANNER)}
    assert names == set(PlannerConfig.__dataclass_fields__)
    with pytest.raises(ValueError, match="patience"):
        check_option_names(PLANNER, {"patience": 3})


def test_joint_limits_are_refused_in_one_line():
    with pytest.raises(ValueError, match="^joint_limits=.*expected None"):
        make_policy(1, {"condition": "static", "joint_limits": [[-90, 90]] * 4})


def test_the_planned_grips_stay_below_a_reversal_unless_none_is_reachable():
    config = PlannerConfig()
    assert np.degrees(np.abs(config.grip_angles())).max() < 90.0
    assert config.grip_angles()[0] == 0.0  # the tool in line with the last link comes first
    assert np.degrees(np.abs(config.reversed_grip_angles())).min() > config.max_grip


def test_it_grasps_and_reaches_in_short_static_and_moving_trials():
    protocol = ProtocolConfig(conditions=("static", "moving_tool", "moving_ball"), n_trials=4, n_steps=500)
    records = _run(PLANNER, protocol)
    assert all(r["picked"] for r in records)
    assert all(r["success"] for r in records), [
        (r["condition"], r["trial"]) for r in records if not r["success"]
    ]


# Trials of tuning seed 100 in which the oracle grasps the tool reversed (|grip angle| > 90
# degrees, the tip pointing back past the hand) within the first 150 steps.
_ORACLE_REVERSED = (
    ("static", 12),
    ("static", 44),
    ("moving_tool", 13),
    ("moving_tool", 39),
    ("moving_ball", 11),
)


def test_its_grips_are_not_reversed_where_the_oracles_are():
    conditions = tuple(dict.fromkeys(c for c, _ in _ORACLE_REVERSED))
    protocol = ProtocolConfig(conditions=conditions, n_trials=150, n_steps=200, seed=100)
    specs = [make_trial(protocol, condition, index) for condition, index in _ORACLE_REVERSED]
    oracle = _run("oracle", protocol, specs)
    planner = _run(PLANNER, protocol, specs)
    assert all(abs(r["grip_angle"]) > 90.0 for r in oracle)
    assert all(r["picked"] and abs(r["grip_angle"]) < 90.0 for r in planner), [
        r["grip_angle"] for r in planner
    ]


def test_it_is_deterministic_and_a_trial_does_not_depend_on_its_batch():
    protocol = ProtocolConfig(conditions=("moving_both",), n_trials=3, n_steps=150, seed=101)
    batched = _run(PLANNER, protocol, batch_size=3)
    again = _run(PLANNER, protocol, batch_size=3)
    alone = _run(PLANNER, protocol, batch_size=1)
    assert batched == again
    key = lambda r: r["trial"]  # noqa: E731
    assert sorted(batched, key=key) == sorted(alone, key=key)


def test_the_prediction_follows_a_ball_bouncing_off_the_walls():
    env = ToolReachVectorEnv(1, "moving_ball", max_episode_steps=None)
    obs, _ = env.reset(
        seed=3, options={"ball_pos": np.array([560.0, 500.0]), "ball_speed": 8.0, "ball_direction": 0.7}
    )
    edge = env.config.arena_size / 2.0 - env.config.ball_radius
    start, velocity = obs["ball"].astype(np.float64), obs["ball_velocity"].astype(np.float64)
    predicted = predict_positions(
        start, velocity, np.array([60.0]), np.full((1, 2), -edge), np.full((1, 2), edge)
    )
    for _ in range(60):  # long enough for bounces off two walls
        obs, *_ = env.step(np.zeros((1, 4)))
    np.testing.assert_allclose(predicted[0, 0], obs["ball"][0], atol=2.0)
    assert obs["ball_velocity"][0, 0] < 0 and obs["ball_velocity"][0, 1] < 0  # it did bounce
    env.close()


def test_fold_reflects_into_the_interval_and_tool_bounds_keep_the_whole_segment_inside():
    np.testing.assert_allclose(fold(np.array([12.0, -13.0, 5.0]), -10.0, 10.0), [8.0, -7.0, 5.0])
    low, high = tool_bounds(np.array([[150.0, -30.0]]), 650.0)
    np.testing.assert_allclose(low, [[-648.0, -618.0]])
    np.testing.assert_allclose(high, [[498.0, 648.0]])
