"""ToolReachEnv's Gymnasium contract: registration, checkers, determinism, validation."""

from __future__ import annotations

import dataclasses
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import toolreach_env
from toolreach_env import ENV_IDS, EnvConfig, ToolReachEnv


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
@pytest.mark.parametrize("render_mode", [None, "rgb_array", "human"])
def test_every_id_passes_gymnasium_check_env(env_id: str, render_mode: str | None) -> None:
    env = gym.make(env_id, render_mode=render_mode)
    assert env.spec.max_episode_steps == toolreach_env.MAX_EPISODE_STEPS
    assert env.unwrapped.condition == ENV_IDS[env_id]
    check_env(env.unwrapped, skip_render_check=render_mode is None)
    env.close()
    env.close()  # closing twice is safe


@pytest.mark.parametrize("obs_mode", ["dict", "vector"])
def test_passes_stable_baselines3_check_env(obs_mode: str) -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SB3 only advises flattening the (4, 2) dict entries
        sb3_checker.check_env(ToolReachEnv(obs_mode=obs_mode), warn=True)


def _rollout(seed: int, actions: np.ndarray, **kwargs) -> tuple[list, list, list]:
    env = ToolReachEnv(**kwargs)
    obs, info = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], [info]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        assert terminated is False and truncated is False
        assert type(reward) is float
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
    return observations, rewards, infos


def test_same_seed_and_actions_replay_bit_exactly() -> None:
    actions = np.random.default_rng(7).uniform(-1, 1, size=(3000, 4)).astype(np.float32)
    kwargs = dict(condition="moving_both", vision_noise_std=2.0, proprio_noise_std=0.01)
    o1, r1, i1 = _rollout(123, actions, **kwargs)
    o2, r2, i2 = _rollout(123, actions, **kwargs)
    assert r1 == r2
    assert i1 == i2
    for a, b in zip(o1, o2, strict=True):
        for key in a:
            assert a[key].tobytes() == b[key].tobytes(), key


def test_different_seeds_give_different_starts() -> None:
    env = ToolReachEnv(condition="moving_both")
    starts = set()
    for seed in range(10):
        obs, info = env.reset(seed=seed)
        starts.add((obs["tool"].tobytes(), obs["ball"].tobytes(), info["tool_speed"], info["ball_speed"]))
    assert len(starts) == 10


def test_static_starts_are_reachable_and_away_from_the_hand() -> None:
    env = ToolReachEnv(condition="static")
    for seed in range(200):
        obs, info = env.reset(seed=seed)
        origin, ball, hand = obs["tool"][0], obs["ball"], obs["link_positions"][-1]
        assert 100.0 < np.hypot(*origin) <= 0.9 * 500.0 + 1e-3
        assert np.hypot(*ball) <= 0.9 * 650.0 + 1e-3
        assert np.hypot(*(origin - hand)) > 60.0 and np.hypot(*(ball - hand)) > 60.0
        assert np.all(np.abs(obs["tool"]) <= 650.0)
        assert np.all(obs["tool_velocity"] == 0) and np.all(obs["ball_velocity"] == 0)


def test_reset_options_fix_the_episode() -> None:
    env = ToolReachEnv(condition="moving_both")
    options = dict(
        tool_pos=[200.0, -100.0],
        tool_angle=math.pi / 2,
        tool_direction=0.0,
        tool_speed=3.0,
        ball_pos=[-300.0, 250.0],
        ball_direction=math.pi,
        ball_speed=5.0,
        start_angles=[10.0, 20.0, -30.0, 0.0],
    )
    obs, info = env.reset(seed=0, options=options)
    np.testing.assert_allclose(obs["tool"], [[200, -100], [200, 50]], atol=1e-3)
    np.testing.assert_allclose(obs["ball"], [-300, 250], atol=1e-4)
    np.testing.assert_allclose(obs["joint_angles"], np.deg2rad([10, 20, -30, 0]), atol=1e-6)
    assert info["tool_speed"] == 3.0 and info["ball_speed"] == 5.0
    obs, *_ = env.step(np.zeros(4))
    np.testing.assert_allclose(obs["tool_velocity"], [3.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(obs["ball_velocity"], [-5.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(obs["ball"], [-305, 250], atol=1e-3)


def test_speed_none_draws_benchmark_speeds_per_reset() -> None:
    env = ToolReachEnv(condition="moving_ball")
    speeds = {env.reset(seed=s)[1]["ball_speed"] for s in range(20)}
    assert len(speeds) == 20 and all(0.0 <= v <= 8.0 for v in speeds)
    assert {env.reset(seed=s)[1]["tool_speed"] for s in range(5)} == {0.0}


def test_dense_and_sparse_rewards_follow_the_distances() -> None:
    dense, sparse = ToolReachEnv(condition="static"), ToolReachEnv(condition="static", reward_mode="sparse")
    for env in (dense, sparse):
        env.reset(seed=3)
    _, r_dense, _, _, info = dense.step(np.zeros(4))
    _, r_sparse, *_ = sparse.step(np.zeros(4))
    assert r_dense == pytest.approx(-info["hand_to_origin"] / 650.0)
    assert r_sparse == 0.0


def test_vector_observation_is_normalised() -> None:
    env = ToolReachEnv(condition="moving_both", obs_mode="vector")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (35,) and obs.dtype == np.float32
    for _ in range(50):
        obs, *_ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
    wrapped = toolreach_env.VectorObservation(ToolReachEnv(condition="moving_both"))
    obs2, _ = wrapped.reset(seed=0)
    np.testing.assert_array_equal(obs2, env.reset(seed=0)[0])


@pytest.mark.parametrize(
    "action, message",
    [
        ([np.nan, 0, 0, 0], r"action=.*finite floats in \[-1, 1\]"),
        ([np.inf, 0, 0, 0], r"action=.*finite floats in \[-1, 1\]"),
        ([0.0, 0.0, 0.0], r"action has shape \(3,\): expected shape \(4,\)"),
        (np.zeros((2, 4)), r"action has shape \(2, 4\): expected shape \(4,\)"),
        ("fast", r"action"),
    ],
)
def test_bad_actions_raise_value_error(action, message: str) -> None:
    env = ToolReachEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_out_of_range_actions_are_clipped() -> None:
    a, b = ToolReachEnv(condition="static"), ToolReachEnv(condition="static")
    a.reset(seed=0)
    b.reset(seed=0)
    oa, *_ = a.step(np.full(4, 5.0))
    ob, *_ = b.step(np.ones(4))
    assert oa["joint_angles"].tobytes() == ob["joint_angles"].tobytes()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (
            dict(condition="flying"),
            r"condition='flying' is invalid: expected one of static, moving_tool, moving_ball, moving_both",
        ),
        (dict(ball_speed=-1.0), r"ball_speed=-1.0 is invalid: expected a float in \[0, 20\] px/step or None"),
        (dict(tool_speed=25.0), r"tool_speed=25.0 is invalid: expected a float in \[0, 20\]"),
        (dict(tool_speed=float("nan")), r"tool_speed=nan is invalid"),
        (
            dict(condition="static", ball_speed=2.0),
            r"ball_speed=2.0 is invalid: condition='static' keeps the ball static",
        ),
        (dict(reward_mode="shaped"), r"reward_mode='shaped' is invalid: expected one of dense, sparse"),
        (dict(obs_mode="pixels"), r"obs_mode='pixels' is invalid: expected one of dict, vector"),
        (dict(render_mode="ascii"), r"render_mode='ascii' is invalid"),
        (dict(frame_skip=0), r"frame_skip=0 is invalid: expected an int in \[1, 100\]"),
        (dict(link_lengths=(1, 2, 3)), r"link_lengths=.* is invalid: expected 4 finite floats > 0"),
        (dict(start_angles="up"), r"start_angles='up' is invalid: expected 4 floats \(degrees\) or 'random'"),
        (dict(grasp_radius=0), r"grasp_radius=0 is invalid: expected a finite float > 0"),
        (dict(vision_noise_std=-1), r"vision_noise_std=-1 is invalid: expected a finite float >= 0"),
        (dict(max_joint_speed=2.0), r"max_joint_speed=2.0 is invalid: expected a float in \(0, 0.5\]"),
    ],
)
def test_bad_constructor_arguments_raise_value_error(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ToolReachEnv(**kwargs)


@pytest.mark.parametrize(
    "options, message",
    [
        (
            dict(tool_position=[0, 0]),
            r"options has unknown keys \['tool_position'\]: accepted keys are tool_pos, tool_angle",
        ),
        (
            dict(ball_speed=-2),
            r"options\['ball_speed'\]=-2 is invalid: expected a float in \[0, 20\] px/step",
        ),
        (dict(ball_speed=21), r"options\['ball_speed'\]=21 is invalid"),
        (dict(tool_pos=[900, 0]), r"options\['tool_pos'\]=.* is invalid: expected a point inside the arena"),
        (dict(tool_pos=[640, 0], tool_angle=0.0), r"tool tip at .* outside the arena"),
        (
            dict(ball_pos=[0, np.nan]),
            r"options\['ball_pos'\]=.* is invalid: expected finite values of shape \(2,\)",
        ),
        (
            dict(start_angles=[0, 0]),
            r"options\['start_angles'\]=.* is invalid: expected finite values of shape \(4,\)",
        ),
    ],
)
def test_bad_reset_options_raise_value_error(options: dict, message: str) -> None:
    env = ToolReachEnv(condition="moving_both")
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0, options=options)


def test_speed_option_for_a_static_object_is_rejected() -> None:
    env = ToolReachEnv(condition="moving_ball")
    with pytest.raises(
        ValueError,
        match=r"options\['tool_speed'\]=3 is invalid: condition='moving_ball' keeps the tool static",
    ):
        env.reset(seed=0, options={"tool_speed": 3})


def test_config_is_the_validated_frozen_record_of_the_arguments() -> None:
    env = gym.make("toolreach/ToolReachMovingBall-v0", ball_speed=4, link_lengths=[100, 140, 180, 80])
    config = env.unwrapped.config
    assert isinstance(config, EnvConfig)
    assert (config.condition, config.ball_speed, config.link_lengths) == (
        "moving_ball",
        4.0,
        (100.0, 140.0, 180.0, 80.0),
    )
    assert (config.arena_size, config.half_width, config.max_joint_speed, config.obs_mode) == (
        1300.0,
        650.0,
        0.05,
        "dict",
    )
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.arena_size = 2000.0
    with pytest.raises(AttributeError):
        env.unwrapped.config = EnvConfig()
    assert EnvConfig(condition="moving_ball", ball_speed=4, link_lengths=[100, 140, 180, 80]) == config
    with pytest.raises(
        ValueError, match=r"arena_size=10 is invalid: expected a float in \[1300, 100000\] px"
    ):
        EnvConfig(arena_size=10)
    assert EnvConfig(start_angles=(90, 0, 0, 0)).start_radians == (math.pi / 2, 0.0, 0.0, 0.0)
    assert EnvConfig(start_angles="random").start_radians is None


def test_info_holds_the_reward_terms_and_the_reward_is_made_of_them() -> None:
    dense, sparse = ToolReachEnv(condition="static"), ToolReachEnv(condition="static", reward_mode="sparse")
    for env in (dense, sparse):
        _, info = env.reset(seed=3)
        assert {"reward_reach", "reward_track", "reward_success"} <= info.keys()
    rng = np.random.default_rng(0)
    for _ in range(50):
        action = rng.uniform(-1, 1, 4)
        _, r_dense, _, _, info = dense.step(action)
        _, r_sparse, _, _, sparse_info = sparse.step(action)
        assert info["reward_reach"] == -info["hand_to_origin"] / 650.0
        assert info["reward_track"] == 1.0 - info["tip_to_ball"] / 650.0
        assert r_dense == min(
            2.0, max(-2.0, info["reward_track"] if info["grasped"] else info["reward_reach"])
        )
        assert r_sparse == sparse_info["reward_success"] == float(sparse_info["success_now"])
