"""The batched vector env: each sub-env plays a single ToolReachEnv's episode; Gymnasium and SB3 accept it."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.vector import AutoresetMode

import toolreach_env.vector as vector_module
from toolreach_env import ENV_IDS, GOAL_ENV_IDS, MAX_EPISODE_STEPS, ToolReachEnv
from toolreach_env.conditions import CONDITIONS
from toolreach_env.goal import ToolReachGoalVectorEnv
from toolreach_env.vector import SingleView, ToolReachVectorEnv
from toolreach_env.wrappers import vector_observation


def _towards_tool(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Noisy Jacobian-transpose steering of the hand to the tool origin (vector obs), so that episodes grasp."""
    links = obs[:, 12:20].reshape(-1, 4, 2)
    hand, origin = links[:, 3], obs[:, 20:22]
    joints = np.concatenate([np.zeros_like(links[:, :1]), links[:, :3]], axis=1)
    lever = hand[:, None] - joints
    perp = np.stack([-lever[..., 1], lever[..., 0]], axis=-1)
    a = 20.0 * np.einsum("nk,njk->nj", origin - hand, perp) + rng.normal(0.0, 0.3, size=(len(obs), 4))
    return np.clip(a, -1.2, 1.2).astype(np.float32)


def _assert_same(single: tuple, batched: tuple) -> None:
    """One sub-env's (observation, reward, info) against the single env's: every value, every info key."""
    obs, reward, info = single
    b_obs, b_reward, b_info = batched
    if isinstance(obs, dict):
        assert b_obs.keys() == obs.keys()
        for key in obs:
            assert b_obs[key].dtype == obs[key].dtype and b_obs[key].tobytes() == obs[key].tobytes(), key
    else:
        assert b_obs.dtype == obs.dtype and b_obs.tobytes() == obs.tobytes()
    assert reward is None or b_reward == reward
    assert b_info.keys() == {*info, "condition"}
    for key in info:
        assert b_info[key] == info[key], key


def _row(obs: Any, reward: Any, info: dict, i: int) -> tuple[Any, Any, dict]:
    """Sub-env ``i``'s observation, reward (None for a reset) and info in a batched result."""
    row = {key: value[i] for key, value in obs.items()} if isinstance(obs, dict) else obs[i]
    infos = {key: value[i] for key, value in info.items() if not key.startswith(("_", "final_"))}
    return row, None if reward is None else reward[i], infos


def _steer(vec: ToolReachVectorEnv, obs: Any, rng: np.random.Generator) -> np.ndarray:
    vector = obs if not isinstance(obs, dict) else vector_observation(obs, vec.config.half_width, 0.05)
    return _towards_tool(vector, rng)


NOISE = {"vision_noise_std": 2.0, "proprio_noise_std": 0.01}
CASES = [
    pytest.param(
        condition,
        {"obs_mode": mode, "grasp_radius": 60.0, **(NOISE if noisy else {})},
        id=f"{condition}-{mode}-{'noisy' if noisy else 'exact'}",
    )
    for condition in CONDITIONS
    for mode in ("dict", "vector")
    for noisy in (False, True)
] + [
    pytest.param(
        "moving_ball",
        {"obs_mode": "vector", "ball_speed": 20.0, "reward_mode": "sparse", "grasp_radius": 60.0},
        id="fast-ball-sparse",
    ),
    pytest.param(
        "moving_both",
        {
            "joint_limits": [(-170, 170)] * 4,
            "start_angles": "random",
            "grasp_radius": 60.0,
            "arena_size": 1400.0,
        },
        id="joint-limits-random-start",
    ),
    pytest.param("static", {"obs_mode": "vector", "reward_mode": "sparse"}, id="static-sparse-small-grasp"),
]
RESET_OPTIONS = [
    None,
    {"tool_speed": 0.0},
    {"ball_pos": [100.0, -50.0]},
    {"start_angles": [10.0, 20.0, 0.0, -5.0]},
]


@pytest.mark.parametrize(("condition", "kwargs"), CASES)
def test_every_sub_env_plays_the_single_envs_episode_with_the_same_seed(condition: str, kwargs: dict) -> None:
    """Observations, rewards and every info key, step by step, through autoresets and a reset with options."""
    n, steps, horizon, reset_at = 4, 260, 100, 150
    options = RESET_OPTIONS
    vec = ToolReachVectorEnv(n, condition, max_episode_steps=horizon, **kwargs)
    singles = [ToolReachEnv(condition=condition, **kwargs) for _ in range(n)]
    b_obs, b_info = vec.reset(seed=40)
    for i, env in enumerate(singles):
        obs, info = env.reset(seed=40 + i)
        _assert_same((obs, None, info), _row(b_obs, None, b_info, i))
    rng = np.random.default_rng(1)
    grasps = 0
    for t in range(1, steps + 1):
        if t == reset_at:  # a reset with a seed and options per sub-env, mid-episode
            seeds = [7 * i + 3 for i in range(n)]
            b_obs, b_info = vec.reset(seed=seeds, options=options)
            for i, env in enumerate(singles):
                obs, info = env.reset(seed=seeds[i], options=options[i])
                _assert_same((obs, None, info), _row(b_obs, None, b_info, i))
            continue
        actions = _steer(vec, b_obs, rng)
        b_obs, b_reward, terminated, truncated, b_info = vec.step(actions)
        assert not terminated.any()
        for i, env in enumerate(singles):
            obs, reward, _, _, info = env.step(actions[i])
            if truncated[i]:  # the last step is in final_*, the row holds the next episode's start
                assert env.step_count == horizon
                _assert_same(
                    (obs, reward, info), (b_info["final_obs"][i], b_reward[i], b_info["final_info"][i])
                )
                obs, info = env.reset()
                reward = None
            _assert_same((obs, reward, info), _row(b_obs, b_reward, b_info, i))
        grasps = max(grasps, int(b_info["grasped"].sum()))
    if condition != "moving_ball" and kwargs.get("grasp_radius"):
        assert grasps > 0, "the test should cover grasps"


def test_reset_options_per_sub_env_match_the_single_env() -> None:
    options = [{"ball_pos": [100.0, 50.0 * i], "tool_speed": float(i), "ball_speed": 3.0} for i in range(3)]
    vec = ToolReachVectorEnv(3, "moving_both", obs_mode="vector")
    b_obs, _ = vec.reset(seed=7, options=options)
    for i in range(3):
        env = ToolReachEnv(condition="moving_both", obs_mode="vector")
        obs, _ = env.reset(seed=7 + i, options=options[i])
        np.testing.assert_array_equal(b_obs[i], obs)


def test_same_step_autoreset_gives_the_final_observation_and_continues_the_seeded_stream() -> None:
    vec = ToolReachVectorEnv(2, "moving_both", max_episode_steps=50, obs_mode="vector")
    singles = [ToolReachEnv(condition="moving_both", obs_mode="vector") for _ in range(2)]
    vec.reset(seed=3)
    for i, env in enumerate(singles):
        env.reset(seed=3 + i)
    action = np.full((2, 4), 0.3, dtype=np.float32)
    for _ in range(50):
        obs, _, terminated, truncated, info = vec.step(action)
        last = [env.step(action[i])[0] for i, env in enumerate(singles)]
    assert truncated.all() and not terminated.any()
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(info["final_obs"][i], last[i])
        np.testing.assert_array_equal(obs[i], env.reset()[0])  # the next episode of the same generator
    assert info["_final_obs"].all()
    obs, _, _, truncated, info = vec.step(action)
    assert not truncated.any() and "final_obs" not in info


def test_gymnasium_and_sb3_env_checkers_accept_the_batched_env() -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    for kwargs in ({"obs_mode": "vector"}, {}):
        gym_check_env(SingleView("moving_both", **kwargs), skip_render_check=True)
        sb3_checker.check_env(SingleView("moving_both", **kwargs), warn=True)


def test_bad_actions_and_arguments_name_the_problem() -> None:
    vec = ToolReachVectorEnv(2, "moving_both", obs_mode="vector")
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((2, 4)))
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="NaN"):
        vec.step(np.full((2, 4), np.nan))
    with pytest.raises(ValueError, match="num_envs"):
        ToolReachVectorEnv(0)
    with pytest.raises(ValueError, match="condition"):
        ToolReachVectorEnv(2, "flying")
    with pytest.raises(ValueError, match="seed has 3 entries"):
        vec.reset(seed=[1, 2, 3])


def test_sb3_adapter_steps_exactly_like_dummy_vec_env_of_the_mixed_condition_env() -> None:
    """BatchedVecEnv == SB3's DummyVecEnv over MixedConditionEnv + TimeLimit: obs, rewards, dones, terminal obs."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

    from baselines.rl.batched import BatchedVecEnv
    from baselines.rl.envs import make_training_env, training_seed

    conditions = ("moving_tool", "moving_ball", "moving_both")
    n, horizon = 3, 40
    batched = BatchedVecEnv(n, conditions, {}, horizon, speed_levels=9, seed_transform=training_seed)
    reference = DummyVecEnv([lambda: make_training_env(conditions, {}, horizon, 9)] * n)
    for venv in (batched, reference):
        venv.seed(11)
    obs_b, obs_r = batched.reset(), reference.reset()
    np.testing.assert_array_equal(obs_b, obs_r)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(3 * horizon + 5):
        actions = rng.uniform(-1, 1, size=(n, 4)).astype(np.float32)
        ob, rb, db, ib = batched.step(actions)
        orr, rr, dr, ir = reference.step(actions)
        np.testing.assert_array_equal(ob, orr)
        np.testing.assert_allclose(rb, rr, rtol=1e-6)
        np.testing.assert_array_equal(db, dr)
        for i in np.flatnonzero(db):
            np.testing.assert_array_equal(ib[i]["terminal_observation"], ir[i]["terminal_observation"])
            assert ib[i]["TimeLimit.truncated"] == ir[i]["TimeLimit.truncated"] is True
            ended += 1
    assert ended == 3 * n
    # and the usual SB3 wrappers stack on it
    wrapped = VecNormalize(VecMonitor(BatchedVecEnv(2, conditions, {}, 20)))
    wrapped.reset()
    for _ in range(20):
        _, _, dones, infos = wrapped.step(np.zeros((2, 4), dtype=np.float32))
    assert dones.all() and all("episode" in info for info in infos)


def test_condition_keyword_and_autoreset_strings_are_accepted() -> None:
    vec = ToolReachVectorEnv(2, condition="static", autoreset_mode="Disabled", max_episode_steps=3)
    assert vec.conditions == ("static",) and vec.autoreset_mode == AutoresetMode.DISABLED
    assert ToolReachVectorEnv(1, autoreset_mode="same_step").autoreset_mode == AutoresetMode.SAME_STEP
    with pytest.raises(ValueError, match="autoreset_mode='NextStep' is invalid"):
        ToolReachVectorEnv(1, autoreset_mode="NextStep")
    with pytest.raises(ValueError, match="both given"):
        ToolReachVectorEnv(1, "static", condition="static")


def test_scene_state_and_config_of_a_sub_env_are_the_single_envs() -> None:
    kwargs = {"arena_size": 1400.0, "max_joint_speed": 0.04, "obs_mode": "vector"}
    vec = ToolReachVectorEnv(3, "moving_both", **kwargs)
    vec.reset(seed=5)
    singles = [ToolReachEnv(condition="moving_both", **kwargs) for _ in range(3)]
    for i, env in enumerate(singles):
        env.reset(seed=5 + i)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(20, 3, 4)).astype(np.float32)
    for step in actions:
        vec.step(step)
        for i, env in enumerate(singles):
            env.step(step[i])
    for i, env in enumerate(singles):
        expected, got = env.scene_state(), vec.scene_state(i)
        assert expected.keys() == got.keys()
        for key in expected:
            assert got[key].dtype == expected[key].dtype and got[key].tobytes() == expected[key].tobytes(), (
                key
            )
    assert vec.config == singles[0].config
    assert (vec.config.arena_size, vec.config.max_joint_speed, vec.config.obs_mode) == (
        1400.0,
        0.04,
        "vector",
    )


def test_start_state_is_what_reset_plays() -> None:
    env, other = ToolReachEnv(condition="moving_ball"), ToolReachEnv(condition="moving_ball")
    options = {"ball_speed": 3.0}
    gym.Env.reset(env, seed=9)
    start = env.start_state(options)
    obs, info = other.reset(seed=9, options=options)
    np.testing.assert_array_equal(obs["ball"], start.ball_pos.astype(np.float32))
    assert info["ball_speed"] == start.ball_speed == 3.0


@pytest.mark.parametrize("env_id", sorted({**ENV_IDS, **GOAL_ENV_IDS}))
def test_make_vec_builds_the_batched_env_of_every_id(env_id: str) -> None:
    envs = gym.make_vec(env_id, num_envs=8, vectorization_mode="vector_entry_point")
    batched = ToolReachGoalVectorEnv if env_id in GOAL_ENV_IDS else ToolReachVectorEnv
    assert type(envs) is batched and envs.num_envs == 8
    inner = envs._vec if env_id in GOAL_ENV_IDS else envs
    assert inner.max_episode_steps == MAX_EPISODE_STEPS
    assert inner.conditions == (ENV_IDS.get(env_id, "static"),)
    single = gym.make(env_id)
    assert envs.single_observation_space == single.observation_space
    obs, info = envs.reset(seed=0)
    assert envs.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert reward.shape == (8,) and not terminated.any() and not truncated.any()
    assert info["tip_to_ball"].shape == (8,) and info["is_success"].dtype == bool
    envs.close()


def test_make_vec_truncates_at_the_registered_episode_length() -> None:
    envs = gym.make_vec("toolreach/ToolReachStatic-v0", num_envs=2, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    zeros = np.zeros((2, 4), dtype=np.float32)
    for _ in range(MAX_EPISODE_STEPS - 1):
        truncated = envs.step(zeros)[3]
        assert not truncated.any()
    _, _, _, truncated, info = envs.step(zeros)
    assert truncated.all() and info["_final_obs"].all()


def test_vector_module_touches_no_private_member_of_another_module() -> None:
    """No ``x._name`` but on ``self``/``cls``, no private module imported, no private name imported."""
    tree = ast.parse(Path(vector_module.__file__).read_text())
    offences = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                offences.append(f"line {node.lineno}: {ast.unparse(node)}")
        elif isinstance(node, ast.Import | ast.ImportFrom):
            modules = (
                [alias.name for alias in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            )
            for module in modules:
                if module != "__future__" and any(part.startswith("_") for part in module.split(".")):
                    offences.append(f"line {node.lineno}: import of {module}")
            if isinstance(node, ast.ImportFrom):
                offences += [f"line {node.lineno}: {a.name}" for a in node.names if a.name.startswith("_")]
    assert offences == []
