"""The goal-conditioned variant: Fetch-style dict observations, a vectorised reward, HER on it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import toolreach_env
from toolreach_env import GOAL_ENV_IDS, GOAL_LEAKING_ENV_IDS, ToolReachGoalEnv
from toolreach_env.goal import GOAL_FREE_LAYOUT, GOAL_FREE_OBS_SIZE, ToolReachGoalVectorEnv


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


@pytest.mark.parametrize(
    ("condition", "reward_mode", "goal_in_observation"),
    [("static", "sparse", True), ("moving_ball", "dense", True), ("moving_tool", "sparse", False)],
)
def test_batched_goal_env_plays_the_single_goal_envs_episodes(condition, reward_mode, goal_in_observation):
    n, horizon, steps = 3, 60, 130
    kwargs = {"reward_mode": reward_mode, "goal_in_observation": goal_in_observation, "grasp_radius": 60.0}
    vec = ToolReachGoalVectorEnv(n, condition, max_episode_steps=horizon, **kwargs)
    singles = [ToolReachGoalEnv(condition, **kwargs) for _ in range(n)]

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


# ---------------------------------------------------------------- the -v1 ids: no goal in the observation

V1_IDS = sorted(set(GOAL_ENV_IDS) - GOAL_LEAKING_ENV_IDS)


def test_v1_ids_are_registered_beside_the_v0_ones_which_keep_their_observation():
    assert V1_IDS == ["toolreach/ToolReachGoal-v1", "toolreach/ToolReachGoalDense-v1"]
    for env_id in V1_IDS:
        old = gym.make(env_id.replace("-v1", "-v0"))
        new = gym.make(env_id)
        assert old.observation_space["observation"].shape == (35,)
        assert new.observation_space["observation"].shape == (GOAL_FREE_OBS_SIZE,) == (29,)
        assert new.unwrapped.reward_mode == old.unwrapped.reward_mode == GOAL_ENV_IDS[env_id]
        old.close()
        new.close()


@pytest.mark.parametrize("condition", ["static", "moving_tool"])
def test_v1_observation_is_the_same_whatever_the_ball_does(condition):
    """Two episodes that differ only in the ball (placement, so its whole path): identical
    observations at every step, different desired goals; -v0's observations differ."""
    base = {"tool_pos": [200.0, 150.0], "tool_angle": 0.3, "start_angles": [-40.0, 0.0, 0.0, 0.0]}
    if condition == "moving_tool":
        base |= {"tool_speed": 3.0, "tool_direction": 1.0}
    env_id = "toolreach/ToolReachGoal-v1"
    kwargs = {"condition": condition}
    first = _episode_with(env_id, kwargs, {**base, "ball_pos": [-300.0, 200.0]})
    second = _episode_with(env_id, kwargs, {**base, "ball_pos": [250.0, -350.0]})
    for a, b in zip(first, second, strict=True):
        assert a["observation"].tobytes() == b["observation"].tobytes()
        assert a["achieved_goal"].tobytes() == b["achieved_goal"].tobytes()
        assert not np.array_equal(a["desired_goal"], b["desired_goal"])
    leaky_first = _episode_with("toolreach/ToolReachGoal-v0", kwargs, {**base, "ball_pos": [-300.0, 200.0]})
    leaky_second = _episode_with("toolreach/ToolReachGoal-v0", kwargs, {**base, "ball_pos": [250.0, -350.0]})
    assert not np.array_equal(leaky_first[0]["observation"], leaky_second[0]["observation"])


def _episode_with(env_id: str, kwargs: dict, options: dict) -> list[dict[str, np.ndarray]]:
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=4, options=options)
    rng = np.random.default_rng(0)
    observations = [obs]
    for _ in range(120):
        obs, *_ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        observations.append(obs)
    env.close()
    return observations


def test_v1_observation_is_v0s_without_the_entries_of_the_ball():
    options = {"ball_pos": [-300.0, 200.0]}
    v0 = _episode_with("toolreach/ToolReachGoal-v0", {}, options)
    v1 = _episode_with("toolreach/ToolReachGoal-v1", {}, options)
    kept = [name for name, _ in GOAL_FREE_LAYOUT]
    assert not any("ball" in name for name in kept) and "touch" in kept
    ball_entries = [24, 25, 28, 29, 32, 33]  # ball / D, ball_velocity / 20, (ball - tool tip) / D
    for old, new in zip(v0, v1, strict=True):
        np.testing.assert_array_equal(np.delete(old["observation"], ball_entries), new["observation"])
        for key in ("achieved_goal", "desired_goal"):
            assert old[key].tobytes() == new[key].tobytes()


@pytest.mark.parametrize("condition", ["moving_ball", "moving_both"])
def test_v1_refuses_a_moving_goal_naming_the_condition(condition):
    with pytest.raises(ValueError, match=rf"condition='{condition}' is invalid .*'static' or 'moving_tool'"):
        gym.make("toolreach/ToolReachGoal-v1", condition=condition)
    with pytest.raises(ValueError, match="goal_in_observation=False"):
        ToolReachGoalVectorEnv(2, condition, goal_in_observation=False)
    ToolReachGoalEnv(condition).close()  # -v0's form still takes it


@pytest.mark.parametrize("env_id", V1_IDS)
def test_v1_compute_reward_scores_relabelled_goals(env_id):
    """Goals relabelled with later achieved goals (HER's "future"): the reward of reaching
    them is recomputed from the goals alone and is the step reward for the true goal."""
    env = gym.make(env_id, max_episode_steps=80)
    obs, _ = env.reset(seed=2)
    achieved, desired, rewards = [], [], []
    rng = np.random.default_rng(3)
    for _ in range(80):
        obs, reward, _, _, _ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        rewards.append(reward)
    achieved, desired = np.array(achieved), np.array(desired)
    compute = env.unwrapped.compute_reward
    np.testing.assert_array_equal(compute(achieved, desired, None), rewards)
    future = achieved[np.minimum(np.arange(80) + 5, 79)]  # each step relabelled with the goal 5 steps on
    relabelled = compute(achieved, future, None)
    assert relabelled.shape == (80,)
    on_goal = compute(achieved, achieved, None)
    if env.unwrapped.reward_mode == "sparse":
        # reaching the achieved goal itself is the goal reached whatever the grasp: the flags agree
        np.testing.assert_array_equal(on_goal, np.zeros(80))
        near = np.linalg.norm(achieved[:, :2] - future[:, :2], axis=1) < 100.0 / 650.0
        same_grasp = achieved[:, 2] == future[:, 2]
        np.testing.assert_array_equal(relabelled, np.where(near & same_grasp, 0.0, -1.0))
    else:
        np.testing.assert_array_equal(on_goal, np.zeros(80))
        np.testing.assert_allclose(relabelled, -np.linalg.norm(achieved[:, :2] - future[:, :2], axis=1))
    env.close()


def test_sb3_her_replay_buffer_samples_relabelled_v1_transitions():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import HerReplayBuffer
    from stable_baselines3.common.vec_env import DummyVecEnv

    horizon = 25
    venv = DummyVecEnv([lambda: gym.make("toolreach/ToolReachGoal-v1", max_episode_steps=horizon)])
    buffer = HerReplayBuffer(
        200, venv.observation_space, venv.action_space, venv, device="cpu", n_sampled_goal=4
    )
    venv.seed(0)
    obs = venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(3 * horizon):
        action = rng.uniform(-1, 1, (1, 4)).astype(np.float32)
        next_obs, reward, done, infos = venv.step(action)
        stored_next = {key: value.copy() for key, value in next_obs.items()}
        if done[0]:
            stored_next = {key: value[None] for key, value in infos[0]["terminal_observation"].items()}
        buffer.add(obs, stored_next, action, reward, done, infos)
        obs = next_obs
    batch = buffer.sample(64)
    assert batch.observations["observation"].shape == (64, GOAL_FREE_OBS_SIZE)
    assert batch.observations["desired_goal"].shape == (64, 3)
    recomputed = venv.env_method(
        "compute_reward",
        batch.next_observations["achieved_goal"].numpy(),
        batch.observations["desired_goal"].numpy(),
        None,
        indices=[0],
    )[0]
    np.testing.assert_array_equal(recomputed, batch.rewards.numpy().ravel())
    # relabelled goals are goals the tip achieved, not the ball: some differ from every true goal
    ball_goal = obs["desired_goal"][0]
    assert (np.abs(batch.observations["desired_goal"].numpy() - ball_goal).sum(axis=1) > 1e-6).any()
    venv.close()


def test_v1_is_success_at_the_last_step_is_the_benchmarks_success():
    """A v1 goal episode replaying the oracle's actions of a protocol trial: the last info's
    is_success is the benchmark's success of that trial."""
    from toolreach_env.benchmark.agents import load_agent
    from toolreach_env.benchmark.protocol import ProtocolConfig, make_trials, trial_metrics

    steps = 300
    for spec in make_trials(ProtocolConfig.create(conditions=("static",), n_trials=4, n_steps=steps)):
        plain = toolreach_env.ToolReachEnv("static")
        goal = gym.make("toolreach/ToolReachGoal-v1", max_episode_steps=steps)
        obs, _ = plain.reset(seed=spec.seed, options=spec.reset_options())
        goal.reset(seed=spec.seed, options=spec.reset_options())
        oracle = load_agent("oracle").make(1, {"condition": "static"})
        oracle.reset({key: value[None] for key, value in obs.items()})
        distances, grasps = [], []
        for _ in range(steps):
            action = oracle.act({key: value[None] for key, value in obs.items()})[0]
            obs, _, _, _, info = plain.step(action)
            _, _, _, truncated, goal_info = goal.step(action)
            distances.append(info["tip_to_ball"])
            grasps.append(info["grasped"])
        assert truncated
        assert goal_info["is_success"] == trial_metrics(distances, grasps).success == info["is_success"]
        plain.close()
        goal.close()
