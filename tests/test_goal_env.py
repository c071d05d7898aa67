"""The goal-conditioned variant: Fetch-style dict observations, a vectorised reward, HER on it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import toolreach_env
from toolreach_env import GOAL_ENV_IDS, ToolReachGoalEnv
from toolreach_env.goal import ToolReachGoalVectorEnv


@pytest.mark.parametrize("env_id", sorted(GOAL_ENV_IDS))
def test_goal_ids_pass_gymnasiums_checker(env_id):
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == toolreach_env.MAX_EPISODE_STEPS
    assert set(env.observation_space.spaces) == {"observation", "achieved_goal", "desired_goal"}
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_goals_are_the_tip_and_the_ball_over_the_half_width():
    env = ToolReachGoalEnv("moving_ball")
    obs, info = env.reset(seed=3)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    state = env._env.scene_state()
    np.testing.assert_allclose(obs["achieved_goal"][:2], state["tool"][1] / 650.0, atol=1e-5)
    np.testing.assert_allclose(obs["desired_goal"], [*(state["ball"] / 650.0), 1.0], atol=1e-5)
    assert obs["achieved_goal"][2] == float(info["grasped"])
    assert not terminated and not truncated
    env.close()


def test_compute_reward_is_vectorised_and_matches_the_step_reward():
    env = ToolReachGoalEnv("static")
    obs, _ = env.reset(seed=0)
    achieved, desired, rewards = [], [], []
    for _ in range(30):
        obs, reward, _, _, info = env.step(env.action_space.sample())
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        rewards.append(reward)
        assert reward == (0.0 if info["is_success"] else -1.0)
    batch = env.compute_reward(np.array(achieved), np.array(desired), [{}] * 30)
    assert batch.shape == (30,)
    np.testing.assert_array_equal(batch, rewards)
    assert env.compute_terminated(np.array(achieved), np.array(desired), None).shape == (30,)
    env.close()


def test_sparse_and_dense_rewards_of_constructed_goals():
    sparse, dense = ToolReachGoalEnv(reward_mode="sparse"), ToolReachGoalEnv(reward_mode="dense")
    threshold = 100.0 / 650.0
    desired = np.array([[0.5, 0.5, 1.0]] * 4)
    achieved = np.array(
        [
            [0.5 + 0.9 * threshold, 0.5, 1.0],  # held, inside the threshold
            [0.5 + 1.1 * threshold, 0.5, 1.0],  # held, outside
            [0.5, 0.5, 0.0],  # on the point but not held
            [0.2, 0.1, 1.0],  # held, far
        ]
    )
    np.testing.assert_array_equal(sparse.compute_reward(achieved, desired, None), [0, -1, -1, -1])
    expected = -np.hypot(achieved[:, 0] - 0.5, achieved[:, 1] - 0.5) - [0, 0, 1, 0]
    np.testing.assert_allclose(dense.compute_reward(achieved, desired, None), expected)
    assert isinstance(sparse.compute_reward(achieved[0], desired[0], {}), float)


def test_goal_env_refuses_an_obs_mode():
    with pytest.raises(ValueError, match="obs_mode"):
        ToolReachGoalEnv(obs_mode="vector")


def test_sac_with_her_trains_on_the_goal_env():
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import SAC, HerReplayBuffer

    torch.set_num_threads(1)
    env = gym.make("toolreach/ToolReachGoal-v0", max_episode_steps=50)
    model = SAC(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        learning_starts=100,
        batch_size=64,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
    )
    model.learn(250)
    logged = model.logger.name_to_value
    assert model.num_timesteps == 250 and logged["train/n_updates"] == 150
    assert np.isfinite(logged["train/critic_loss"]) and np.isfinite(logged["train/actor_loss"])
    # relabelled transitions carry the reward of their new goal
    batch = model.replay_buffer.sample(256)
    recomputed = env.unwrapped.compute_reward(
        batch.next_observations["achieved_goal"].numpy(), batch.observations["desired_goal"].numpy(), None
    )
    np.testing.assert_array_equal(recomputed, batch.rewards.numpy().ravel())
    env.close()


def _assert_same_goal_step(single: tuple, batched: tuple) -> None:
    obs, reward, info = single
    b_obs, b_reward, b_info = batched
    for key in obs:
        assert b_obs[key].dtype == obs[key].dtype and b_obs[key].tobytes() == obs[key].tobytes(), key
    assert reward is None or b_reward == reward
    assert b_info.keys() == {*info, "condition"}
    for key in info:
        assert b_info[key] == info[key], key


@pytest.mark.parametrize(("condition", "reward_mode"), [("static", "sparse"), ("moving_ball", "dense")])
def test_batched_goal_env_plays_the_single_goal_envs_episodes(condition, reward_mode):
    n, horizon, steps = 3, 60, 130
    vec = ToolReachGoalVectorEnv(
        n, condition, reward_mode=reward_mode, max_episode_steps=horizon, grasp_radius=60.0
    )
    singles = [ToolReachGoalEnv(condition, reward_mode=reward_mode, grasp_radius=60.0) for _ in range(n)]

    def row(obs, reward, info, i):
        infos = {key: value[i] for key, value in info.items() if not key.startswith(("_", "final_"))}
        return {key: value[i] for key, value in obs.items()}, None if reward is None else reward[i], infos

    b_obs, b_info = vec.reset(seed=21)
    for i, env in enumerate(singles):
        obs, info = env.reset(seed=21 + i)
        _assert_same_goal_step((obs, None, info), row(b_obs, None, b_info, i))
    rng = np.random.default_rng(0)
    for _ in range(steps):
        actions = rng.uniform(-1, 1, size=(n, 4)).astype(np.float32)
        b_obs, b_reward, terminated, truncated, b_info = vec.step(actions)
        assert not terminated.any()
        for i, env in enumerate(singles):
            obs, reward, _, _, info = env.step(actions[i])
            if truncated[i]:
                final = (b_info["final_obs"][i], b_reward[i], b_info["final_info"][i])
                _assert_same_goal_step((obs, reward, info), final)
                (obs, info), reward = env.reset(), None
            _assert_same_goal_step((obs, reward, info), row(b_obs, b_reward, b_info, i))
    recomputed = vec.compute_reward(b_obs["achieved_goal"], b_obs["desired_goal"], b_info)
    assert recomputed.shape == (n,)
