"""The env's options for the paper's claims: velocity noise, the arena layout, the speed unit.

Each option is off by default, and at its default an episode is the one the env played
before the option existed (the ids keep their version): checked against episodes played
without passing the option, and against digests of episodes recorded before the options
were added.
"""

from __future__ import annotations

import hashlib
import math
from typing import Any

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from toolreach_env import EnvConfig, ToolReachEnv, sample_start
from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials
from toolreach_env.vector import ToolReachVectorEnv

NOISE = {"vision_noise_std": 3.0, "proprio_noise_std": 0.01}
DEFAULTS = {"velocity_noise": "exact", "start_layout": "reachable", "speed_scale": 1.0}
ARM = 500.0  # px, the default arm's reach


def _actions(n: int) -> np.ndarray:
    return np.random.default_rng(42).uniform(-1.0, 1.0, size=(n, 4))


def _episode(seed: int, n_steps: int = 60, **kwargs: Any) -> tuple[list[dict[str, np.ndarray]], list[Any]]:
    """The observations and (reward, info) of an episode of ``n_steps`` fixed random actions."""
    env = ToolReachEnv(**kwargs)
    obs, info = env.reset(seed=seed)
    observations, outcomes = [obs], [info]
    for action in _actions(n_steps):
        obs, reward, _, _, info = env.step(action)
        observations.append(obs)
        outcomes.append((reward, info))
    return observations, outcomes


def _digest(seed: int, **kwargs: Any) -> str:
    """A digest of an episode's observation bits, rewards and infos."""
    observations, outcomes = _episode(seed, **kwargs)
    h = hashlib.sha256()
    for obs in observations:
        for key in sorted(obs):
            h.update(np.ascontiguousarray(obs[key]).tobytes())
    h.update(repr(outcomes).encode())
    return h.hexdigest()[:16]


# Recorded with the env as it was before these options existed (the same seeds and actions).
RECORDED = {
    ("static", False): "b68e1301fd7a3045",
    ("moving_both", False): "a0e034c7afd9e94a",
    ("moving_both", True): "4e99d69ccdb3d8b7",
    ("moving_tool", True): "0da64f5c67d1e12b",
}


@pytest.mark.parametrize(("condition", "noisy"), sorted(RECORDED))
def test_default_episodes_are_the_ones_recorded_before_the_options(condition: str, noisy: bool) -> None:
    kwargs = {"condition": condition, **(NOISE if noisy else {})}
    assert _digest(5, **kwargs) == RECORDED[condition, noisy]
    assert _digest(5, **kwargs, **DEFAULTS) == RECORDED[condition, noisy]


@pytest.mark.parametrize("option", sorted(DEFAULTS))
@pytest.mark.parametrize("condition", ["static", "moving_both"])
def test_an_option_at_its_default_plays_the_episode_played_without_it(option: str, condition: str) -> None:
    kwargs = {"condition": condition, **NOISE}
    assert _digest(3, **kwargs) == _digest(3, **kwargs, **{option: DEFAULTS[option]})
    vec_plain = _vector_observations(3, **kwargs)
    vec_default = _vector_observations(3, **kwargs, **{option: DEFAULTS[option]})
    for a, b in zip(vec_plain, vec_default, strict=True):
        assert all(np.array_equal(a[k], b[k]) for k in a)


def _vector_observations(seed: int, n_steps: int = 30, **kwargs: Any) -> list[dict[str, np.ndarray]]:
    envs = ToolReachVectorEnv(2, **kwargs)
    obs, _ = envs.reset(seed=seed)
    observations = [obs]
    for action in _actions(n_steps):
        obs, *_ = envs.step(np.stack([action, -action]))
        observations.append(obs)
    envs.close()
    return observations


# ---------------------------------------------------------------- velocity noise
VELOCITY_KEYS = ("joint_velocities", "tool_velocity", "ball_velocity")
POSITION_KEYS = ("joint_angles", "link_positions", "tool", "ball", "touch")


def test_finite_difference_noise_changes_the_observed_velocities_only() -> None:
    kwargs = {"condition": "moving_both", **NOISE}
    exact, outcomes = _episode(7, **kwargs)
    noised, noised_outcomes = _episode(7, velocity_noise="finite_difference", **kwargs)
    # the world is the same; the reset's position noise is drawn before any velocity noise
    assert repr(outcomes) == repr(noised_outcomes)
    assert all(np.array_equal(exact[0][k], noised[0][k]) for k in POSITION_KEYS)
    for a, b in zip(exact, noised, strict=True):
        assert not any(np.array_equal(a[k], b[k]) for k in VELOCITY_KEYS)


def test_velocity_noise_has_sqrt2_times_the_std_of_the_readings() -> None:
    n = 400
    kwargs = {"condition": "moving_both", "tool_speed": 3.0, "ball_speed": 5.0}
    truth, _ = _episode(11, n_steps=n, **kwargs)
    noised, _ = _episode(11, n_steps=n, velocity_noise="finite_difference", **kwargs, **NOISE)
    errors = {k: np.array([b[k] - a[k] for a, b in zip(truth, noised, strict=True)]) for k in VELOCITY_KEYS}
    stds = {
        "joint_velocities": NOISE["proprio_noise_std"],
        "tool_velocity": NOISE["vision_noise_std"],
        "ball_velocity": NOISE["vision_noise_std"],
    }
    for key, error in errors.items():
        # about 800-1600 draws per key: the sample std is within 10 % of sqrt(2) sigma
        assert np.std(error) == pytest.approx(math.sqrt(2.0) * stds[key], rel=0.1), key
        assert abs(np.mean(error)) < 0.2 * stds[key], key


def test_finite_difference_without_noise_stds_observes_exact_velocities() -> None:
    exact, outcomes = _episode(2, condition="moving_ball")
    same, same_outcomes = _episode(2, condition="moving_ball", velocity_noise="finite_difference")
    for a, b in zip(exact, same, strict=True):
        assert all(np.array_equal(a[k], b[k]) for k in a)
    assert repr(outcomes) == repr(same_outcomes)


def test_batched_env_noises_velocities_as_the_single_env() -> None:
    kwargs = {"condition": "moving_both", "velocity_noise": "finite_difference", **NOISE}
    envs = ToolReachVectorEnv(1, **kwargs)
    single = ToolReachEnv(**kwargs)
    vec_obs, _ = envs.reset(seed=9)
    obs, _ = single.reset(seed=9)
    for action in _actions(20):
        assert all(np.array_equal(vec_obs[k][0], obs[k]) for k in obs)
        vec_obs, *_ = envs.step(action[None])
        obs, *_ = single.step(action)
    envs.close()


def test_noised_velocities_stay_inside_the_observation_space() -> None:
    env = ToolReachEnv(velocity_noise="finite_difference", vision_noise_std=5.0, proprio_noise_std=0.05)
    check_env(env, skip_render_check=True)
    env.reset(seed=0)
    for action in _actions(100):
        obs, *_ = env.step(action)
        assert env.observation_space.contains(obs)


# ---------------------------------------------------------------- start layout
def _starts(condition: str, seeds: range, **kwargs: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """(tool origin, ball) at reset, px, of one episode per seed (noise-free observations)."""
    env = ToolReachEnv(condition=condition, **kwargs)
    starts = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        starts.append((obs["tool"][0].astype(float), obs["ball"].astype(float)))
    return starts


def test_arena_layout_starts_static_objects_out_of_reach_too() -> None:
    reachable = np.array(_starts("static", range(200)))  # (200, 2 objects, 2)
    arena = np.array(_starts("static", range(200), start_layout="arena"))
    radii = np.hypot(reachable[..., 0], reachable[..., 1])
    assert radii[:, 0].max() <= 0.9 * ARM and radii[:, 1].max() <= 0.9 * (ARM + 150.0)
    radii = np.hypot(arena[..., 0], arena[..., 1])
    # the arena's corners are 919 px from the base: many objects start beyond reach
    assert np.mean(radii[:, 0] > ARM) > 0.3 and np.mean(radii[:, 1] > ARM + 150.0) > 0.1
    assert np.all(np.abs(arena[:, 0]) <= 650.0) and np.all(np.abs(arena[:, 1]) <= 650.0 - 24.0)


def test_arena_layout_places_moving_objects_as_the_default() -> None:
    speeds = {"tool_speed": 4.0, "ball_speed": 2.0}
    default = _starts("moving_both", range(5), **speeds)
    arena = _starts("moving_both", range(5), start_layout="arena", **speeds)
    assert np.array_equal(np.array(default), np.array(arena))


def test_protocol_trials_follow_the_arena_layout_and_stay_the_same_without_it() -> None:
    plain = make_trials(ProtocolConfig(conditions=("static",), n_trials=60))
    default = make_trials(
        ProtocolConfig.create({"start_layout": "reachable"}, conditions=("static",), n_trials=60)
    )
    arena = make_trials(ProtocolConfig.create({"start_layout": "arena"}, conditions=("static",), n_trials=60))
    assert [t.to_dict() for t in plain] == [t.to_dict() for t in default]
    assert max(np.hypot(*t.tool_pos) for t in plain) <= 0.9 * ARM
    assert max(np.hypot(*t.tool_pos) for t in arena) > ARM


# ---------------------------------------------------------------- speed unit
def test_speed_scale_multiplies_every_speed_and_leaves_the_layout() -> None:
    scale = 1.0 / 6.0
    env = ToolReachEnv(condition="moving_ball", ball_speed=6.0, speed_scale=scale)
    _, info = env.reset(seed=4)
    assert info["ball_speed"] == 6.0 * scale
    _, info = env.reset(seed=4, options={"ball_speed": 3.0})
    assert info["ball_speed"] == 3.0 * scale
    scaled = _starts("moving_both", range(5), speed_scale=scale)
    assert np.array_equal(np.array(scaled), np.array(_starts("moving_both", range(5))))
    drawn = ToolReachEnv(condition="moving_both", speed_scale=0.5)
    speeds = [drawn.reset(seed=s)[1]["tool_speed"] for s in range(100)]
    assert 0.0 <= min(speeds) and max(speeds) <= 4.0 and max(speeds) > 3.5


def test_speed_scale_moves_the_ball_that_many_px_per_step() -> None:
    env = ToolReachEnv(condition="moving_ball", ball_speed=6.0, speed_scale=1.0 / 6.0)
    obs, _ = env.reset(seed=0, options={"ball_pos": [0.0, 300.0], "ball_direction": 0.0})
    start = obs["ball"].copy()
    for _ in range(60):
        obs, *_ = env.step(np.zeros(4))
    assert obs["ball"][0] - start[0] == pytest.approx(60.0, abs=1e-3)
    assert np.linalg.norm(obs["ball_velocity"]) == pytest.approx(1.0, rel=1e-6)


SCENE = {
    "start_angles": np.zeros(4),
    "link_lengths": np.array([100.0, 140.0, 180.0, 80.0]),
    "tool_length": 150.0,
    "ball_radius": 24.0,
    "arena_size": 1300.0,
}
"""sample_start's geometry arguments: the default scene."""


def test_sample_start_with_scale_one_is_the_unscaled_draw() -> None:
    a = sample_start(np.random.default_rng(1), condition="moving_both", **SCENE)
    b = sample_start(
        np.random.default_rng(1), condition="moving_both", speed_scale=1.0, layout="reachable", **SCENE
    )
    assert repr(a) == repr(b)


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"velocity_noise": "gaussian"},
            r"velocity_noise='gaussian' is invalid: expected one of exact, finite_difference",
        ),
        ({"start_layout": "paper"}, r"start_layout='paper' is invalid: expected one of reachable, arena"),
        ({"speed_scale": 0.0}, r"speed_scale=0.0 is invalid: expected a float in \(0, 1\]"),
        ({"speed_scale": 6.0}, r"speed_scale=6.0 is invalid: expected a float in \(0, 1\]"),
        ({"speed_scale": "1/6"}, r"speed_scale='1/6' is invalid: expected a float in \(0, 1\]"),
    ],
)
def test_bad_option_values_name_the_argument_and_the_accepted_values(
    kwargs: dict[str, Any], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        ToolReachEnv(**kwargs)
    with pytest.raises(ValueError, match=message):
        EnvConfig(**kwargs)


def test_sample_start_refuses_an_unknown_layout() -> None:
    with pytest.raises(ValueError, match=r"layout='paper' is invalid: expected one of reachable, arena"):
        sample_start(np.random.default_rng(0), condition="static", layout="paper", **SCENE)
