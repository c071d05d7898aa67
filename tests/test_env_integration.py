"""ToolReach works with Gymnasium's vector envs and wrappers and with stable-baselines3."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import toolreach_env  # noqa: F401  (registers the ids)


@pytest.mark.parametrize("vectorization_mode", ["sync", "async"])
def test_make_vec_steps_a_batch(vectorization_mode: str) -> None:
    envs = gym.make_vec("toolreach/ToolReachMovingBall-v0", num_envs=2, vectorization_mode=vectorization_mode)
    obs, info = envs.reset(seed=[0, 1])
    assert obs["link_positions"].shape == (2, 4, 2)
    assert obs["touch"].shape == (2, 1)
    for _ in range(5):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert reward.shape == (2,) and not terminated.any() and not truncated.any()
    assert info["tip_to_ball"].shape == (2,)
    assert not np.array_equal(obs["ball"][0], obs["ball"][1])
    envs.close()


def test_record_video_writes_an_mp4(tmp_path: Path) -> None:
    pytest.importorskip("moviepy")
    env = gym.make("toolreach/ToolReachStatic-v0", render_mode="rgb_array", max_episode_steps=30)
    env = gym.wrappers.RecordVideo(
        env, str(tmp_path / "videos"), episode_trigger=lambda e: True, disable_logger=True
    )
    env.reset(seed=0)
    for _ in range(30):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            break
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_record_episode_statistics_reports_the_episode() -> None:
    env = gym.wrappers.RecordEpisodeStatistics(gym.make("toolreach/ToolReach-v0", max_episode_steps=50))
    env.reset(seed=0)
    for _ in range(50):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
    assert truncated and not terminated
    assert info["episode"]["l"] == 50


def test_sb3_make_vec_env_with_subprocesses() -> None:
    env_util = pytest.importorskip("stable_baselines3.common.env_util")
    vec_env = pytest.importorskip("stable_baselines3.common.vec_env")
    # Subprocesses start fresh (forkserver): the "module:id" form imports toolreach_env there.
    venv = env_util.make_vec_env(
        "toolreach_env:toolreach/ToolReachMovingBoth-v0",
        n_envs=2,
        seed=0,
        vec_env_cls=vec_env.SubprocVecEnv,
        env_kwargs={"obs_mode": "vector"},
    )
    obs = venv.reset()
    assert obs.shape == (2, 35)
    for _ in range(5):
        obs, reward, done, info = venv.step(np.zeros((2, 4), dtype=np.float32))
    assert reward.shape == (2,) and np.all(np.abs(obs) <= 1.0)
    venv.close()
